"""Classical agents under the same protocol as the learned ones (paper §6, the kit's addition).

The paper compares ThreeDiff only with learned agents. These four say how much
of a result needs learning at all:

- `straight`: waypoints on the straight line to the goal point. It knows the
  goal and nothing of the scene.
- `astar-plan`: A* on the floor plan alone (walls, not furniture), inflated by
  the agent radius, replanned from the believed pose at every inference. The
  map and the goal do not change within an episode, so the cheapest path from
  every cell is computed once per episode (`geometry.astar.GoalField`: one
  compiled Dijkstra from the goal; the same costs as A*, so the same optimal
  cost, ties perhaps broken otherwise) and each inference follows it; A* from
  the pose runs only when the pose's cell is blocked on the plan (beside a wall).
  `astar-oracle` follows a goal field on the true map the same way.
- `astar-plan-depth`: the same plus every obstacle seen in depth so far in the
  episode (`floverse_lite.evaluation.occupancy`), also replanned every inference:
  a minimal mapping agent.
- `astar-oracle`: A* on the true navigable map of the simulator, the expert's
  grid and clearance cost. Privileged: a labelled upper bound, not a baseline.

These four need a goal position: they run PointNav, and object and image goals
only with the goal position given (`ProtocolConfig.goal_position_given`, labelled).
Two more search for object and image goals they are not told the position of
(`evaluation.explorer`): `explorer` (the plan's walls certain, as here) and
`astar-plan-depth-trust` (the plan's walls a prior that free space seen in depth
clears; for point goals, the A* on plan + depth of a plan it may correct).

Planning, shared by the A* agents: a 5 cm grid; a cell is blocked when it
holds a wall pixel (or a depth point); a cell is free when its distance to the
nearest blocked cell, less half a cell, exceeds the agent radius; the path
pays the expert's clearance cost (`data.episodes.clearance_cost`, margin 0.10
m) near obstacles, so the classical agents keep the same clearance the
learned planner is taught. The cells around the agent and the goal are
always treated as free (the agent stands there; a goal beside furniture must
be reachable). When no path exists (a plan with closed doors, a doorway
closed by depth points), `astar-plan-depth` plans on the plan alone, and
failing that every A* agent walks the straight line. The path is resampled
every `spacing` (10 cm, the expert's spacing) and the first `predict` (16)
waypoints are returned in the believed agent frame.
"""
from __future__ import annotations

import numpy as np

from .. import validate
from ..data.episodes import LevelMaps, clearance_cost
from ..errors import PlanningError
from ..geometry.astar import PLANNING_CELL, GoalField, plan_path, resample_path
from ..geometry.frames import to_agent_frame
from ..sim.simulator import SimConfig
from .agent import Agent, Task
from .explorer import SEARCHERS, make_searcher
from .occupancy import CLEARANCE_MARGIN, CLEARANCE_WEIGHT, ObstacleGrid, clearance_map, depth_obstacles, plan_blocked
from .occupancy import clear_disc as _clear_disc

BASELINES = ("straight", "astar-plan", "astar-plan-depth", "astar-oracle", *SEARCHERS)


def straight_waypoints(pose, goal_xy, n: int = 16, spacing: float = 0.10) -> np.ndarray:
    """(n, 2) agent-frame waypoints every `spacing` m on the line from pose (3,) to goal (2,), stopping at it."""
    g = to_agent_frame(np.asarray(goal_xy, float)[None], pose)[0]            # (2,) agent frame
    dist = float(np.linalg.norm(g))
    s = np.minimum(spacing * np.arange(1, n + 1), dist)                        # (n,) arc length
    return (g / dist)[None] * s[:, None] if dist > 0 else np.zeros((n, 2))


class StraightAgent(Agent):
    """Straight line to the goal point (`act_batch`: each agent's `act`)."""

    name = "straight"
    privileged = False

    def __init__(self, predict: int = 16, spacing: float = 0.10):
        self.predict, self.spacing = predict, spacing

    def reset(self, task: Task) -> None:
        if task.goal_xy is None:
            raise ValueError("the straight-line agent needs the goal position: run object and image goals "
                             "with goal_position_given")
        self.goal = np.asarray(task.goal_xy, float)

    def act(self, obs: dict) -> np.ndarray:
        return straight_waypoints(obs["pose"], self.goal, self.predict, self.spacing)


class AStarAgent(Agent):
    """A* replanned every inference on the floor plan, the plan plus depth, or the true map (see the module;
    `act_batch`: each agent's `act`)."""

    def __init__(self, source: str, camera: SimConfig | None = None, maps: LevelMaps | None = None,
                 predict: int = 16, spacing: float = 0.10, cell: float = PLANNING_CELL, max_range: float = 5.0,
                 goal_field: bool = True):
        validate.check_choice("A* source", source, ("plan", "plan-depth", "oracle"))
        if source == "oracle" and maps is None:
            raise ValueError("astar-oracle needs the level's true maps (LevelMaps)")
        self.source, self.name = source, f"astar-{source}"
        self.privileged = source == "oracle"
        self.camera = camera or SimConfig(segmentation=False)
        self.maps, self.predict, self.spacing, self.cell, self.max_range = maps, predict, spacing, cell, max_range
        self.radius = self.camera.agent_radius
        self.goal_field = goal_field         # plan, oracle: one GoalField per episode (False: A* at every step)

    def reset(self, task: Task) -> None:
        if task.goal_xy is None:
            raise ValueError(f"{self.name} needs the goal position: run object and image goals with "
                             "goal_position_given")
        self.goal = np.asarray(task.goal_xy, float)
        if self.source == "oracle":
            m = self.maps
            self.frame, self.free_static, self.cost_static = m.plan_frame, m.plan_free, m.clearance_cost
            self.blocked = None
        else:
            self.blocked, self.frame = plan_blocked(task.floor_plan, self.cell)
            self.free_static, self.cost_static = self._free_and_cost(self.blocked)
        self.obstacles = ObstacleGrid(self.frame) if self.source == "plan-depth" else None
        self.field = None
        if self.source != "plan-depth" and self.goal_field:  # one map, one goal per episode: one field for all steps
            free = self.free_static.copy()
            _clear_disc(free, self.frame, self.goal, self.radius + self.cell)
            goal_rc = self.frame.world_to_index(self.goal)
            if self.frame.contains(goal_rc):
                self.field = GoalField(free, goal_rc, self.cost_static)

    def next_goal(self, task: Task) -> None:
        """The next goal of a sequence (`evaluation.sequences`): A* on plan + depth keeps the obstacles depth
        has shown; the others hold no memory and start afresh."""
        kept = self.obstacles
        self.reset(task)
        if kept is not None:
            self.obstacles = kept

    def act(self, obs: dict) -> np.ndarray:
        pose = np.asarray(obs["pose"], float)
        path = None
        if self.obstacles is not None:
            self.obstacles.add(depth_obstacles(obs["depth"], pose, self.camera, self.max_range))
            free, cost = self._free_and_cost(self.blocked | self.obstacles.seen)
            path = self._plan(free, cost, pose)
        if path is None and self.field is not None:
            path = self._field_path(pose)
        if path is None:
            path = self._plan(self.free_static, self.cost_static, pose)
        if path is None:
            return straight_waypoints(pose, self.goal, self.predict, self.spacing)
        way = resample_path(path, self.spacing)[1:self.predict + 1]             # (<= predict, 2) world
        if len(way) == 0:
            way = self.goal[None]
        way = np.vstack([way, np.repeat(way[-1:], self.predict - len(way), axis=0)])
        return to_agent_frame(way, pose)

    def _free_and_cost(self, blocked: np.ndarray):
        """(free (h, w) bool, cost (h, w)) for a blocked-cell grid: inflation by the radius, clearance cost."""
        clear = clearance_map(blocked, self.cell)                                # m from a cell centre to a wall
        return clear > self.radius, clearance_cost(clear, self.radius, CLEARANCE_MARGIN, CLEARANCE_WEIGHT)

    def _field_path(self, pose: np.ndarray) -> np.ndarray | None:
        """(N, 2) world path from the believed position along the episode's goal field, or None when its
        cell is blocked or cut off on the plan (then `_plan` searches with the agent's disc cleared)."""
        rc = self.field.path_rc(self.frame.world_to_index(pose[:2]))
        if rc is None:
            return None
        path = self.frame.index_to_world(rc)
        path[0], path[-1] = pose[:2], self.goal
        return path

    def _plan(self, free: np.ndarray, cost: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
        """(N, 2) world path from the believed position to the goal, or None when there is none."""
        free = free.copy()
        for xy in (pose[:2], self.goal):                                        # stand here, arrive there
            _clear_disc(free, self.frame, xy, self.radius + self.cell)
        try:
            res = plan_path(free, pose[:2], self.goal, self.frame, cost=cost)
        except PlanningError:                                                   # off the grid
            return None
        return res.path_xy if res.found else None


def make_baseline(name: str, maps: LevelMaps | None = None, camera: SimConfig | None = None, eval_config=None):
    """A classical agent by name (one of BASELINES), called as an agent factory is: (maps, camera, eval_config).

    maps: the level's `LevelMaps` (astar-oracle plans on its true map; the search agents read only its
    goal objects' categories, the privileged detector's labels); camera: the agent's camera
    (`SimConfig`, for depth points and the agent radius); eval_config: the `EvalConfig` of the evaluation
    (its protocol's `predict` waypoints per answer; None: 16).
    """
    if maps is not None and not isinstance(maps, LevelMaps):
        raise TypeError(f"make_baseline(name, maps, camera, eval_config): maps must be one level's LevelMaps, "
                        f"not {type(maps).__name__}")
    predict = 16 if eval_config is None else eval_config.protocol.predict
    if name in SEARCHERS:
        return make_searcher(name, maps, camera, eval_config)
    if name == "straight":
        return StraightAgent(predict)
    if name in BASELINES:
        return AStarAgent(name[len("astar-"):], camera=camera, maps=maps, predict=predict)
    raise validate.unknown_name("agent", name, BASELINES, "(the baselines) or give a checkpoint file")
