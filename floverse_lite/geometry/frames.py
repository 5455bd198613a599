"""The agent frame: where things are as seen from the agent (paper §4, supp. D, REFERENCE §5).

The agent frame of a pose (x, y, yaw) in the world has its origin at (x, y),
x forward along yaw, y to the agent's left, metres; yaws become relative to
the agent's and are wrapped to [-pi, pi]. Actions (waypoints), training
targets and point goals are given in it; poses and maps are in the world frame.
"""
from __future__ import annotations

import math

import numpy as np


def to_agent_frame(world: np.ndarray, pose) -> np.ndarray:
    """World points (..., 2) [x, y] or poses (..., 3) [x, y, yaw] -> the agent frame of `pose`.

    pose: (3,) world [x, y, yaw] of the agent. The agent frame has its origin
    at (x, y), x forward along yaw, y to the left, metres; a pose's yaw becomes
    relative to the agent's, wrapped to [-pi, pi]. Returns the same shape, float64.
    """
    world = np.asarray(world, float)
    x0, y0, yaw0 = (float(v) for v in np.asarray(pose, float).reshape(3))
    c, s = math.cos(yaw0), math.sin(yaw0)
    dx, dy = world[..., 0] - x0, world[..., 1] - y0
    out = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)            # (..., 2)
    if world.shape[-1] == 3:
        out = np.concatenate([out, wrap_angle(world[..., 2:3] - yaw0)], axis=-1)  # (..., 3)
    return out


def to_world_frame(local: np.ndarray, pose) -> np.ndarray:
    """The inverse of `to_agent_frame`: agent-frame (..., 2) points or (..., 3) poses -> world."""
    local = np.asarray(local, float)
    x0, y0, yaw0 = (float(v) for v in np.asarray(pose, float).reshape(3))
    c, s = math.cos(yaw0), math.sin(yaw0)
    out = np.stack([x0 + c * local[..., 0] - s * local[..., 1], y0 + s * local[..., 0] + c * local[..., 1]],
                   axis=-1)                                                   # (..., 2)
    if local.shape[-1] == 3:
        out = np.concatenate([out, wrap_angle(local[..., 2:3] + yaw0)], axis=-1)
    return out


def wrap_angle(a):
    """Angles (radians) wrapped to [-pi, pi]."""
    return np.arctan2(np.sin(a), np.cos(a))
