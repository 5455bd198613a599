"""What an agent is given at the start of an episode (`Task`) and what it must do each step (`Agent`).

This is the interface between the evaluator and every agent, classical or
learned. `Task` is `sim.episode.Task` (goal_type, floor_plan, goal_xy, category,
goal_image), one type for every agent, the planner's too.

What an agent is told (the evaluator never gives more unless a flag says so,
and then the flag is written in every output):
- at reset: the goal type, the floor plan of the level (possibly perturbed, see
  `floverse_lite.evaluation.perturb`), and the goal in its own modality only: the
  point for PointNav, the category for ObjectNav, the goal image for ImageNav.
  `goal_xy` of an object or image goal is given only when the evaluator runs
  with `goal_position_given=True` (classical agents need it; it is labelled);
- at every inference: `obs = {"rgb": (H, W, 3) uint8, "depth": (H, W) float32
  metres (z-depth), "pose": (3,) float64 world [x, y, yaw]}`; the pose is the
  one the agent believes (with pose noise when the evaluator adds it).

An agent answers `act(obs)` with (K, 2) waypoints in its agent frame at
`obs["pose"]` (metres, x forward, y left), cumulative positions (waypoint 0 is
the first future position), K >= 1; the protocol executes the first
`ProtocolConfig.execute` (10) of them.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..sim.episode import Task  # noqa: F401 - the one Task type (CONTRACT), re-exported for agents


@runtime_checkable
class Agent(Protocol):
    """An agent the protocol can drive. `name` labels its results."""

    name: str

    def reset(self, task: Task) -> None:
        """Start an episode: forget everything about the previous one."""

    def act(self, obs: dict) -> np.ndarray:
        """(K, 2) agent-frame waypoints at obs["pose"] (x forward, y left, metres, cumulative)."""
