"""The refiner on the planner's own plans, frame by frame (paper §5.2; notebook 08).

At a waypoint t of a recorded episode, the planner (a `PlannerPolicy`) is given the task and the
frames it would have seen while walking, and draws n coarse plans; the refiner re-generates each
from the frame's SDF. `coarse_and_refined` returns both, apart, so that each refined plan sits
beside the coarse plan it came from (`policy.sample(..., refine=True)` does both in one call).
The rest measures them: the expert's clearance (`expert_clearance`, to pick frames where the way
passes close to something), the first simulator collision of a plan's executed waypoints
(`first_collision`, as §6 executes 10 of them), what that collision hits (`collision_cause`:
furniture, from the scene's annotated boxes, or walls and other structure), the local map drawn
with furniture apart (`local_map_picture`) and the summary over many frames (`summarise`).

Frames: plans and SDF read-outs are in the agent frame at the frame's pose (x forward, y left, m);
poses and collision points are world (x, y[, yaw]), metres and radians.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.collect import load_episode_npz
from ..geometry.floorplan import FloorPlan
from ..geometry.frames import to_agent_frame, to_world_frame
from ..models.bev import occupancy, view_mask
from ..models.policy import Task
from ..models.sdf import LocalSDF
from ..sim.episode import Episode


@dataclass
class SceneEpisodes:
    """A scene folder of a collected dataset: its episodes, their arrays (`load_episode_npz`) and level-0 floor plan."""

    episodes: list[Episode]
    arrays: dict            # episode_id -> {"poses" (N, 3) world, "rgb" (N, H, W, 3), "depth" (N, H, W) mm, ...}
    floor_plan: FloorPlan

    @classmethod
    def load(cls, scene_dir) -> "SceneEpisodes":
        d = Path(scene_dir)
        if not (d / "episodes.jsonl").is_file():
            raise FileNotFoundError(f"{d} has no episodes.jsonl: not a scene folder of a collected dataset")
        eps = [Episode.from_json(json.loads(line)) for line in (d / "episodes.jsonl").read_text().splitlines()
               if line.strip()]
        arrays = {e.episode_id: load_episode_npz(d / "episodes" / f"{e.episode_id}.npz") for e in eps}
        return cls(eps, arrays, FloorPlan.load(d / "floorplan_0.png"))

    def poses(self, ep: Episode) -> np.ndarray:
        """(N, 3) float64 world poses of the expert's waypoints."""
        return self.arrays[ep.episode_id]["poses"].astype(float)

    def depth(self, ep: Episode, t: int) -> np.ndarray:
        """(H, W) float32 metres, the depth frame stored at waypoint t (the dataset stores millimetres)."""
        return (self.arrays[ep.episode_id]["depth"][t] / 1000.0).astype(np.float32)


def coarse_and_refined(policy, data: SceneEpisodes, ep: Episode, t: int, n: int, generator):
    """(pose (3,) world, coarse (n, T, 2), refined (n, T, 2), LocalSDF) at waypoint t of ep.

    The policy (with a refiner) is reset with the episode's task, goal position given (so the route
    view is on), and first shown the frame `history_stride` waypoints back, as it would have seen it.
    """
    a, P = data.arrays[ep.episode_id], data.poses(ep)
    stride = policy.config.history_stride
    state = policy.reset(Task(ep.goal_type, data.floor_plan, goal_xy=np.asarray(ep.goal), category=ep.category or None,
                              goal_image=a.get("goal_rgb")))
    if t >= stride:
        policy.sample(state, a["rgb"][t - stride], data.depth(ep, t - stride), P[t - stride], 1, generator,
                      refine=False)
    coarse = policy.sample(state, a["rgb"][t], data.depth(ep, t), P[t], n, generator, refine=False)   # (n, T, 2)
    refined, local = policy.refiner.refine_frame(coarse, data.depth(ep, t), generator)           # (n, T, 2)
    return P[t], coarse, refined, local


def expert_clearance(refiner, data: SceneEpisodes, ep: Episode, t: int, horizon: int = 16) -> float:
    """The expert's minimum clearance (m) over its next `horizon` waypoints, on frame t's own SDF."""
    P = data.poses(ep)
    local = LocalSDF(refiner.sdf_from_depth(data.depth(ep, t))[0], refiner.grid)
    return float(local.clearance(to_agent_frame(P[t + 1:t + 1 + horizon, :2], P[t])).min())


def first_collision(sim, traj, pose, k: int = 10, step: float = 0.05) -> np.ndarray | None:
    """(2,) world position of the first colliding pose when the first k waypoints of `traj` (agent frame at
    `pose`) are executed as straight motions checked every `step` m, or None when none collides."""
    prev = np.asarray(pose, float)[:2]
    for q in to_world_frame(np.asarray(traj[:k], float), pose):
        m = sim.motion_collides(prev, q, step)
        if m.collided:
            d = q - m.stop_xy
            norm = np.linalg.norm(d)
            return m.stop_xy + (d * min(1.0, step / norm) if norm > 0 else 0.0)
        prev = q
    return None


def collision_cause(scene, xy, radius: float, level: int = 0, margin: float = 0.03,
                    body=(0.10, 1.50)) -> str:
    """"furniture" when the agent's cylinder at world xy (radius m) reaches an annotated object's box on
    `level` (within `margin` m) whose height overlaps the agent's body `body` (m above the floor), else
    "structure" (walls, door frames, anything not annotated as an object)."""
    xy = np.asarray(xy, float)
    floor = scene.levels[level] if scene.levels else 0.0
    for o in scene.objects:
        lo, hi = o.center[2] - o.size[2] / 2 - floor, o.center[2] + o.size[2] / 2 - floor
        if o.level != level or hi < body[0] or lo > body[1]:
            continue
        c, s = np.cos(o.yaw), np.sin(o.yaw)
        d = xy - o.center[:2]
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])              # object frame
        outside = np.maximum(np.abs(local) - o.size[:2] / 2, 0.0)
        if np.linalg.norm(outside) <= radius + margin:
            return "furniture"
    return "structure"


def local_map_picture(depth, seg, grid, camera) -> np.ndarray:
    """(rows, cols) grey levels of a frame's BEV map: 0 structure, 0.35 furniture (pixels with an object id
    in `seg`), 1 seen free, 0.75 unseen (free, as in the paper's binary map)."""
    occ = occupancy(depth, grid, camera)[0].numpy()
    furn_depth = np.where(np.asarray(seg) >= 0, depth, camera.far).astype(np.float32)
    furn = occupancy(furn_depth, grid, camera)[0].numpy() == 0
    pic = np.where(occ == 0, 0.0, np.where(view_mask(grid, camera), 1.0, 0.75))
    pic[furn] = 0.35
    return pic


def summarise(records, radius: float, lam: float = 1.0) -> dict:
    """Over plans: mean collision term mean_i exp(-lam rho_i), median minimum clearance (m), share closer
    than `radius`, share colliding. records: (clearance (n, T) m, collided (n,) bool) per frame."""
    rho = np.concatenate([np.asarray(r[0], float) for r in records])          # (plans, T)
    hit = np.concatenate([np.asarray(r[1], bool) for r in records])
    low = rho.min(1)
    return {"collision_term": float(np.exp(-lam * rho).mean()), "min_clearance": float(np.median(low)),
            "under_radius": float(np.mean(low < radius)), "collided": float(np.mean(hit)), "plans": len(hit)}
