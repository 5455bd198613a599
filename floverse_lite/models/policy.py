"""`PlannerPolicy`: a trained ThreeDiff planner that the evaluator drives (paper §5.1, §6; CONTRACT).

    policy = PlannerPolicy.load("data_samples/threediff.pt")        # samples.THREEDIFF_CHECKPOINT
    states = [policy.reset(Task("point", plan, goal_xy=goal)) for goal in goals]            # B episodes
    wps = policy.sample_batch(states, [(obs["rgb"], obs["depth"], obs["pose"]) for obs in views], n=30,
                              generators=[torch.Generator().manual_seed(b) for b in range(len(states))])
    # wps: (B, 30, 16, 2) agent-frame waypoints (x forward, y left, m), cumulative, waypoint 0 the first step ahead

What the policy is given (and nothing else): the task (goal type, the level's floor plan,
the goal position only when `Task.goal_xy` is set, the category or the goal image) and, per
step, the RGB-D view and the agent's world pose. Each episode's history lives in its own
`EpisodeState`, which `reset` returns and the caller owns; the policy holds no episode. A step
of B episodes (`sample_batch`) builds their B conditions in one pass (`conditions`, a pure
function of the states and the new frames: one encoder call for the B frames, one
`model.condition` call), records each new frame's features in its state (`observe`: encoded
once, `history` frames kept, oldest dropped), and denoises the B x n samples of K = 10 steps in
one U-Net pass per step. `sample(state, rgb, depth, pose, n, generator)` is the same step for one
episode. The inputs are built by `models.inputs`, the functions training samples are built with.

Floor-plan views at inference (`models.planviews`): `global` encodes the resized plan once per
task; `egocentric` crops it at each pose; `route` needs `Task.goal_xy` (point goals always; object and
image goals only when the evaluator gives the goal position, otherwise the route input is off, as
in half of training); `ego_route` gives both the crop and, where it can, the route; `none` gives nothing.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import torch

from ..geometry.typedrooms import goal_weights
from ..sim.episode import GOAL_TYPES, Task
from .checkpoint import load_planner, load_refiner
from .device import resolve_device
from .inputs import PATH_SPACING, depth_input, goal_point_input, history_input, image_input, path_input, route_input
from .labels import EMBED_DIM, LabelEmbeddings
from .planner import PlannerConfig, ThreeDiffPlanner
from .planviews import EgocentricView, RouteField, global_view, plan_image_view, uses_route
from .refiner import TrajectoryRefiner
from .rowwise import rows_alone
from .sdf import LocalSDF


def frame_tensors(rgb, depth, size: int, device) -> tuple[torch.Tensor, torch.Tensor]:
    """A frame as the encoders take it (`models.inputs`): rgb (1, 3, S, S) in [0, 1], depth (1, 1, S, S) m."""
    r = torch.from_numpy(image_input(rgb, size)).to(device).permute(2, 0, 1)[None].float() / 255.0
    d = torch.from_numpy(depth_input(depth, size)).to(device)[None, None]
    return r, d


def history_tensors(frames, poses, pose, L: int, device) -> tuple[dict, torch.Tensor, torch.Tensor]:
    """The cached features of the last k <= L frames and their world poses -> (features {"rgb", "depth"}
    (1, L, F) each, agent-frame poses (1, L, 3), mask (1, L) bool), padded as `models.inputs.history_input`."""
    index, mask, rel = history_input(np.stack(list(poses)), L, pose)
    idx = torch.from_numpy(index).to(device)
    feats = {key: torch.cat([f[key] for f in frames], 0)[idx][None] for key in ("rgb", "depth")}
    return (feats, torch.from_numpy(rel.astype(np.float32)).to(device)[None],
            torch.from_numpy(mask).to(device)[None])


def goal_point_tensor(goal_xy, pose, device) -> torch.Tensor:
    """(1, 2) the goal point in the agent frame at `pose` (zeros for None)."""
    return torch.from_numpy(goal_point_input(goal_xy, pose).astype(np.float32)).to(device)[None]


def route_tensor(route, pose, lookahead: float, device) -> torch.Tensor:
    """(1, 3) the route input at `pose` (`models.inputs.route_input`)."""
    return torch.from_numpy(route_input(route, pose, lookahead).astype(np.float32)).to(device)[None]


class PlannerPolicy:
    """A planner loaded from a checkpoint; `reset(task)` gives an episode's state, `sample_batch` steps episodes."""

    def __init__(self, model: ThreeDiffPlanner, device="cpu", refiner: TrajectoryRefiner | None = None):
        self.device = device = resolve_device(device)
        self.model = model.to(device).eval()
        self.config: PlannerConfig = model.config
        self.refiner = refiner.to(device).eval() if refiner is not None else None   # §5.2, models/refiner.py
        self._labels = None                         # the category embeddings, loaded at the first object goal

    @classmethod
    def load(cls, path, device="cpu", refiner=None) -> "PlannerPolicy":
        """A policy from a checkpoint written by `train` (its EMA weights), fp16 or fp32.

        device: where the networks run, "cpu" (the default), "cuda", "auto" (`models.device.resolve_device`)
        or a `torch.device`; the checkpoint is read onto the CPU and moved there, so a file saved on
        any machine loads on any other. Only the networks and their inputs move: frames, poses and
        the refiner's depth -> SDF stay on the CPU, generators are CPU ones (`models.device`), and
        `sample_batch` returns CPU float64 numpy on every device.

        refiner: a refiner checkpoint path (`train-refiner`) or a `TrajectoryRefiner` to refine the
        planner's samples with; None uses the one stored in the planner checkpoint under "refiner",
        if any (then `sample_batch(..., refine=True)` returns refined trajectories).
        """
        model, stored = load_planner(path)
        if refiner is None:
            refiner = stored
        elif not isinstance(refiner, TrajectoryRefiner):
            refiner, _ = load_refiner(refiner)
        return cls(model, device, refiner)

    # ------------------------------------------------------------------ episode
    def reset(self, task: Task) -> "EpisodeState":
        """Start an episode: a fresh `EpisodeState` (empty frame-feature cache, the goal and floor-plan inputs).

        The caller owns the state and passes it to every call of that episode; the policy keeps none, so
        one policy serves any number of episodes at once.
        """
        _check_task(task, self.config.modalities)
        c, dev = self.config, self.device
        goal_xy = None if task.goal_xy is None else np.asarray(task.goal_xy, float).reshape(2)
        label = torch.zeros(1, EMBED_DIM, device=dev)
        if task.goal_type == "object":
            if self._labels is None:
                self._labels = LabelEmbeddings()
            label = torch.from_numpy(self._labels.vector(task.category)).to(dev)[None]
        with torch.no_grad(), rows_alone(self.model):
            goal_image_feat = None
            # the rooms channel's weights (plan_rooms): the category's prior, or the room the goal view shows
            room_w = goal_weights(c.room_prior, task.category if task.goal_type == "object" else None)
            if task.goal_type == "image":
                g = torch.from_numpy(image_input(np.asarray(task.goal_image, np.uint8), c.image_size)).to(dev)
                g = g.permute(2, 0, 1)[None].float() / 255.0                       # (1, 3, S, S) in [0, 1]
                goal_image_feat = self.model.encode_goal_image(g)
                if c.image_rooms:
                    room_w = self.model.room_guess.weights(g)[0].cpu().numpy()
            plan_feat = None
            if c.plan_view == "global":
                p = torch.from_numpy(global_view(task.floor_plan, c.plan_size)).to(dev)[None, None]
                plan_feat = self.model.encode_plan(p)
        return EpisodeState(
            task=task, frames=deque(maxlen=c.history), poses=deque(maxlen=c.history),
            walked=deque(maxlen=WALKED),
            goal_mask=torch.tensor([[GOAL_TYPES.index(task.goal_type) == i for i in range(3)]],
                                   dtype=torch.float32, device=dev),
            goal_xy=goal_xy, label=label, goal_image_feat=goal_image_feat, plan_feat=plan_feat,
            route=(RouteField(task.floor_plan, goal_xy) if uses_route(c.plan_view) and goal_xy is not None else None),
            ego=(EgocentricView(task.floor_plan, c.plan_size, c.ego_resolution, task.rooms, room_w)
                 if plan_image_view(c.plan_view) == "egocentric"
                 else None))

    def route_subgoal(self, state: "EpisodeState", pose) -> np.ndarray | None:
        """(2,) agent-frame sub-goal the episode's route view gives at world `pose` (3,), or None when there is none."""
        route = state.route
        return None if route is None else route.subgoal(np.asarray(pose, float), self.config.route_lookahead)

    # ------------------------------------------------------------------ one step of B episodes
    @torch.no_grad()
    def sample_batch(self, states: list, frames: list, n: int, generators: list, refine: bool = True,
                     sampler: str = "ddpm", denoise_steps: int | None = None) -> np.ndarray:
        """One inference step of B episodes: (B, n, 16, 2) float64 agent-frame waypoints (x forward, y left,
        m; cumulative positions, waypoint 0 the first step ahead), episode b's at its pose.

        states: B `EpisodeState`s (distinct episodes, `reset`'s returns); frames: B (rgb (H, W, 3) uint8,
        depth (H, W) or (H, W, 1) float32 metres, pose (3,) world [x, y, yaw]); generators: B CPU
        torch.Generators, one per episode (the samples are then reproducible, and equal within fp32
        rounding on another device: the noise is drawn on the CPU and moved, `models.device`). With a refiner and
        refine=True, each episode's n samples are refined (§5.2: depth -> BEV -> SDF, one map per episode; a
        refiner of `coarse="mean"` refines their mean n times) and the refined trajectories returned;
        refine=False returns the planner's own. sampler and denoise_steps (`models.diffusion.SAMPLERS`, K' <= the
        trained steps, None: all) are used by the planner and the refiner alike; the defaults are the paper's DDPM in
        10 steps.

        The step is: `conditions` (a pure function of the states and frames: the B frames encoded in one
        call, the B conditions in one `model.condition` call), then `observe` (each state records its new
        frame's features, pose and depth: the only change to the states), then the B x n trajectories
        denoised together, one U-Net pass per denoising step. Episode b's result is the one it gets in a
        batch of its own, bit for bit on one machine (`models.rowwise`; at the protocol's n = 30, where
        the U-Net's convolutions round a batch's rows alike; within ~1e-7 m at some other n), and within
        fp32 rounding of that on another CPU.
        """
        B = len(states)
        if not (B == len(frames) == len(generators)) or B == 0:
            raise ValueError(f"sample_batch needs as many states, frames and generators (>= 1), got "
                             f"{B}, {len(frames)}, {len(generators)}")
        if len({id(s) for s in states}) != B:
            raise ValueError("sample_batch got the same episode state twice; each episode needs its own reset()")
        cond, feats = self.conditions(states, frames)                                   # (B, C), B frame features
        for st, f, (_, depth, pose) in zip(states, feats, frames):
            self.observe(st, f, pose, depth)
        out = self.model.sample_actions_batch(cond, n, generators, sampler, denoise_steps)  # (B, n, T, 2)
        if self.refiner is not None and refine:
            sdfs = torch.cat([self._local_sdf(st, pose) for st, (_, _, pose) in zip(states, frames)])  # (B, R, C) CPU
            if self.refiner.config.coarse == "mean":    # the samples' mean, refined n times (RefinerConfig.coarse)
                out = out.mean(1, keepdim=True).expand_as(out).contiguous()
            out = self.refiner.refine_batch(out, sdfs.to(out.device), generators, sampler, denoise_steps)
            for b, st in enumerate(states):
                st.sdf = LocalSDF(sdfs[b], self.refiner.grid)
        return out.double().cpu().numpy()

    def _local_sdf(self, state: "EpisodeState", pose) -> torch.Tensor:
        """(1, rows, cols) the refiner's SDF at this step: of the last depth frame (the paper), or of the episode's
        depth memory with that frame added (`RefinerConfig.sdf_source` "memory", `models.memory`)."""
        if self.refiner.config.sdf_source == "frame":
            return self.refiner.sdf_from_depth(state.depth)
        if state.memory is None:
            state.memory = self.refiner.new_memory()
        state.memory.add(state.depth, pose)                       # the believed pose: all the agent knows
        return self.refiner.sdf_from_memory(state.memory, pose)

    def sample(self, state: "EpisodeState", rgb, depth, pose, n: int, generator: torch.Generator,
               refine: bool = True, sampler: str = "ddpm", denoise_steps: int | None = None) -> np.ndarray:
        """(n, 16, 2) float64 waypoints of one episode: `sample_batch` with this episode alone."""
        return self.sample_batch([state], [(rgb, depth, pose)], n, [generator], refine, sampler, denoise_steps)[0]

    @torch.no_grad()
    def conditions(self, states: list, frames: list) -> tuple[torch.Tensor, list]:
        """The conditions (B, cond_dim) of B episodes at their new frames, and each new frame's features.

        A pure function: the states are read, not changed (`observe` records a frame). The B frames are
        encoded in one encoder call and the B episodes' inputs (histories with the new frame last, goal
        inputs, plan views, route and path inputs) stacked into batched tensors for one `model.condition`
        call, every row computed as it would be alone (`models.rowwise.rows_alone`). Returns (cond,
        [{"rgb", "depth"} (1, F) each] per episode).
        """
        c, dev, m = self.config, self.device, self.model
        t = [frame_tensors(rgb, depth, c.image_size, dev) for rgb, depth, _ in frames]
        r, d = torch.cat([x[0] for x in t]), torch.cat([x[1] for x in t])              # (B, 3, S, S), (B, 1, S, S)
        poses = [np.asarray(pose, float).reshape(3) for _, _, pose in frames]
        with rows_alone(m):
            f = m.encode_frames(r, d)                                                   # {"rgb", "depth"} (B, F)
            new = [{k: v[b:b + 1] for k, v in f.items()} for b in range(len(frames))]
            hist = [history_tensors(_then(st.frames, x, c.history), _then(st.poses, p, c.history), p, c.history, dev)
                    for st, x, p in zip(states, new, poses)]                              # the new frame last
            feats = {k: torch.cat([h[0][k] for h in hist]) for k in ("rgb", "depth")}  # (B, L, F) each
            hist_pose, hist_mask = torch.cat([h[1] for h in hist]), torch.cat([h[2] for h in hist])
            gp = torch.cat([goal_point_tensor(st.goal_xy if st.task.goal_type == "point" else None, p, dev)
                            for st, p in zip(states, poses)])                            # (B, 2)
            cond = m.condition(feats, hist_pose, hist_mask, gp, self._goal_image_inputs(states, r),
                               torch.cat([st.label for st in states]), torch.cat([st.goal_mask for st in states]),
                               self._plan_inputs(states, poses), self._route_inputs(states, poses),
                               self._path_inputs(states, poses))
        return cond, new

    def observe(self, state: "EpisodeState", features: dict, pose, depth) -> None:
        """Record a step's frame in its episode: its features (`conditions`), world pose (3,) and depth (H, W) m."""
        pose = np.asarray(pose, float).reshape(3)
        state.frames.append(features)
        state.poses.append(pose)
        state.walked.append(pose[:2])
        d = np.asarray(depth, np.float32)
        state.depth, state.sdf = (d[..., 0] if d.ndim == 3 else d), None

    def _goal_image_inputs(self, states, rgb: torch.Tensor) -> torch.Tensor:
        """(B, 2F): [E(I_t), E(g_image)] of the image-goal episodes (their views in one call), zeros elsewhere."""
        F = self.config.feat_dim
        out = torch.zeros(len(states), 2 * F, device=self.device)
        image = [b for b, st in enumerate(states) if st.goal_image_feat is not None]
        if image:
            now = self.model.encode_goal_view(rgb[image])                                # (I, F)
            out[image] = torch.cat([now, torch.cat([states[b].goal_image_feat for b in image])], -1)
        return out

    def _plan_inputs(self, states, poses) -> torch.Tensor | None:
        """(B, F) plan features: the task's global ones, or the egocentric crops at `poses` in one call (with
        `plan_visited`, each with the band of the path walked up to the new pose as a second channel; with
        `plan_rooms`, the goal's rooms of the task's typed rooms as the last)."""
        if states[0].ego is not None:
            visited, rooms = self.config.plan_visited, self.config.plan_rooms
            crops = np.stack([st.ego.channels(p, np.stack(_then(st.walked, p[:2], WALKED)) if visited else None,
                                              rooms) for st, p in zip(states, poses)])  # (B, C, P, P)
            return self.model.encode_plan(torch.from_numpy(crops).to(self.device))
        if states[0].plan_feat is not None:
            return torch.cat([st.plan_feat for st in states])
        return None

    def _route_inputs(self, states, poses) -> torch.Tensor | None:
        """(B, 3) route inputs at `poses` (`models.inputs.route_input`), or None without a route view."""
        if not uses_route(self.config.plan_view):
            return None
        return torch.cat([route_tensor(st.route, p, self.config.route_lookahead, self.device)
                          for st, p in zip(states, poses)])

    def _path_inputs(self, states, poses) -> torch.Tensor | None:
        """(B, K, 2) walked-path inputs, the new pose last (`models.inputs.path_input`), or None without one."""
        c = self.config
        if not c.path_points:
            return None
        paths = [path_input(np.stack(_then(st.walked, p[:2], WALKED)), p, c.path_points, PATH_SPACING)
                 for st, p in zip(states, poses)]
        return torch.from_numpy(np.stack(paths).astype(np.float32)).to(self.device)

    def sdf(self, state: "EpisodeState") -> LocalSDF:
        """The SDF of the episode's last depth frame (`models.sdf.LocalSDF`, agent frame of that pose).

        `sdf(state).clearance(trajs)` reads the distance to the nearest obstacle seen at waypoints (..., 2),
        e.g. to pick the safest of the samples. The refiner's grid and camera when there is a refiner,
        the paper's 20 x 50 grid and the kit's camera otherwise.
        """
        if state.depth is None:
            raise RuntimeError("sdf() needs a depth frame: call sample_batch() with this episode first")
        if state.sdf is None:
            if self.refiner is not None:
                state.sdf = LocalSDF(self.refiner.sdf_from_depth(state.depth)[0], self.refiner.grid)
            else:
                state.sdf = LocalSDF.from_depth(state.depth)
        return state.sdf


WALKED = 64   # world positions an episode keeps for the path input (far more than its K points 10 cm apart need)


def _then(kept, item, k: int) -> list:
    """The last k of `kept` (a state's deque) followed by `item`, without changing `kept`."""
    return [*kept, item][-k:]


def _check_task(task: Task, modalities) -> None:
    """Raise ValueError unless `task` is complete for its goal type and a goal type the planner serves."""
    if task.goal_type not in GOAL_TYPES:
        raise ValueError(f"goal_type must be one of {GOAL_TYPES}, not {task.goal_type!r}")
    if task.goal_type == "point" and task.goal_xy is None:
        raise ValueError("a point-goal Task needs goal_xy")
    if task.goal_type == "object" and not task.category:
        raise ValueError("an object-goal Task needs a category")
    if task.goal_type == "image" and task.goal_image is None:
        raise ValueError("an image-goal Task needs goal_image")
    if task.goal_type not in modalities:
        raise ValueError(f"this planner was trained for {modalities} goals, not {task.goal_type!r}")


@dataclass
class EpisodeState:
    """What one episode of a `PlannerPolicy` holds (`reset` makes it; the agent owns it).

    frames: per-frame features {"rgb", "depth"} (1, F) each of the last `history` frames, oldest first;
    poses: their world poses (3,); walked: the world positions (2,) of the last 64 calls, for the path
    input (far more than its K points 10 cm apart need); the task's tensors (goal mask (1, 3), label
    (1, 384), goal-image features (1, F) or None, global plan features or None) and floor-plan views (route
    field, egocentric view); depth / sdf: the last depth frame (H, W) metres and its SDF (for
    `PlannerPolicy.sdf`); memory: the episode's obstacles for a refiner that reads its depth memory.
    """

    task: Task
    frames: deque
    poses: deque
    walked: deque
    goal_mask: torch.Tensor
    goal_xy: np.ndarray | None
    label: torch.Tensor
    goal_image_feat: torch.Tensor | None
    plan_feat: torch.Tensor | None
    route: RouteField | None
    ego: EgocentricView | None
    depth: np.ndarray | None = None
    sdf: LocalSDF | None = None
    memory: object | None = None      # a `models.memory.DepthMemory` for a refiner that reads one, made at first use
