"""The planner's inputs from a frame, a pose, a history and a goal: one builder for training and inference.

`train.samples.PlannerSamples` (a training sample at waypoint t of an expert episode) and
`models.policy.PlannerPolicy` (a closed-loop step in the evaluator) both build what
`ThreeDiffPlanner` reads with these functions, so a sample's condition and the one the
policy computes from the same frame, pose, history and goal are the same numbers
(`tests/test_inputs_parity.py`). Shapes (S = image_size, L = history):

- `image_input(rgb, S)`: (H, W, 3) uint8 -> (S, S, 3) uint8, INTER_AREA;
- `depth_input(depth, S)`: (H, W) or (H, W, 1) metres -> (S, S) float32, INTER_AREA
  (training stores the result as float16 to save memory: at most 0.05 % of the depth);
- `history_input(poses, k, L, pose)`: the k <= L frames' world poses (k, 3), oldest first ->
  (indices (L,) into them, the front padded with the oldest; mask (L,) bool, False on the
  padding; poses (L, 3) in the agent frame at `pose`);
- `goal_point_input(goal_xy, pose)`: (2,) world -> (2,) agent frame (zeros for None);
- `route_input(route, pose, lookahead)`: [sub-goal x, y (agent frame, m), 1] or zeros (3,)
  when there is no route field;
- `path_input(positions, pose, K, spacing)`: the walked path as K points (K, 2), agent frame, at
  arc lengths spacing, 2 spacing, ... K spacing back from the current position along the world
  positions (k, 2) walked so far (oldest first, the last one the current position); before the
  first position the first repeats (an episode's start, as a masked history).
"""
from __future__ import annotations

import numpy as np

from ..geometry.frames import to_agent_frame


def _resize(img: np.ndarray, size: int) -> np.ndarray:
    import cv2

    if img.shape[0] == size and img.shape[1] == size:
        return img
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)


def image_input(rgb, size: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (size, size, 3) uint8 (area interpolation)."""
    return _resize(np.asarray(rgb).astype(np.uint8, copy=False), size)


def depth_input(depth, size: int) -> np.ndarray:
    """(H, W) or (H, W, 1) depth, metres -> (size, size) float32 metres (area interpolation)."""
    d = np.asarray(depth, np.float32)
    return _resize(d[..., 0] if d.ndim == 3 else d, size)


def history_input(poses: np.ndarray, L: int, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The history of the current frame from the world poses (k, 3) of its k <= L frames, oldest first
    (the last one the current frame, at `pose`).

    Returns (index (L,) int into the k frames, the front padded with the oldest; mask (L,) bool, False on
    the padding; agent-frame poses (L, 3) float64 at `pose`), as training masks a history that starts
    before the episode.
    """
    poses = np.asarray(poses, float).reshape(-1, 3)
    k = len(poses)
    if not 1 <= k <= L:
        raise ValueError(f"a history holds 1 to {L} frames, got {k}")
    index = np.concatenate([np.zeros(L - k, np.int64), np.arange(k)])
    mask = np.arange(L) >= L - k
    return index, mask, to_agent_frame(poses[index], np.asarray(pose, float).reshape(3))


def goal_point_input(goal_xy, pose) -> np.ndarray:
    """(2,) the goal point in the agent frame at world `pose` (3,); zeros when there is none."""
    if goal_xy is None:
        return np.zeros(2)
    return to_agent_frame(np.asarray(goal_xy, float).reshape(1, 2), np.asarray(pose, float).reshape(3))[0]


def route_input(route, pose, lookahead: float) -> np.ndarray:
    """(3,) [x, y, 1]: the route field's agent-frame sub-goal at `pose` (m), or zeros without a route."""
    if route is None:
        return np.zeros(3)
    return np.append(route.subgoal(np.asarray(pose, float), lookahead), 1.0)


PATH_SPACING = 0.10   # m between the points of the path input (the expert's waypoint spacing)


def path_input(positions: np.ndarray, pose, K: int, spacing: float = PATH_SPACING) -> np.ndarray:
    """(K, 2) float64 agent-frame points of the walked path, nearest first (see the module docstring).

    positions: (k, 2) world positions walked, oldest first, the last the current one (k >= 1). Training
    passes the expert's waypoints (10 cm apart, so point j is waypoint t - j - 1); the policy passes
    the poses it was called at (about 1 m apart), and the points are read off the straight segments
    between them: the same arc-length rule either way.
    """
    p = np.asarray(positions, float).reshape(-1, 2)[::-1]                   # newest first
    if len(p) == 0:
        raise ValueError("path_input needs at least the current position")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)                         # (k-1,)
    s = np.concatenate([[0.0], np.cumsum(seg)])                              # arc length back from now
    want = spacing * np.arange(1, K + 1)
    if len(p) == 1 or s[-1] <= 0:
        pts = np.repeat(p[:1], K, 0)
    else:
        pts = np.stack([np.interp(want, s, p[:, 0]), np.interp(want, s, p[:, 1])], -1)   # clamps to the oldest
    return to_agent_frame(pts, np.asarray(pose, float).reshape(3))
