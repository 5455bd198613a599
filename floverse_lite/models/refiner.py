"""The depth-based trajectory refiner: a second conditional diffusion model P(refined | coarse, f_SDF) (§5.2).

"we address this limitation by training a second diffusion model for safer
trajectory prediction using the geometric information from depth ... The
resulting embedding f_SDF is combined with the predicted trajectory â_t and
fed into the second diffusion model, which outputs the refined trajectory ǎ_t.
The diffusion process aims to fit P_phi(ǎ_t | â_t, f_SDF)." (§5.2)

Pipeline per inference step (shapes: n samples, T = 16 waypoints, R x C the BEV grid):

    depth (H, W) m --bev.occupancy--> occ (1, R, C) --sdf.signed_distance--> sdf (1, R, C) m
    coarse (n, T, 2) m, the planner's samples  ----+
    sdf -> SDFEncoder -> f_SDF (n, E)  ------------+--> condition (n, E + 5T) --> DDPM (10 steps) --> refined (n, T, 2) m

Trajectories are cumulative agent-frame positions (x forward, y left, metres;
waypoint 0 the first future position), normalised for the network by
`floverse_lite.models.diffusion.normalize_actions` exactly as the planner's.

Condition. f_SDF, the coarse trajectory (normalised, flattened, 2T numbers)
and, as the released code does (REFERENCE §5), what the SDF says at each
coarse waypoint: tanh(rho_i) and the SDF's gradient there (central
differences of the bilinear read-out over half a cell; 3T numbers), so the
network is told directly which waypoints are close to what, and which way is away.

Loss (§5.2). L2 = MSE(eps_pred, eps) + alpha * mean_i exp(-lambda * rho_i),
alpha = 0.1, lambda = 1. rho_i is the SDF (bilinear read-out, border value
outside the map: `models/sdf.py`) at the waypoints of the **one-step clean
estimate** x0_hat = (x_t - sqrt(1 - abar_t) eps_pred) / sqrt(abar_t)
(`TrajectoryDiffusion.x0_from_eps`, unclipped, then unnormalised to metres),
at the same random step t as the noise loss. The collision gradient reaches
the network through eps_pred. The denoising target is the expert trajectory.

The kit's options (`RefinerConfig`; the defaults are the paper's refiner as above):

- `sdf_source="memory"` (`RefinerConfig.memory()`): the map is built from the episode's depth memory
  (`models.memory`, every frame so far) on a grid that reaches behind the agent, not from the current frame;
- `coarse="mean"`: the refiner is given the mean of the planner's n samples (the one trajectory the paper's
  protocol executes), n times, rather than each sample: a mean that runs between two ways round an obstacle
  is the plan that needs bending;
- `residual=True`: the diffusion model denoises the correction to the coarse plan (the difference of the two
  plans' normalised displacements) rather than the refined plan, so that leaving a good plan as it is is
  the easy answer; the loss and its collision term are the same, read at coarse + correction.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from .. import validate
from ..geometry.camera import Camera
from .bev import BEVGrid, occupancy
from .diffusion import TrajectoryDiffusion, normalize_actions, unnormalize_actions
from .sdf import SDFEncoder, collision_loss, read_sdf, signed_distance
from .unet import ConditionalUnet1D

SDF_SOURCES = ("frame", "memory")   # what the refiner's local map is built from (RefinerConfig.sdf_source)
COARSE_INPUTS = ("sample", "mean")  # what it refines (RefinerConfig.coarse)


@dataclass(frozen=True)
class RefinerConfig:
    """Hyper-parameters of the refiner (paper values where it gives them)."""

    rows: int = 20                    # BEV grid rows (forward), the paper's 20 x 50 at 0.1 m
    cols: int = 50                    # BEV grid columns (left to right)
    cell: float = 0.1                 # m per cell
    embed_dim: int = 128              # f_SDF size (not given in the paper)
    down_dims: tuple = (16, 32, 64)   # U-Net channels: the lite planner's, for speed (the paper does not say)
    unet_blocks: int = 1              # residual blocks per U-Net level, as the lite planner
    num_steps: int = 10               # DDPM steps, as the planner
    horizon: int = 16                 # T waypoints
    alpha: float = 0.1                # weight of the collision term (paper)
    lam: float = 1.0                  # lambda in exp(-lambda rho) (paper)
    camera: dict = field(default_factory=lambda: asdict(Camera()))  # the depth camera (`geometry.camera.Camera`)
    sdf_source: str = "frame"         # the map's obstacles: "frame", the current depth frame (the paper), or
                                      # "memory", every frame of the episode (`models.memory`, the kit's variant)
    x0: float = 0.0                   # m, x (agent frame) of the map's near edge (< 0: the map reaches behind)
    coarse: str = "sample"            # what it refines: each of the planner's samples, or "mean", their mean (the
                                      # trajectory the paper's protocol executes), n times
    residual: bool = False            # denoise the correction to the coarse plan (its displacements' difference),
                                      # not the refined plan itself: no correction is the easy answer

    def __post_init__(self):
        for name in ("rows", "cols"):
            validate.positive_int(name, getattr(self, name), minimum=2)
        validate.finite("cell", self.cell, above=0.0)
        for name in ("embed_dim", "unet_blocks", "num_steps", "horizon"):
            validate.positive_int(name, getattr(self, name))
        validate.sizes("down_dims", self.down_dims)
        validate.finite("alpha", self.alpha, minimum=0.0)
        validate.finite("lam", self.lam, above=0.0)
        validate.check_choice("sdf_source", self.sdf_source, SDF_SOURCES)
        validate.finite("x0", self.x0, maximum=0.0)
        validate.check_choice("coarse", self.coarse, COARSE_INPUTS)
        if not isinstance(self.residual, bool):
            raise ValueError(f"residual must be True or False, not {self.residual!r}")
        if not isinstance(self.camera, dict):
            raise ValueError(f"camera must be a dict of geometry.camera.Camera's fields, not {type(self.camera).__name__}")
        Camera.from_dict(self.camera)          # its own checks: image size, field of view, clipping, body band

    @classmethod
    def memory(cls, **kw) -> "RefinerConfig":
        """The kit's depth-memory refiner: its map built from every frame of the episode (`models.memory`), and
        reaching 1 m behind the agent (30 x 50 cells of 0.1 m), where a remembered obstacle can still be hit."""
        return cls(**{"sdf_source": "memory", "rows": 30, "x0": -1.0, **kw})

    @property
    def grid(self) -> BEVGrid:
        return BEVGrid(self.rows, self.cols, self.cell, self.x0)

    @property
    def camera_model(self) -> Camera:
        """The depth camera the BEV is built with."""
        return Camera.from_dict(self.camera)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["down_dims"] = list(self.down_dims)
        for name in ("sdf_source", "x0", "coarse", "residual"):   # the paper's defaults left out: stored configs stay
            if d[name] == RefinerConfig.__dataclass_fields__[name].default:
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "RefinerConfig":
        d = dict(d)
        d["down_dims"] = tuple(d.get("down_dims", cls.down_dims))
        d.setdefault("unet_blocks", 2)      # a stored config without the option has two blocks per level
        if "camera" in d:   # a stored camera may hold the simulator's other settings: keep the camera's fields
            d["camera"] = Camera.from_dict(d["camera"]).to_dict()
        return cls(**d)


class TrajectoryRefiner(nn.Module):
    """P(refined | coarse, f_SDF): SDF encoder + conditional 1-D U-Net + DDPM (see the module docstring)."""

    def __init__(self, config: RefinerConfig | None = None):
        super().__init__()
        self.config = cfg = config or RefinerConfig()
        self.grid = cfg.grid
        self.camera = cfg.camera_model
        self.sdf_encoder = SDFEncoder(cfg.embed_dim)
        self.cond_dim = cfg.embed_dim + 5 * cfg.horizon
        self.unet = ConditionalUnet1D(2, self.cond_dim, cfg.down_dims, blocks=cfg.unet_blocks)
        self.diffusion = TrajectoryDiffusion(cfg.num_steps, cfg.horizon)

    # ------------------------------------------------------------------ the local map

    def sdf_from_depth(self, depth) -> torch.Tensor:
        """Depth (H, W) / (B, H, W) / (B, 1, H, W) metres -> SDF (B, rows, cols) metres (bev + sdf modules)."""
        return signed_distance(occupancy(depth, self.grid, self.camera), self.grid)

    def sdf_from_memory(self, memory, pose) -> torch.Tensor:
        """A `models.memory.DepthMemory` drawn on the grid at world pose (3,) -> SDF (1, rows, cols) metres."""
        return signed_distance(memory.occupancy(pose, self.grid), self.grid)

    def new_memory(self):
        """An empty `models.memory.DepthMemory` of this refiner's camera (one per episode)."""
        from .memory import DepthMemory

        return DepthMemory(self.camera)

    def clearance(self, sdf: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """SDF read at agent-frame points xy (B, ..., 2) -> (B, ...) metres (distance to the nearest obstacle)."""
        return read_sdf(sdf, xy, self.grid)

    def _probe(self, sdf: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """(B, T, 3): tanh(rho) and the SDF gradient (d/dx, d/dy, unitless) at waypoints xy (B, T, 2)."""
        h = self.grid.cell / 2
        dx = xy.new_tensor([h, 0.0])
        dy = xy.new_tensor([0.0, h])
        pts = torch.stack([xy, xy + dx, xy - dx, xy + dy, xy - dy], dim=1)          # (B, 5, T, 2)
        v = read_sdf(sdf, pts, self.grid)                                           # (B, 5, T)
        gx, gy = (v[:, 1] - v[:, 2]) / (2 * h), (v[:, 3] - v[:, 4]) / (2 * h)
        return torch.stack([torch.tanh(v[:, 0]), gx, gy], dim=-1)                   # (B, T, 3)

    def condition(self, coarse: torch.Tensor, sdf: torch.Tensor) -> torch.Tensor:
        """coarse (B, T, 2) metres, sdf (B or 1, rows, cols) metres -> the U-Net's global condition (B, cond_dim)."""
        B = coarse.shape[0]
        if sdf.shape[0] not in (1, B):
            raise ValueError(f"sdf batch {sdf.shape[0]} must be 1 or the trajectories' {B}")
        f = self.sdf_encoder(sdf).expand(B, -1)                                      # (B, E); one map encoded once
        probe = self._probe(sdf, coarse)                                              # (B, T, 3)
        return torch.cat([f, normalize_actions(coarse).flatten(1), probe.flatten(1)], dim=-1)

    def condition_batch(self, coarse: torch.Tensor, sdf: torch.Tensor) -> torch.Tensor:
        """`condition` of G episodes at once: coarse (G, n, T, 2) metres, sdf (G, rows, cols) -> (G n, cond_dim).

        The same numbers as G calls of `condition(coarse[g], sdf[g:g+1])`: f_SDF is encoded per map
        (its Linear would round a G-row batch differently), the read-outs and the normalisation are
        per point, done for all G at once.
        """
        G, n, T = coarse.shape[:3]
        f = torch.cat([self.sdf_encoder(sdf[g:g + 1]) for g in range(G)])              # (G, E)
        probe = self._probe(sdf, coarse.reshape(G, n * T, 2)).reshape(G * n, T, 3)       # (G n, T, 3)
        return torch.cat([f.repeat_interleave(n, 0), normalize_actions(coarse.reshape(G * n, T, 2)).flatten(1),
                          probe.flatten(1)], dim=-1)

    # ------------------------------------------------------------------ what the diffusion model denoises

    def _clean(self, target: torch.Tensor, coarse: torch.Tensor) -> torch.Tensor:
        """(B, T, 2) the clean sample for a target plan (metres): its normalised displacements, or with `residual`
        their difference from the coarse plan's (in [-2, 2]; the sampler clips its estimates to [-1, 1])."""
        x = normalize_actions(target)
        return x - normalize_actions(coarse) if self.config.residual else x

    def _positions(self, x: torch.Tensor, coarse: torch.Tensor) -> torch.Tensor:
        """(B, T, 2) metres from a (clean estimate of a) sample x (B, T, 2): `_clean`'s inverse."""
        if self.config.residual:
            x = (normalize_actions(coarse) + x).clamp(-1.0, 1.0)
        return unnormalize_actions(x)

    # ------------------------------------------------------------------ training (§5.2 loss)

    def loss(self, target: torch.Tensor, coarse: torch.Tensor, sdf: torch.Tensor,
             generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """L2 for a batch: target, coarse (B, T, 2) metres (expert, planner's), sdf (B, rows, cols) metres.

        Returns {"loss": noise + alpha * collision, "noise": MSE(eps), "collision": mean_i exp(-lam rho_i)}
        (scalars; the collision term read at the one-step clean estimate, module docstring).
        """
        cfg = self.config
        if target.shape != coarse.shape or target.shape[1:] != (cfg.horizon, 2):
            raise ValueError(f"target and coarse must both be (B, {cfg.horizon}, 2), got "
                             f"{tuple(target.shape)} and {tuple(coarse.shape)}")
        B = target.shape[0]
        x0 = self._clean(target, coarse)                                              # (B, T, 2)
        noise = torch.randn(x0.shape, generator=generator).to(x0.device)
        t = self.diffusion.random_timesteps(B, generator, x0.device)
        x_t = self.diffusion.add_noise(x0, noise, t)
        cond = self.condition(coarse.detach(), sdf)
        eps = self.unet(x_t, t, cond)
        noise_loss = F.mse_loss(eps, noise)
        x0_hat = self._positions(self.diffusion.x0_from_eps(x_t, eps, t), coarse.detach())   # (B, T, 2) metres
        rho = read_sdf(sdf, x0_hat, self.grid)                                        # (B, T)
        coll = collision_loss(rho, cfg.lam).mean()
        return {"loss": noise_loss + cfg.alpha * coll, "noise": noise_loss.detach(), "collision": coll.detach()}

    # ------------------------------------------------------------------ inference

    @torch.no_grad()
    def refine(self, coarse: torch.Tensor, sdf: torch.Tensor,
               generator: torch.Generator | None = None, sampler: str = "ddpm",
               denoise_steps: int | None = None) -> torch.Tensor:
        """Refined trajectories (n, T, 2) metres from coarse ones (n, T, 2) and the SDF (1 or n, rows, cols).

        One sample per coarse trajectory, all n in one batch, by `sampler` in `denoise_steps` K' steps
        (`diffusion.SAMPLERS`; the defaults: DDPM's trained 10 reverse steps).
        """
        cond = self.condition(coarse.float(), sdf.float())
        x = self.diffusion.sample(self.unet, cond, coarse.shape[0], generator, sampler=sampler,
                                  denoise_steps=denoise_steps)
        return self._positions(x, coarse.float())

    @torch.no_grad()
    def refine_batch(self, coarse: torch.Tensor, sdf: torch.Tensor, generators: list, sampler: str = "ddpm",
                     denoise_steps: int | None = None) -> torch.Tensor:
        """G episodes' samples refined in one U-Net pass per step: coarse (G, n, T, 2) metres, sdf (G, rows,
        cols) metres, one map per episode, generators: G -> refined (G, n, T, 2) metres.

        Row g equals `refine(coarse[g], sdf[g:g+1], generators[g], sampler, denoise_steps)` (bit for bit at n = 30 on one machine, one whose
        convolutions round a row alike in any batch, as this project's CPU; within fp32 rounding elsewhere; each
        episode's condition is computed on its own, the FiLM of every step at once: `ConditionalUnet1D.film_table`).
        """
        G, n = coarse.shape[:2]
        if sdf.shape[0] != G or len(generators) != G:
            raise ValueError(f"{G} episodes need {G} SDFs and generators, got {sdf.shape[0]} and {len(generators)}")
        cond = self.condition_batch(coarse.float(), sdf.float())                         # (G n, C)
        timesteps = self.diffusion.plan(sampler, denoise_steps)[0]                      # (K',) long
        films = self.unet.film_table(timesteps.to(cond.device), cond, per_row=True, groups=G)
        x = self.diffusion.sample_groups(lambda x, i: self.unet.forward_films(x, films[i]), n, generators,
                                         cond.device, sampler, denoise_steps)
        return self._positions(x, coarse.float().reshape(G * n, *coarse.shape[2:])).view(G, n, *x.shape[1:])

    @torch.no_grad()
    def refine_frame(self, coarse, depth, generator: torch.Generator | None = None, sampler: str = "ddpm",
                     denoise_steps: int | None = None):
        """One inference step of §5.2 for a policy: (refined (n, T, 2) float64 numpy, the frame's `LocalSDF`).

        coarse: (n, T, 2) agent-frame positions (numpy or torch), the planner's samples; depth: (H, W)
        metres, the current frame. The same map is shared by all n samples. sampler, denoise_steps: as `refine`.
        """
        from .sdf import LocalSDF

        sdf = self.sdf_from_depth(depth)                                              # (1, rows, cols), CPU
        dev = next(self.parameters()).device
        c = torch.as_tensor(coarse).float().to(dev)
        refined = self.refine(c, sdf.to(dev), generator, sampler=sampler, denoise_steps=denoise_steps)
        return refined.double().cpu().numpy(), LocalSDF(sdf[0], self.grid)
