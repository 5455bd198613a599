"""Obstacles seen in depth, accumulated on a top-down grid (for the A* on plan + depth baseline).

A depth pixel (row r, column c) with z-depth d sees the camera-frame point
d * ray(r, c), ray = (1, left, up) per metre of depth (x forward, y left, z up;
the rays TinyRenderer samples, `Simulator.pixel_rays`). Placed at the pose the
agent believes and the camera height, a point whose height above the floor
lies within the agent's body (`SimConfig.agent_bottom` .. `agent_top`) is an
obstacle: the floor, rugs and everything above the agent's head are not.
Points at the far plane (nothing seen) and beyond `max_range` are dropped.

`ObstacleGrid` marks such points, inference after inference, on a grid placed
by a `GridFrame` (world metres; the cells of the planning grid). What the
agent knows of its camera (field of view, image size, height, its body) is
legitimate knowledge; nothing here reads the scene.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry.frames import to_world_frame
from ..geometry.grid import GridFrame
from ..sim.simulator import SimConfig


def camera_rays(config: SimConfig, height: int | None = None, width: int | None = None) -> np.ndarray:
    """(H, W, 3) ray per metre of z-depth, agent frame (x forward, y left, z up); equals `Simulator.pixel_rays`."""
    H, W = height or config.height, width or config.width
    th = math.tan(math.radians(config.hfov_deg) / 2)
    tv = th * H / W                                   # square pixels: the vertical fov follows from the aspect
    left = (1.0 - np.arange(W) / (W / 2)) * th        # (W,) TinyRenderer samples column c at c, row r at r + 1
    up = (1.0 - (np.arange(H) + 1.0) / (H / 2)) * tv  # (H,)
    rays = np.ones((H, W, 3))
    rays[..., 1] = left[None, :]
    rays[..., 2] = up[:, None]
    return rays


def depth_obstacles(depth: np.ndarray, pose, config: SimConfig, max_range: float = 5.0) -> np.ndarray:
    """(M, 2) world (x, y) of the depth points that would touch the agent's body.

    depth: (H, W) float32 z-depth, metres. pose: (3,) world [x, y, yaw] of the camera (the believed pose).
    """
    d = np.asarray(depth, float)
    rays = camera_rays(config, *d.shape)                                  # (H, W, 3)
    pts = d[..., None] * rays                                             # (H, W, 3) agent frame, metres
    z = config.camera_height + pts[..., 2]                                # height above the floor
    keep = (d < min(max_range, config.far * 0.999)) & (z > config.agent_bottom) & (z < config.agent_top)
    return to_world_frame(pts[keep][:, :2], pose)                         # (M, 2) world


class ObstacleGrid:
    """Cells where depth has shown an obstacle so far in the episode, on `frame`."""

    def __init__(self, frame: GridFrame):
        self.frame = frame
        self.seen = np.zeros(frame.shape, bool)   # (h, w) True where an obstacle point fell

    def add(self, xy: np.ndarray) -> int:
        """Mark world points (M, 2); returns how many fell on the grid."""
        rc = self.frame.world_to_index(np.asarray(xy, float).reshape(-1, 2))
        rc = rc[self.frame.contains(rc)]
        self.seen[rc[:, 0], rc[:, 1]] = True
        return len(rc)
