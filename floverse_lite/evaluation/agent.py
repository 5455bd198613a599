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
  metres (z-depth), "pose": (3,) float64 world [x, y, yaw], yaw in radians}`;
  the pose is the one the agent believes (with pose noise when the evaluator
  adds it). The depth is (H, W): `FloVerseEnv`'s own observation is (H, W, 1)
  (a Gymnasium Box keeps the channel), and the evaluator drops that axis.

An agent answers `act(obs)` with (K, 2) waypoints in its agent frame at
`obs["pose"]` (metres, x forward, y left), cumulative positions (waypoint 0 is
the first future position), K >= 1; the protocol executes the first
`ProtocolConfig.execute` (10) of them.

A group of agents, one per episode, stepped together (the lock-step evaluator,
`evaluation.lockstep`) is answered by `act_batch(agents, observations)`: each
agent class's own `act_batch` for its members (one batched inference for the
learned agents of one policy, `LearnedAgent.act_batch`; classical agents loop
over `act`, `act_each`), and `act` for an agent whose class has none.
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

    @staticmethod
    def act_batch(agents: list, observations: list) -> list:
        """Each agent's `act` answer to its observation (agents of this class; override to batch)."""
        return act_each(agents, observations)


def act_each(agents: list, observations: list) -> list:
    """[agent.act(obs)] for each agent and its observation: the batch method of an agent that does not batch."""
    if len(agents) != len(observations):
        raise ValueError(f"{len(agents)} agents need {len(observations)} observations")
    return [a.act(o) for a, o in zip(agents, observations)]


def act_batch(agents: list, observations: list) -> list:
    """Every agent's answer to its observation, in order: the agents grouped by class, each group answered by
    its class's `act_batch(group, observations)` (`act_each` for a class without one)."""
    if len(agents) != len(observations):
        raise ValueError(f"{len(agents)} agents need {len(observations)} observations")
    groups: dict = {}
    for i, a in enumerate(agents):
        groups.setdefault(type(a), []).append(i)
    out: list = [None] * len(agents)
    for cls, idx in groups.items():
        answers = getattr(cls, "act_batch", act_each)([agents[i] for i in idx], [observations[i] for i in idx])
        for i, w in zip(idx, answers):
            out[i] = w
    return out
