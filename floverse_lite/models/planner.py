"""The ThreeDiff planner (paper §5.1): observation, goal and floor-plan conditions, then trajectory diffusion.

    C_O = mean-pool(TransformerEncoder([token(rgb_k, depth_k, pose_k) + pos_k for k in history]))
    C_G = GoalCondition(point / image / object, mask m)                       (`goals`)
    C_F = the floor-plan view's features                                       (`planviews`)
    c   = Linear(C_O ⊕ C_G ⊕ C_F)             (B, cond_dim)
    eps = ConditionalUnet1D(x_k, k, c)        (B, T, 2)                        (`unet`, `diffusion`)

Two configurations (`PlannerConfig.lite()` the kit's default, `PlannerConfig.paper()`):

| | paper (REFERENCE §5) | lite (kit) |
|---|---|---|
| encoders | EfficientNet-B0, GroupNorm, random init, one per input | 4-layer CNN, width 16, one per input |
| images | 96 x 96 | 48 x 48 |
| history | 8 frames, 1 waypoint (10 cm) apart, RGB + depth + pose each | 2 frames, 8 waypoints (0.8 m, about one env step) apart |
| attention | 4 heads x 4 layers, d 512 | 2 heads x 2 layers, d 128 |
| U-Net | 64 / 128 / 256, 2 blocks per level | 16 / 32 / 64, 1 block per level |
| floor plan | the whole plan, 96 x 96 (`global`) | chosen by `plan_view` (default `route`) |

The bundled ThreeDiff (data_samples/threediff.pt, docs/threediff.md) is lite with
`image_size=64, history=1, obs_rgb=False, path_points=8, plan_view="ego_route", route_lookahead=2.0,
down_dims=(32, 64, 128), unet_blocks=2`: depth tokens of one frame, the walked path as its history, trained on
the expert's samples and two DAgger rounds (`train --dagger 2`).

The lite history keeps the paper's structure (tokens of RGB, depth and pose, self-attention,
mean pooling) with fewer, sparser frames; at inference the policy's history is its own past
steps, which lie about one env step (8 waypoints) apart, so the lite spacing matches training.

Batch layout (B samples, L = history, S = image_size, P = plan_size):
    rgb (B, L, 3, S, S) in [0, 1]; depth (B, L, 1, S, S) metres; hist_pose (B, L, 3) agent frame [x, y, yaw];
    hist_mask (B, L) bool; goal_point (B, 2) agent frame; goal_image (B, 3, S, S); goal_label (B, 384);
    goal_mask (B, 3) float one-hot; plan (B, C, P, P) for global/egocentric/ego_route (C = `plan_channels`);
    route (B, 3) [x, y, flag] for route/ego_route;
    path (B, K, 2) agent frame, the walked path 10 cm apart (only with `path_points` = K > 0);
    target (B, T, 2) agent-frame positions p_{t+1} .. p_{t+T} (metres).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import torch
from torch import nn

from .. import validate
from ..sim.episode import GOAL_TYPES
from .diffusion import STEP_SCALE, TrajectoryDiffusion, normalize_actions, unnormalize_actions
from .encoders import DEPTH_SCALE, ENCODERS, make_encoder
from .goals import GoalCondition
from .labels import EMBED_DIM
from .planviews import PLAN_VIEWS, ROUTE_LOOKAHEAD, check_plan_view, plan_image_view, uses_route
from .unet import ConditionalUnet1D


@dataclass(frozen=True)
class PlannerConfig:
    """Everything that fixes the planner's architecture and inputs (stored in checkpoints)."""

    name: str = "lite"
    encoder: str = "small"              # "small" (SmallCNN) or "efficientnet" (B0 + GroupNorm)
    width: int = 16                     # SmallCNN base width
    feat_dim: int = 128                 # per-encoder feature size
    image_size: int = 48                # RGB, depth and goal images are resized to this (pixels)
    history: int = 2                    # frames of observation history L (the current one included)
    history_stride: int = 8             # waypoints between history frames in training (10 cm each)
    d_model: int = 128                  # attention width
    attn_heads: int = 2
    attn_layers: int = 2
    plan_view: str = "route"            # one of PLAN_VIEWS
    plan_size: int = 64                 # global / egocentric plan image size (pixels)
    ego_resolution: float = 0.10        # m per pixel of the egocentric crop
    route_lookahead: float = ROUTE_LOOKAHEAD
    modalities: tuple = GOAL_TYPES      # goal types trained (single-modality planners for the ablation)
    label_dim: int = EMBED_DIM
    cond_dim: int = 256
    down_dims: tuple = (16, 32, 64)     # U-Net channels (the paper's 64 / 128 / 256 costs ~4x on a CPU)
    unet_blocks: int = 1                # residual blocks per U-Net level (Diffusion Policy and the paper: 2)
    horizon: int = 16                   # T waypoints
    diffusion_steps: int = 10
    step_scale: float = STEP_SCALE
    obs_rgb: bool = True                # the observation tokens hold RGB features (False: depth and pose only;
                                        # object and image goals still read the current view's RGB)
    path_points: int = 0                # the walked path as this many points 10 cm apart, one feature (0: off)
    plan_visited: bool = False          # the egocentric crop gains a channel: the plan within 1 m of the path
                                        # walked so far (`planviews.EgocentricView.visited`; egocentric views only)
    plan_rooms: bool = False            # the kit's variant: the crop gains a channel shading each typed room by how
                                        # often the goal's category is found in a room of its type (object goals;
                                        # zeros otherwise; `planviews.EgocentricView`, `geometry.typedrooms`)
    room_prior: dict = field(default_factory=dict)   # P(room type | category) of the training apartments
                                        # (`data.rooms.dataset_room_prior`; training fills it with plan_rooms)
    image_rooms: bool = False           # the kit's variant of plan_rooms: image goals shade their rooms too, by the
                                        # room type a frozen `roomguess.RoomGuess` tells from the goal view
                                        # (trained first, on the training apartments' image goals: `train.roomguess`)
    distilled_steps: int = 0            # K' > 0: a student distilled to sample in K' DDIM steps only (`train.distill`)

    def __post_init__(self):
        validate.check_choice("encoder", self.encoder, ENCODERS)
        check_plan_view(self.plan_view)
        object.__setattr__(self, "modalities", validate.choices("modalities", self.modalities, GOAL_TYPES))
        for name in ("width", "feat_dim", "image_size", "history", "history_stride", "d_model", "attn_heads",
                     "attn_layers", "plan_size", "label_dim", "cond_dim", "unet_blocks", "horizon",
                     "diffusion_steps"):
            validate.positive_int(name, getattr(self, name))
        if self.d_model % self.attn_heads:
            raise ValueError(f"d_model ({self.d_model}) must be a multiple of attn_heads ({self.attn_heads})")
        validate.sizes("down_dims", self.down_dims)
        for name in ("ego_resolution", "route_lookahead", "step_scale"):
            validate.finite(name, getattr(self, name), above=0.0)
        validate.positive_int("path_points", self.path_points, minimum=0)
        if self.plan_visited and plan_image_view(self.plan_view) != "egocentric":
            raise ValueError(f"plan_visited marks the walked path on the egocentric crop: plan_view must be "
                             f"'egocentric' or 'ego_route', not {self.plan_view!r}")
        if self.plan_rooms and plan_image_view(self.plan_view) != "egocentric":
            raise ValueError(f"plan_rooms shades the rooms on the egocentric crop: plan_view must be "
                             f"'egocentric' or 'ego_route', not {self.plan_view!r}")
        if self.image_rooms and not self.plan_rooms:
            raise ValueError("image_rooms shades image goals' rooms in the rooms channel: it needs plan_rooms=True")
        if not isinstance(self.room_prior, dict):
            raise ValueError(f"room_prior must be a dict {{category: {{room type: probability}}}}, not "
                             f"{type(self.room_prior).__name__}")
        validate.positive_int("distilled_steps", self.distilled_steps, minimum=0, maximum=self.diffusion_steps - 1)

    @staticmethod
    def lite(**kw) -> "PlannerConfig":
        return replace(PlannerConfig(), **kw)

    @staticmethod
    def paper(**kw) -> "PlannerConfig":
        """The paper's sizes (REFERENCE §5): EfficientNet-B0 at 96 x 96, 8-frame history, attention 4 x 4, global plan."""
        base = PlannerConfig(name="paper", encoder="efficientnet", feat_dim=256, image_size=96, history=8,
                             history_stride=1, d_model=512, attn_heads=4, attn_layers=4, plan_view="global",
                             plan_size=96, down_dims=(64, 128, 256), unet_blocks=2)
        return replace(base, **kw)

    @staticmethod
    def named(name: str, **kw) -> "PlannerConfig":
        validate.check_choice("planner name", name, ("lite", "paper"))
        return PlannerConfig.lite(**kw) if name == "lite" else PlannerConfig.paper(**kw)

    def with_options(self, options) -> "PlannerConfig":
        """This config with `options` ("key=value" strings, e.g. "image_size=64", "down_dims=32,64,128",
        "obs_rgb=false") applied; a key that is not a field or a value of the wrong type raises ValueError."""
        kinds = {f.name: type(getattr(self, f.name)) for f in fields(self)}
        kw = {}
        for opt in options:
            key, eq, value = str(opt).partition("=")
            key = key.strip().replace("-", "_")
            if not eq or key not in kinds:
                raise ValueError(f"planner option {opt!r}: expected KEY=VALUE with KEY one of {sorted(kinds)}"
                                 f"{validate.did_you_mean(key, sorted(kinds))}")
            kind, value = kinds[key], value.strip()
            try:
                if kind is bool:
                    if value.lower() not in ("true", "false", "1", "0"):
                        raise ValueError(value)
                    kw[key] = value.lower() in ("true", "1")
                elif kind is tuple:
                    items = [v.strip() for v in value.split(",") if v.strip()]
                    kw[key] = tuple(int(v) for v in items) if key == "down_dims" else tuple(items)
                else:
                    kw[key] = kind(value)
            except ValueError:
                raise ValueError(f"planner option {opt!r}: {value!r} is not a valid {kind.__name__}") from None
        return replace(self, **kw)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["modalities"], d["down_dims"] = list(self.modalities), list(self.down_dims)
        d["room_prior"] = {k: dict(v) for k, v in self.room_prior.items()}
        for name in ("distilled_steps", "plan_visited", "plan_rooms", "room_prior", "image_rooms"):
            if not d[name]:
                del d[name]                 # a planner without them stores the config it always had
        return d

    def check_sampling(self, sampler: str, denoise_steps: int | None) -> None:
        """ValueError when a distilled student (`distilled_steps` K' > 0) is asked for another sampling than
        the one it was distilled for, K' DDIM steps; a planner that is not a student takes any."""
        k = self.distilled_steps
        if k and (sampler, denoise_steps) != ("ddim", k):
            raise ValueError(f"this planner is a student distilled to sample in {k} DDIM steps; sample it with "
                             f"sampler 'ddim' and denoise_steps {k} (--sampler ddim --denoise-steps {k}), "
                             f"not {sampler!r} with {denoise_steps}")

    @staticmethod
    def from_dict(d: dict) -> "PlannerConfig":
        known = {f.name for f in fields(PlannerConfig)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown planner config keys {sorted(unknown)}"
                             f"{validate.did_you_mean(sorted(unknown)[0], sorted(known))}")
        d = dict(d)
        d.setdefault("unet_blocks", 2)      # a stored config without the option has two blocks per level
        for k in ("modalities", "down_dims"):
            if k in d:
                d[k] = tuple(d[k])
        return PlannerConfig(**d)


class ThreeDiffPlanner(nn.Module):
    """The planner network; see the module docstring. `loss(batch)` trains it, `sample_actions` samples."""

    def __init__(self, config: PlannerConfig):
        super().__init__()
        self.config = c = config
        F = c.feat_dim
        self.rgb_encoder = make_encoder(c.encoder, 3, F, c.width)
        self.depth_encoder = make_encoder(c.encoder, 1, F, c.width)
        self.goal_image_encoder = make_encoder(c.encoder, 3, F, c.width)
        self.pose_proj = nn.Linear(4, 32)
        self.token = nn.Linear((2 if c.obs_rgb else 1) * F + 32, c.d_model)
        self.pos = nn.Parameter(torch.zeros(c.history, c.d_model))
        layer = nn.TransformerEncoderLayer(c.d_model, c.attn_heads, 2 * c.d_model, dropout=0.0, batch_first=True,
                                           norm_first=True)
        self.attention = nn.TransformerEncoder(layer, c.attn_layers, enable_nested_tensor=False)
        self.goal = GoalCondition(F, c.label_dim, F)
        plan_dim = 0
        if plan_image_view(c.plan_view):
            self.plan_encoder = make_encoder(c.encoder, plan_channels(c), F, c.width)
            plan_dim += F
        if uses_route(c.plan_view):
            self.route = nn.Sequential(nn.Linear(4, 64), nn.SiLU(), nn.Linear(64, F))
            plan_dim += F
        path_dim = 0
        if c.path_points:
            self.path = nn.Sequential(nn.Linear(2 * c.path_points, 128), nn.SiLU(), nn.Linear(128, F))
            path_dim = F
        self.cond = nn.Sequential(nn.Linear(c.d_model + F + plan_dim + path_dim, c.cond_dim), nn.SiLU(),
                                  nn.Linear(c.cond_dim, c.cond_dim))
        self.unet = ConditionalUnet1D(2, c.cond_dim, c.down_dims, blocks=c.unet_blocks)
        self.diffusion = TrajectoryDiffusion(c.diffusion_steps, c.horizon)
        if c.image_rooms:                # frozen: trained on its own before the planner (`train.roomguess`)
            from .roomguess import RoomGuess

            self.room_guess = RoomGuess().requires_grad_(False)

    # -- per-frame features (cached by the policy: each frame is encoded once)
    def encode_frames(self, rgb: torch.Tensor, depth: torch.Tensor) -> dict:
        """rgb (N, 3, S, S) in [0, 1], depth (N, 1, S, S) metres -> {"rgb", "depth"}: (N, F) each.

        A planner whose tokens hold no RGB (`obs_rgb=False`) and that has no object goals (the only other
        reader of these RGB features) gets zeros for "rgb": its RGB encoder is never trained or run.
        """
        c = self.config
        depth_feat = self.depth_encoder(depth / DEPTH_SCALE)
        if not c.obs_rgb and "object" not in c.modalities:
            return {"rgb": torch.zeros_like(depth_feat), "depth": depth_feat}
        return {"rgb": self.rgb_encoder(rgb), "depth": depth_feat}

    def encode_goal_view(self, rgb: torch.Tensor) -> torch.Tensor:
        """(N, 3, S, S) current views -> (N, F): E(I_t), the goal-image encoder on the view (image goals only)."""
        return self.goal_image_encoder(rgb)

    def encode_goal_image(self, goal_image: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) -> (B, F): E(g_image)."""
        return self.goal_image_encoder(goal_image)

    def encode_plan(self, plan: torch.Tensor) -> torch.Tensor:
        """(B, C, P, P) global or egocentric plan image (C = `plan_channels(config)`: the free plan, then with
        `plan_visited` the visited channel) -> (B, F)."""
        return self.plan_encoder(plan)

    def condition(self, frames: dict, hist_pose, hist_mask, goal_point, goal_image_feat, goal_label, goal_mask,
                  plan_feat=None, route=None, path=None) -> torch.Tensor:
        """The global condition c (B, cond_dim).

        frames: {"rgb", "depth"} each (B, L, F), the last entry the current frame.
        hist_pose (B, L, 3) agent frame; hist_mask (B, L) bool; goal_point (B, 2);
        goal_image_feat (B, 2F): [E(I_t), E(g_image)] (zeros where the image goal is masked);
        goal_label (B, 384); goal_mask (B, 3); plan_feat (B, F) for global/egocentric; route (B, 3);
        path (B, K, 2) agent-frame walked path (`models.inputs.path_input`) when `path_points` = K > 0.
        """
        c = self.config
        pose = torch.cat([hist_pose[..., :2], hist_pose[..., 2:3].cos(), hist_pose[..., 2:3].sin()], -1)
        seen = [frames["rgb"], frames["depth"]] if c.obs_rgb else [frames["depth"]]
        tok = self.token(torch.cat([*seen, self.pose_proj(pose)], -1))                           # (B, L, d)
        tok = tok + self.pos[None, -tok.shape[1]:]
        pad = ~hist_mask.bool()
        h = self.attention(tok, src_key_padding_mask=pad if pad.any() else None)                # (B, L, d)
        w = hist_mask.float().unsqueeze(-1)
        obs = (h * w).sum(1) / w.sum(1).clamp(min=1.0)                                           # (B, d)
        F = self.config.feat_dim
        goal = self.goal(goal_point, goal_image_feat[:, :F], goal_image_feat[:, F:], frames["rgb"][:, -1],
                         goal_label, goal_mask)
        parts = [obs, goal]
        if plan_image_view(c.plan_view):
            parts.append(plan_feat)
        if uses_route(c.plan_view):
            r = route[:, :2]
            parts.append(self.route(torch.cat([r / 2.0, r.norm(dim=-1, keepdim=True) / 2.0, route[:, 2:3]], -1)
                                    * route[:, 2:3]))
        if c.path_points:
            parts.append(self.path(path.reshape(path.shape[0], -1)))        # (B, 2K) metres, within 1 m or so
        return self.cond(torch.cat(parts, -1))

    def condition_from_batch(self, b: dict) -> torch.Tensor:
        """c (B, cond_dim) from a training batch (see the module docstring for its keys)."""
        B, L = b["rgb"].shape[:2]
        S = b["rgb"].shape[-1]
        f = self.encode_frames(b["rgb"].reshape(B * L, 3, S, S), b["depth"].reshape(B * L, 1, S, S))
        frames = {k: v.reshape(B, L, -1) for k, v in f.items()}
        # E(I_t) and E(g_image) only where the image goal is the drawn modality (the others are masked anyway)
        has_image = (b["goal_mask"][:, 2] > 0).nonzero()[:, 0]
        gfeat = torch.zeros(B, 2 * self.config.feat_dim, device=b["rgb"].device)
        if len(has_image):
            both = torch.cat([self.encode_goal_view(b["rgb"][has_image, -1]),
                              self.encode_goal_image(b["goal_image"][has_image])], -1)
            gfeat = gfeat.index_put((has_image,), both)
        plan_feat = self.encode_plan(b["plan"]) if plan_image_view(self.config.plan_view) else None
        return self.condition(frames, b["hist_pose"], b["hist_mask"], b["goal_point"], gfeat, b["goal_label"],
                              b["goal_mask"], plan_feat, b.get("route"), b.get("path"))

    def forward(self, b: dict, generator: torch.Generator | None = None) -> torch.Tensor:
        """The training loss (so that DistributedDataParallel wraps `loss`)."""
        return self.loss(b, generator)

    def loss(self, b: dict, generator: torch.Generator | None = None, cond: torch.Tensor | None = None) -> torch.Tensor:
        """The epsilon-prediction MSE of §5.1 on a batch (scalar).

        cond: the batch's condition (B, cond_dim) when already computed (`condition_from_batch(b)`, as the
        joint stage of `train.joint` does to also sample from it); None computes it here. The noise and
        steps drawn from `generator` are the same either way.
        """
        if cond is None:
            cond = self.condition_from_batch(b)
        x0 = normalize_actions(b["target"], self.config.step_scale)                             # (B, T, 2)
        noise = torch.randn(x0.shape, generator=generator).to(x0.device)
        t = self.diffusion.random_timesteps(x0.shape[0], generator, x0.device)
        eps = self.unet(self.diffusion.add_noise(x0, noise, t), t, cond)
        return torch.nn.functional.mse_loss(eps, noise)

    @torch.no_grad()
    def sample_actions(self, cond: torch.Tensor, n: int, generator: torch.Generator | None = None,
                       return_steps: bool = False, sampler: str = "ddpm", denoise_steps: int | None = None):
        """n trajectories for one condition (1, C) or (n, C): (n, T, 2) agent-frame positions, metres.

        sampler, denoise_steps: `diffusion.SAMPLERS` and K' <= the trained steps (None: all of them)."""
        self.config.check_sampling(sampler, denoise_steps)
        out = self.diffusion.sample(self.unet, cond, n, generator, return_steps=return_steps, sampler=sampler,
                                    denoise_steps=denoise_steps)
        if return_steps:
            x, steps = out
            return unnormalize_actions(x, self.config.step_scale), steps
        return unnormalize_actions(out, self.config.step_scale)


    @torch.no_grad()
    def sample_actions_batch(self, cond: torch.Tensor, n: int, generators: list, sampler: str = "ddpm",
                             denoise_steps: int | None = None) -> torch.Tensor:
        """n trajectories for each of G conditions (G, C) in one U-Net pass per step: (G, n, T, 2) metres.

        generators: G CPU generators, one per condition (episode): row g equals
        `sample_actions(cond[g:g+1], n, generators[g], sampler=..., denoise_steps=...)`, whatever the other rows (bit for bit at n = 30 on one
        machine, this project's CPU, within fp32 rounding elsewhere; see `PlannerPolicy.sample_batch`). The step
        embeddings and every block's FiLM for the K' steps are computed once (`ConditionalUnet1D.film_table`).
        """
        self.config.check_sampling(sampler, denoise_steps)
        G = cond.shape[0]
        if len(generators) != G:
            raise ValueError(f"{G} conditions need {G} generators, got {len(generators)}")
        timesteps = self.diffusion.plan(sampler, denoise_steps)[0]                          # (K',) long
        films = self.unet.film_table(timesteps.to(cond.device), cond)
        x = self.diffusion.sample_groups(lambda x, i: self.unet.forward_films(x, films[i]), n, generators,
                                         cond.device, sampler, denoise_steps)
        return unnormalize_actions(x, self.config.step_scale).view(G, n, *x.shape[1:])


def plan_channels(config: PlannerConfig) -> int:
    """Channels of the plan image the planner reads: the free plan, then the visited band with `plan_visited`,
    then the goal's rooms with `plan_rooms` (1 to 3)."""
    return 1 + int(config.plan_visited) + int(config.plan_rooms)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
