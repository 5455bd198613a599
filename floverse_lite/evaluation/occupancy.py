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
"""
from __future__ import annotations

import numpy as np

from ..geometry.camera import as_camera
from ..geometry.frames import to_world_frame
from ..geometry.grid import GridFrame


def depth_obstacles(depth: np.ndarray, pose, camera, max_range: float = 5.0) -> np.ndarray:
    """(M, 2) world (x, y) of the depth points that would touch the agent's body.

    depth: (H, W) float32 z-depth, metres. pose: (3,) world [x, y, yaw] of the camera (the believed pose).
    camera: a `geometry.camera.Camera` or a `SimConfig` (its camera): rays, far plane and body band.
    """
    cam = as_camera(camera)
    d = np.asarray(depth, float)
    pts = d[..., None] * cam.rays(*d.shape)                               # (H, W, 3) agent frame, metres
    z = cam.camera_height + pts[..., 2]                                   # height above the floor
    keep = cam.saw(d) & (d < max_range) & cam.in_body(z)
    return to_world_frame(pts[keep][:, :2], pose)                         # (M, 2) world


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
