"""`PlannerPolicy`: a trained ThreeDiff planner that the evaluator drives (paper §5.1, §6; CONTRACT).

    policy = PlannerPolicy.load("data_samples/planner_lite_route.pt")
    policy.reset(Task(goal_type="point", floor_plan=plan, goal_xy=goal, category=None, goal_image=None))
    wps = policy.sample(obs["rgb"], obs["depth"], obs["pose"], n=30, generator=torch.Generator().manual_seed(0))
    # wps: (30, 16, 2) agent-frame waypoints (x forward, y left, m), cumulative, waypoint 0 the first step ahead

What the policy is given (and nothing else): the task (goal type, the level's floor plan,
the goal position only when `Task.goal_xy` is set, the category or the goal image) and, per
step, the RGB-D view and the agent's world pose. Each episode's history lives in its own
`EpisodeState`, which `reset` returns and the caller owns: each step's frame is encoded once
and its features cached there (`history` frames, oldest dropped), so a step costs one frame's
encoders plus N samples of K = 10 denoising steps in one batch. One loaded policy serves any
number of episodes: `sample_batch(states, frames, n, generators)` answers B episodes' steps in
one U-Net pass per denoising step (what the lock-step evaluator calls), and `sample(...,
state=)` one of them; without `state`, `sample` uses the last `reset`'s episode, as above.
The inputs are built by `models.inputs`, the functions training samples are built with.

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

from ..sim.episode import GOAL_TYPES, Task
from .checkpoint import load_planner, load_refiner
from .inputs import PATH_SPACING, depth_input, goal_point_input, history_input, image_input, path_input, route_input
from .labels import EMBED_DIM, LabelEmbeddings
from .planner import PlannerConfig, ThreeDiffPlanner
from .planviews import EgocentricView, RouteField, global_view, plan_image_view, uses_route
from .refiner import TrajectoryRefiner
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
    """A planner loaded from a checkpoint; `reset(task)` then `sample(...)` at each step."""

    def __init__(self, model: ThreeDiffPlanner, device="cpu", refiner: TrajectoryRefiner | None = None):
        self.model = model.to(device).eval()
        self.config: PlannerConfig = model.config
        self.device = torch.device(device)
        self.refiner = refiner.to(device).eval() if refiner is not None else None   # §5.2, models/refiner.py
        self._state: EpisodeState | None = None     # the default episode (the last reset), for one-episode calls
        self._labels = None

    @classmethod
    def load(cls, path, device="cpu", refiner=None) -> "PlannerPolicy":
        """A policy from a checkpoint written by `train` (its EMA weights), fp16 or fp32.

        refiner: a refiner checkpoint path (`train-refiner`) or a `TrajectoryRefiner` to refine the
        planner's samples with; None uses the one stored in the planner checkpoint under "refiner",
        if any (then `sample(..., refine=True)` returns refined trajectories).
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

        The caller owns the state and passes it to `sample` / `sample_batch`; one policy serves any number
        of episodes at once. The state is also kept as this policy's default episode, for the
        one-episode calls (`sample(...)` without `state`).
        """
        if task.goal_type not in GOAL_TYPES:
            raise ValueError(f"goal_type must be one of {GOAL_TYPES}, not {task.goal_type!r}")
        c, dev = self.config, self.device
        if task.goal_type == "point" and task.goal_xy is None:
            raise ValueError("a point-goal Task needs goal_xy")
        if task.goal_type == "object" and not task.category:
            raise ValueError("an object-goal Task needs a category")
        if task.goal_type == "image" and task.goal_image is None:
            raise ValueError("an image-goal Task needs goal_image")
        if task.goal_type not in c.modalities:
            raise ValueError(f"this planner was trained for {c.modalities} goals, not {task.goal_type!r}")
        goal_xy = None if task.goal_xy is None else np.asarray(task.goal_xy, float).reshape(2)
        label = torch.zeros(1, EMBED_DIM, device=dev)
        if task.goal_type == "object":
            if self._labels is None:
                self._labels = LabelEmbeddings()
            label = torch.from_numpy(self._labels.vector(task.category)).to(dev)[None]
        with torch.no_grad():
            goal_image_feat = None
            if task.goal_type == "image":
                g = torch.from_numpy(image_input(np.asarray(task.goal_image, np.uint8), c.image_size)).to(dev)
                goal_image_feat = self.model.encode_goal_image(g.permute(2, 0, 1)[None].float() / 255.0)
            plan_feat = None
            if c.plan_view == "global":
                p = torch.from_numpy(global_view(task.floor_plan, c.plan_size)).to(dev)[None, None]
                plan_feat = self.model.encode_plan(p)
        state = EpisodeState(
            task=task, frames=deque(maxlen=c.history), poses=deque(maxlen=c.history),
            walked=deque(maxlen=64),
            goal_mask=torch.tensor([[GOAL_TYPES.index(task.goal_type) == i for i in range(3)]],
                                   dtype=torch.float32, device=dev),
            goal_xy=goal_xy, label=label, goal_image_feat=goal_image_feat, plan_feat=plan_feat,
            route=(RouteField(task.floor_plan, goal_xy) if uses_route(c.plan_view) and goal_xy is not None else None),
            ego=(EgocentricView(task.floor_plan, c.plan_size, c.ego_resolution)
                 if plan_image_view(c.plan_view) == "egocentric"
                 else None))
        self._state = state
        return state

    def _episode(self, state: "EpisodeState | None") -> "EpisodeState":
        state = self._state if state is None else state
        if state is None:
            raise RuntimeError("call reset(task) before sample()")
        return state

    @property
    def task(self) -> Task | None:
        """The task of the default episode (the last `reset`), or None."""
        return None if self._state is None else self._state.task

    @property
    def _frames(self):
        return self._episode(None).frames

    @property
    def route(self) -> RouteField | None:
        """The route field of the default episode (plan_view "route" or "ego_route" with a known goal position),
        else None."""
        return None if self._state is None else self._state.route

    def route_subgoal(self, pose, state: "EpisodeState | None" = None) -> np.ndarray | None:
        """(2,) agent-frame sub-goal the route view gives at `pose`, or None when there is none."""
        route = self._episode(state).route if (state is not None or self._state is not None) else None
        return None if route is None else route.subgoal(np.asarray(pose, float), self.config.route_lookahead)

    @torch.no_grad()
    def condition(self, rgb, depth, pose, state: "EpisodeState | None" = None) -> torch.Tensor:
        """Encode the new frame (once: its features join the episode's cache) and return the condition (1, cond_dim).

        state: the episode (`reset`'s return; None: the default episode).
        """
        st = self._episode(state)
        c, dev, m = self.config, self.device, self.model
        r, d = frame_tensors(rgb, depth, c.image_size, dev)
        pose = np.asarray(pose, float).reshape(3)
        st.frames.append(m.encode_frames(r, d))
        st.poses.append(pose)
        st.walked.append(pose[:2])
        feats, hist_pose, hist_mask = history_tensors(st.frames, st.poses, pose, c.history, dev)
        gp = goal_point_tensor(st.goal_xy if st.task.goal_type == "point" else None, pose, dev)
        gfeat = torch.zeros(1, 2 * c.feat_dim, device=dev)
        if st.goal_image_feat is not None:
            gfeat = torch.cat([m.encode_goal_view(r), st.goal_image_feat], -1)
        plan_feat, route = st.plan_feat, None
        if st.ego is not None:
            plan_feat = m.encode_plan(torch.from_numpy(st.ego.crop(pose)).to(dev)[None, None])
        if uses_route(c.plan_view):
            route = route_tensor(st.route, pose, c.route_lookahead, dev)
        path = None
        if c.path_points:
            path = torch.from_numpy(path_input(np.stack(list(st.walked)), pose, c.path_points, PATH_SPACING)
                                    .astype(np.float32)).to(dev)[None]
        return m.condition(feats, hist_pose, hist_mask, gp, gfeat, st.label, st.goal_mask, plan_feat, route, path)

    @torch.no_grad()
    def sample(self, rgb, depth, pose, n: int, generator: torch.Generator, refine: bool = True,
               state: "EpisodeState | None" = None) -> np.ndarray:
        """(n, 16, 2) float64 agent-frame waypoints at `pose` (x forward, y left, m; cumulative positions).

        rgb (H, W, 3) uint8; depth (H, W) or (H, W, 1) float32 metres; pose (3,) world [x, y, yaw];
        generator: a CPU torch.Generator (the samples are then reproducible). With a refiner and
        refine=True, the planner's n samples are each refined (§5.2: depth -> BEV -> SDF, one map for
        all n) and the refined trajectories returned; refine=False returns the planner's own.
        state: the episode (`reset`'s return; None: the default episode). The same numbers as
        `sample_batch` with this one episode.
        """
        return self.sample_batch([self._episode(state)], [(rgb, depth, pose)], n, [generator], refine)[0]

    @torch.no_grad()
    def sample_batch(self, states: list, frames: list, n: int, generators: list, refine: bool = True) -> list:
        """One inference step of B episodes at once: a list of B (n, 16, 2) float64 arrays (as `sample`).

        states: B `EpisodeState`s (distinct episodes); frames: B (rgb, depth, pose) as `sample` takes
        them; generators: B CPU generators, one per episode. Each episode's frame is encoded and its
        condition built on its own (torch's matrix products round a one-row batch differently from a
        many-row one, so this keeps an episode's numbers independent of its batch mates); the B x n
        trajectories are then denoised together, one U-Net pass per step, each episode's condition
        broadcast over its n samples, and refined likewise with one SDF per episode. Episode b's result
        equals a one-episode call's: bit for bit at the protocol's n = 30 on this project's CPU, within
        ~1e-7 m at some other n, where oneDNN's convolutions round a batch's rows differently (tested).
        """
        B = len(states)
        if not (B == len(frames) == len(generators)) or B == 0:
            raise ValueError(f"sample_batch needs as many states, frames and generators (>= 1), got "
                             f"{B}, {len(frames)}, {len(generators)}")
        if len({id(s) for s in states}) != B:
            raise ValueError("sample_batch got the same episode state twice; each episode needs its own reset()")
        cond = torch.cat([self.condition(rgb, depth, pose, st) for st, (rgb, depth, pose) in zip(states, frames)])
        out = self.model.sample_actions_batch(cond, n, generators)                     # (B, n, T, 2)
        for st, (_, depth, _) in zip(states, frames):
            d = np.asarray(depth, np.float32)
            st.depth, st.sdf = (d[..., 0] if d.ndim == 3 else d), None
        if self.refiner is not None and refine:
            sdfs = torch.cat([self.refiner.sdf_from_depth(st.depth) for st in states])   # (B, rows, cols)
            out = self.refiner.refine_batch(out.cpu(), sdfs, generators)
            for b, st in enumerate(states):
                st.sdf = LocalSDF(sdfs[b], self.refiner.grid)
        return list(out.double().cpu().numpy())

    def sdf(self, state: "EpisodeState | None" = None) -> LocalSDF:
        """The SDF of the last depth frame given to `sample` (`models.sdf.LocalSDF`, agent frame of that pose).

        `sdf().clearance(trajs)` reads the distance to the nearest obstacle seen at waypoints (..., 2),
        e.g. to pick the safest of the samples. The refiner's grid and camera when there is a refiner,
        the paper's 20 x 50 grid and the kit's camera otherwise. state: the episode (None: the default).
        """
        st = self._state if state is None else state
        if st is None or st.depth is None:
            raise RuntimeError("sdf() needs a depth frame: call sample() first")
        if st.sdf is None:
            if self.refiner is not None:
                st.sdf = LocalSDF(self.refiner.sdf_from_depth(st.depth)[0], self.refiner.grid)
            else:
                st.sdf = LocalSDF.from_depth(st.depth)
        return st.sdf


@dataclass
class EpisodeState:
    """What one episode of a `PlannerPolicy` holds (`reset` makes it; the agent owns it).

    frames: per-frame features {"rgb", "depth"} (1, F) each of the last `history` frames, oldest first;
    poses: their world poses (3,); walked: the world positions (2,) of the last 64 calls, for the path
    input (far more than its K points 10 cm apart need); the task's tensors (goal mask (1, 3), label
    (1, 384), goal-image features (1, F) or None, global plan features or None) and floor-plan views (route
    field, egocentric view); depth / sdf: the last depth frame (H, W) metres and its SDF (for
    `PlannerPolicy.sdf`).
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
