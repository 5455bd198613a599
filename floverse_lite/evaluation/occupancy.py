"""Obstacles seen in depth, accumulated on a top-down grid (for the A* on plan + depth baseline).

A depth pixel (row r, column c) with z-depth d sees the camera-frame point
d * ray(r, c) (`geometry.camera.Camera.rays`, the simulator's own camera model).
Placed at the pose the agent believes and the camera height, a point in the
agent's body band (`Camera.in_body`) is an obstacle: the floor, rugs and
everything above the agent's head are not. Points at the far plane
(`Camera.saw`) and beyond `max_range` are dropped.

`ObstacleGrid` marks such points, inference after inference, on a grid placed
by a `GridFrame` (world metres; the cells of the planning grid), and answers how
far a point is from the nearest marked cell (`clearance`, for the learned agent's
"seen" aggregation). What the agent knows of its camera (field of view, image
size, height, its body) is legitimate knowledge; nothing here reads the scene.

Free space seen in depth (`depth_free`, for the agents that trust depth over the plan,
`evaluation.explorer`): all pixels of one image column look along one azimuth, so the floor along that
azimuth is free up to the nearest point of the column inside the body band (or, when the column
holds none, up to its farthest surface point), less `margin`, and at most `max_range`. `FreeGrid`
marks the cells those rays cross. The planning grid itself: `plan_blocked` (a plan's walls on cells
of about 5 cm), `clear_disc` (the cells around a point set free).
"""
from __future__ import annotations

import numpy as np

from ..geometry.astar import PLANNING_CELL
from ..geometry.camera import as_camera
from ..geometry.frames import to_world_frame
from ..geometry.grid import GridFrame, any_pool

CLEARANCE_MARGIN = 0.10   # m, the expert's margin (EpisodeConfig.margin)
CLEARANCE_WEIGHT = 4.0    # the expert's margin weight


def depth_obstacles(depth: np.ndarray, pose, camera, max_range: float = 5.0) -> np.ndarray:
    """(M, 2) world (x, y) of the depth points that would touch the agent's body.

    depth: (H, W) float32 z-depth, metres. pose: (3,) world [x, y, yaw] of the camera (the believed pose).
    camera: a `geometry.camera.Camera` or a `SimConfig` (its camera): rays, far plane and body band.
    """
    return to_world_frame(as_camera(camera).obstacle_points(depth, max_range), pose)    # (M, 2) world


def clearance_map(blocked: np.ndarray, cell: float) -> np.ndarray:
    """(h, w) metres from each cell's centre to the nearest blocked cell's edge (half a cell less than centre
    to centre; -cell / 2 on a blocked cell), for a (h, w) bool grid of `cell` metres."""
    from scipy.ndimage import distance_transform_edt

    return distance_transform_edt(~blocked) * cell - cell / 2


class ObstacleGrid:
    """Cells where depth has shown an obstacle so far in the episode, on `frame`."""

    def __init__(self, frame: GridFrame):
        self.frame = frame
        self.seen = np.zeros(frame.shape, bool)   # (h, w) True where an obstacle point fell
        self._distance = None                     # (h, w) metres to the nearest seen cell, until the next add

    def add(self, xy: np.ndarray) -> int:
        """Mark world points (M, 2); returns how many fell on the grid."""
        rc = self.frame.world_to_index(np.asarray(xy, float).reshape(-1, 2))
        rc = rc[self.frame.contains(rc)]
        self.seen[rc[:, 0], rc[:, 1]] = True
        self._distance = None
        return len(rc)

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """(M,) metres from world points (M, 2) to the nearest seen obstacle: from the point's cell centre to
        the nearest seen cell's edge (half a cell less than centre to centre); `inf` while nothing is seen
        and for points off the grid."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        out = np.full(len(xy), np.inf)
        if not self.seen.any():
            return out
        if self._distance is None:
            self._distance = clearance_map(self.seen, self.frame.resolution)
        rc = self.frame.world_to_index(xy)
        on = self.frame.contains(rc)
        out[on] = self._distance[rc[on, 0], rc[on, 1]]
        return out


def plan_blocked(floor_plan, cell: float = PLANNING_CELL) -> tuple[np.ndarray, GridFrame]:
    """(blocked (h, w) bool, frame): `floor_plan`'s walls on a grid of about `cell` m (a whole number of pixels).

    A coarse cell is blocked when any of its plan pixels is a wall.
    """
    res = floor_plan.frame.resolution
    k = max(1, int(round(cell / res)))
    blocked = any_pool(floor_plan.image == 0, k)             # beyond the plan: not a wall (the agent may stand there)
    return blocked, GridFrame(k * res, floor_plan.frame.origin, blocked.shape)


def clear_disc(free: np.ndarray, frame: GridFrame, xy, radius: float) -> None:
    """Set the cells within `radius` m of world `xy` free (in place)."""
    rc = frame.world_to_index(np.asarray(xy, float))
    r = int(np.ceil(radius / frame.resolution))
    r0, r1 = max(0, rc[0] - r), min(free.shape[0], rc[0] + r + 1)
    c0, c1 = max(0, rc[1] - r), min(free.shape[1], rc[1] + r + 1)
    if r0 >= r1 or c0 >= c1:
        return
    rr, cc = np.mgrid[r0:r1, c0:c1]
    free[rr, cc] |= (rr - rc[0]) ** 2 + (cc - rc[1]) ** 2 <= r * r


def depth_free(depth: np.ndarray, pose, camera, max_range: float = 4.0, margin: float = 0.10,
               step: float = 0.025) -> np.ndarray:
    """(M, 2) world (x, y) of floor points seen free (the module docstring): a lattice of `step` m in the
    agent frame, each point kept when it lies within the field of view and nearer than its column's reach.
    depth: (H, W) z-depth, m; pose: (3,) believed world [x, y, yaw]. A step of half the planning cell
    leaves no cell of the seen fan unmarked."""
    cam = as_camera(camera)
    d = np.asarray(depth, float)
    H, W = d.shape
    rays = cam.rays(H, W)                                                  # (H, W, 3) per metre of z-depth
    pts = d[..., None] * rays
    horiz = np.hypot(pts[..., 0], pts[..., 1])                             # (H, W) m along the floor
    saw = cam.saw(d)
    body = saw & cam.in_body(cam.camera_height + pts[..., 2])
    near = np.where(body, horiz, np.inf).min(axis=0)                        # (W,) nearest body-band point
    far = np.where(saw, horiz, 0.0).max(axis=0)                             # (W,) farthest surface point
    reach = np.minimum(np.where(np.isfinite(near), near, far) - margin, max_range)   # (W,) m
    top = float(reach.max())
    if top <= 0:
        return np.zeros((0, 2))
    tan = rays[0, 0, 1]                                                    # left / forward at column 0
    g = np.arange(step / 2, top + step, step)
    x, y = np.meshgrid(g, np.concatenate([-g[::-1], g]), indexing="ij")     # agent frame, forward > 0
    col = np.rint((1 - (y / x) / tan) * (W / 2)).astype(int)               # the column that looks there
    inside = (col >= 0) & (col < W)
    keep = inside & (np.hypot(x, y) <= np.where(inside, reach[np.clip(col, 0, W - 1)], -1.0))
    return to_world_frame(np.column_stack([x[keep], y[keep]]), pose)


class FreeGrid:
    """Cells depth has seen free (`depth_free`) so far in the episode, on `frame`."""

    def __init__(self, frame: GridFrame):
        self.frame = frame
        self.seen = np.zeros(frame.shape, bool)   # (h, w) True where a free ray passed

    def add(self, xy: np.ndarray) -> int:
        """Mark world points (M, 2); returns how many fell on the grid."""
        rc = self.frame.world_to_index(np.asarray(xy, float).reshape(-1, 2))
        rc = rc[self.frame.contains(rc)]
        self.seen[rc[:, 0], rc[:, 1]] = True
        return len(rc)
