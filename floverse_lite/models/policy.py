"""`PlannerPolicy`: a trained ThreeDiff planner that the evaluator drives (paper §5.1, §6; CONTRACT).

    policy = PlannerPolicy.load("data_samples/planner_lite_route.pt")
    policy.reset(Task(goal_type="point", floor_plan=plan, goal_xy=goal, category=None, goal_image=None))
    wps = policy.sample(obs["rgb"], obs["depth"], obs["pose"], n=30, generator=torch.Generator().manual_seed(0))
    # wps: (30, 16, 2) agent-frame waypoints (x forward, y left, m), cumulative, waypoint 0 the first step ahead

What the policy is given (and nothing else): the task (goal type, the level's floor plan,
the goal position only when `Task.goal_xy` is set, the category or the goal image) and, per
step, the RGB-D view and the agent's world pose. It keeps its own history: each step's frame
is encoded once and its features cached (`history` frames, oldest dropped), so a step costs
one frame's encoders plus N samples of K = 10 denoising steps in one batch.

Floor-plan views at inference (`models.planviews`): `global` encodes the resized plan once per
task; `egocentric` crops it at each pose; `route` needs `Task.goal_xy` (point goals always; object and
image goals only when the evaluator gives the goal position, otherwise the route input is off, as
in half of training); `none` gives nothing.
"""
from __future__ import annotations

from collections import deque

import numpy as np
import torch

from ..geometry.frames import to_agent_frame
from ..sim.episode import GOAL_TYPES, Task
from .checkpoint import load_planner, load_refiner
from .labels import EMBED_DIM, LabelEmbeddings
from .planner import PlannerConfig, ThreeDiffPlanner
from .planviews import EgocentricView, RouteField, global_view
from .refiner import TrajectoryRefiner
from .sdf import LocalSDF


def _resize(img: np.ndarray, size: int) -> np.ndarray:
    import cv2

    if img.shape[0] == size and img.shape[1] == size:
        return img
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)


class PlannerPolicy:
    """A planner loaded from a checkpoint; `reset(task)` then `sample(...)` at each step."""

    def __init__(self, model: ThreeDiffPlanner, device="cpu", refiner: TrajectoryRefiner | None = None):
        self.model = model.to(device).eval()
        self.config: PlannerConfig = model.config
        self.device = torch.device(device)
        self.refiner = refiner.to(device).eval() if refiner is not None else None   # §5.2, models/refiner.py
        self._depth = None           # the last depth frame given to sample(), for sdf()
        self._sdf: LocalSDF | None = None
        self.task: Task | None = None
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
    def reset(self, task: Task) -> None:
        """Start an episode: clears the frame-feature cache and prepares the goal and floor-plan inputs."""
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
        self.task = task
        self._depth, self._sdf = None, None
        self._frames: deque = deque(maxlen=c.history)     # per-frame features {"rgb", "depth"} (1, F) each
        self._poses: deque = deque(maxlen=c.history)      # world poses of those frames
        self._mask = torch.tensor([[GOAL_TYPES.index(task.goal_type) == i for i in range(3)]],
                                  dtype=torch.float32, device=dev)
        self._goal_xy = None if task.goal_xy is None else np.asarray(task.goal_xy, float).reshape(2)
        self._label = torch.zeros(1, EMBED_DIM, device=dev)
        if task.goal_type == "object":
            if self._labels is None:
                self._labels = LabelEmbeddings()
            self._label = torch.from_numpy(self._labels.vector(task.category)).to(dev)[None]
        with torch.no_grad():
            self._goal_image_feat = None
            if task.goal_type == "image":
                g = torch.from_numpy(_resize(np.asarray(task.goal_image, np.uint8), c.image_size)).to(dev)
                self._goal_image_feat = self.model.encode_goal_image(g.permute(2, 0, 1)[None].float() / 255.0)
            self._route = (RouteField(task.floor_plan, self._goal_xy)
                           if c.plan_view == "route" and self._goal_xy is not None else None)
            self._ego = (EgocentricView(task.floor_plan, c.plan_size, c.ego_resolution)
                         if c.plan_view == "egocentric" else None)
            self._plan_feat = None
            if c.plan_view == "global":
                p = torch.from_numpy(global_view(task.floor_plan, c.plan_size)).to(dev)[None, None]
                self._plan_feat = self.model.encode_plan(p)

    @property
    def route(self) -> RouteField | None:
        """The route field of this task (plan_view "route" with a known goal position), else None."""
        return self._route

    def route_subgoal(self, pose) -> np.ndarray | None:
        """(2,) agent-frame sub-goal the route view gives at `pose`, or None when there is none."""
        return None if self._route is None else self._route.subgoal(np.asarray(pose, float), self.config.route_lookahead)

    @torch.no_grad()
    def condition(self, rgb, depth, pose) -> torch.Tensor:
        """Encode the new frame (once: its features join the cache) and return the condition (1, cond_dim)."""
        if self.task is None:
            raise RuntimeError("call reset(task) before sample()")
        c, dev, m = self.config, self.device, self.model
        S = c.image_size
        rgb = np.asarray(rgb)
        depth = np.asarray(depth, np.float32)
        depth = depth[..., 0] if depth.ndim == 3 else depth
        r = torch.from_numpy(_resize(rgb.astype(np.uint8), S)).to(dev).permute(2, 0, 1)[None].float() / 255.0
        d = torch.from_numpy(_resize(depth, S)).to(dev)[None, None]
        pose = np.asarray(pose, float).reshape(3)
        self._frames.append(m.encode_frames(r, d))
        self._poses.append(pose)
        L, k = c.history, len(self._frames)
        feats = {key: torch.cat([f[key] for f in self._frames], 0) for key in ("rgb", "depth")}   # (k, F)
        poses = np.stack(list(self._poses))
        if k < L:   # pad the front with the oldest frame, masked, as in training
            feats = {key: torch.cat([v[:1].expand(L - k, -1), v], 0) for key, v in feats.items()}
            poses = np.concatenate([np.repeat(poses[:1], L - k, 0), poses])
        hist_mask = torch.tensor([[i >= L - k for i in range(L)]], device=dev)
        hist_pose = torch.from_numpy(to_agent_frame(poses, pose).astype(np.float32)).to(dev)[None]
        gp = torch.zeros(1, 2, device=dev)
        if self.task.goal_type == "point":
            gp = torch.from_numpy(to_agent_frame(self._goal_xy[None], pose).astype(np.float32)).to(dev)
        gfeat = torch.zeros(1, 2 * c.feat_dim, device=dev)
        if self._goal_image_feat is not None:
            gfeat = torch.cat([m.encode_goal_view(r), self._goal_image_feat], -1)
        plan_feat, route = self._plan_feat, None
        if self._ego is not None:
            plan_feat = m.encode_plan(torch.from_numpy(self._ego.crop(pose)).to(dev)[None, None])
        if c.plan_view == "route":
            sub = self.route_subgoal(pose)
            route = torch.zeros(1, 3, device=dev) if sub is None else torch.tensor(
                [[sub[0], sub[1], 1.0]], dtype=torch.float32, device=dev)
        return m.condition({key: v[None] for key, v in feats.items()}, hist_pose, hist_mask, gp, gfeat,
                           self._label, self._mask, plan_feat, route)

    @torch.no_grad()
    def sample(self, rgb, depth, pose, n: int, generator: torch.Generator, refine: bool = True) -> np.ndarray:
        """(n, 16, 2) float64 agent-frame waypoints at `pose` (x forward, y left, m; cumulative positions).

        rgb (H, W, 3) uint8; depth (H, W) or (H, W, 1) float32 metres; pose (3,) world [x, y, yaw];
        generator: a CPU torch.Generator (the samples are then reproducible). With a refiner and
        refine=True, the planner's n samples are each refined (§5.2: depth -> BEV -> SDF, one map for
        all n) and the refined trajectories returned; refine=False returns the planner's own.
        """
        cond = self.condition(rgb, depth, pose)
        out = self.model.sample_actions(cond, n, generator)
        d = np.asarray(depth, np.float32)
        self._depth, self._sdf = (d[..., 0] if d.ndim == 3 else d), None
        if self.refiner is not None and refine:
            refined, self._sdf = self.refiner.refine_frame(out.cpu(), self._depth, generator)
            return refined
        return out.double().cpu().numpy()

    def sdf(self) -> LocalSDF:
        """The SDF of the last depth frame given to `sample` (`models.sdf.LocalSDF`, agent frame of that pose).

        `sdf().clearance(trajs)` reads the distance to the nearest obstacle seen at waypoints (..., 2),
        e.g. to pick the safest of the samples. The refiner's grid and camera when there is a refiner,
        the paper's 20 x 50 grid and the kit's camera otherwise.
        """
        if self._depth is None:
            raise RuntimeError("sdf() needs a depth frame: call sample() first")
        if self._sdf is None:
            if self.refiner is not None:
                self._sdf = LocalSDF(self.refiner.sdf_from_depth(self._depth)[0], self.refiner.grid)
            else:
                self._sdf = LocalSDF.from_depth(self._depth)
        return self._sdf
