"""Classical search agents on the floor plan plus depth: `explorer` and `astar-plan-depth-trust` (the kit's).

Both answer every goal type under the §6.1 protocol, told only what `evaluation.agent` gives (the
goal in its own modality), and keep the obstacle memory of A* on plan + depth (`occupancy.ObstacleGrid`:
every depth point in the body band, all episode long) on the 5 cm planning grid. They differ in how
they read the plan's walls:

- `explorer`: the plan's walls are certain, as A* on plan + depth takes them;
- `astar-plan-depth-trust`: the plan's walls are a prior that depth overrules: only what depth saw
  as an obstacle is blocked; a plan wall cell that a depth ray has crossed as free floor
  (`occupancy.depth_free`) is forgotten, and the cells any other plan wall would block cost
  `PRIOR_COST` (30) times a free cell each, so a path crosses an unseen plan wall only where the
  plan's own ways are shut by what depth saw, and looks at it on the way. A plan shifted against
  the building thus opens where the agent looks.
- both remember obstacles felt and not seen (a bump): when the agent stands short of the waypoints
  it sent (the protocol stopped it at a collision and returned it), the point just beyond its body
  towards the next waypoint is marked as an obstacle.

How they reach the goal:

- a goal point (point goals; object and image goals run with `goal_position_given`): the cheapest
  path on the agent's map, replanned at every inference (the expert's clearance cost); when the map
  has none, the same on the plan without depth obstacles, then the straight line;
- object goals (a **privileged detector**): the protocol hands such an agent the simulator's
  segmentation for object goals (`obs["seg"]`, object ids; the goal objects' ids are read off the
  level's goal list, `LevelMaps.goals`), and the records and run labels say
  `privileged_detector: true`. Pixels of the goal category (at least `MIN_PIXELS`, within
  `max_range`) are placed in the world with depth; the agent then walks to the reachable cell
  nearest to it within `APPROACH` (0.7 m) of those points, inside the success distance of the
  object. The episode ends on the protocol's success rule; if it does not, that cell is marked tried
  and the next is taken, and after `MAX_TRIES` the object is given up;
- image goals (no privileged input): ORB features of the goal image matched to every view
  (`imagematch.GoalMatcher`: ratio test, then the goal camera's pose from the matched points' depth),
  at the evaluation's resolution, the one every agent sees (upsampled 2x before detection, which finds
  more corners and adds no information: no higher-resolution view is rendered);
  a pose found becomes a goal point, walked to as above; on arrival without success it is dropped;
- until then, search: a look around first (three quarter turns, one 5 cm step each, `LOOK_STEP`),
  then the rooms of the plan (`planrooms.plan_rooms`), nearest first on the current map, each room
  skipped once depth has seen `SEEN_ENOUGH` (80 %) of its floor, a look around at each room's centre;
  then the nearest floor inside the plan that depth has not seen (a frontier); then a second round
  (`ROUNDS`) through every room's centre, seen or not; when nothing is left (or nothing is reachable)
  the agent ends its episode with the failure `search_exhausted`. A target not
  reached within `PATIENCE` inferences, or while the agent stays within 0.2 m for three inferences,
  is given up, so the search never loops.

They obey the protocol's limits like every agent (500 steps, the 16th collision, success within d).
Frames: world metres, yaw counter-clockwise from +x; waypoints in the believed agent frame.
"""
from __future__ import annotations

import numpy as np

from ..data.episodes import clearance_cost
from ..geometry.astar import PLANNING_CELL, GoalField, resample_path
from ..geometry.frames import to_agent_frame, to_world_frame
from ..sim.simulator import SimConfig
from .agent import Agent, Task
from .imagematch import GoalMatcher
from .occupancy import (CLEARANCE_MARGIN, CLEARANCE_WEIGHT, FreeGrid, ObstacleGrid, clear_disc, clearance_map,
                        depth_free, depth_obstacles, plan_blocked)
from .planrooms import inside_cells, plan_rooms

SEARCHERS = ("explorer", "astar-plan-depth-trust")
MIN_PIXELS = 3          # goal-category pixels that count as a detection
APPROACH = 0.7          # m: the cells an object is approached to, from its seen points
MAX_TRIES = 3           # approach cells tried per object before it is given up
SEEN_ENOUGH = 0.8       # a room whose floor depth has seen this much is not visited
PATIENCE = 15           # inferences spent on one search target at most
LOOK_STEP = 0.05        # m: the sideways step of a quarter turn
STUCK = 0.2             # m: moved less than this in three inferences: the target is given up
ARRIVED = 0.35          # m: a room centre or an approach cell is reached
ROUNDS = 2              # search rounds: the second visits every room's centre, seen or not
PRIOR_COST = 30.0       # astar-plan-depth-trust: extra cost of a cell a plan wall not seen free would block


class ExplorerAgent(Agent):
    """The search agents of the module docstring; `trust_depth` picks `astar-plan-depth-trust`."""

    privileged = False

    def __init__(self, trust_depth: bool = False, camera: SimConfig | None = None, maps=None, predict: int = 16,
                 spacing: float = 0.10, cell: float = PLANNING_CELL, max_range: float = 5.0, execute: int = 10):
        self.trust = bool(trust_depth)
        self.name = SEARCHERS[int(self.trust)]
        self.camera = camera or SimConfig(segmentation=False)
        self.maps, self.predict, self.spacing, self.cell, self.max_range = maps, predict, spacing, cell, max_range
        self.radius, self.execute = self.camera.agent_radius, execute
        self.segmentation_goals = ("object",)          # the protocol adds obs["seg"] for these (labelled)

    # ------------------------------------------------------------------ episode start

    def reset(self, task: Task) -> None:
        self.plan, self.frame = plan_blocked(task.floor_plan, self.cell)
        self.obstacles, self.free = ObstacleGrid(self.frame), FreeGrid(self.frame)
        self.inside = inside_cells(self.plan)
        self.rooms = plan_rooms(self.plan, self.frame)
        self.room_cells = [self.rooms.labels == k for k in range(len(self.rooms))]
        self.objects: dict[int, np.ndarray] = {}             # object id -> (h, w) bool cells where depth placed it
        self.trail = []
        self._new_goal(task)

    def next_goal(self, task: Task) -> None:
        """The next goal of a sequence (`evaluation.sequences`) in the same level: the map is kept (obstacles
        and free floor depth has seen, the trail, every object the detector placed), the search starts
        afresh (rooms, targets, tries), and an object goal starts from the instances of its category seen
        on earlier goals."""
        self._new_goal(task)
        for oid in self.goal_ids & set(self.objects):
            self.evidence |= self.objects[oid]

    def _new_goal(self, task: Task) -> None:
        self.task, self.stop_reason = task, ""
        self.sent = (None, None)                             # (position, (k, 2) world waypoints executed) last
        self.done_rooms: set[int] = set()
        self.goal = None if task.goal_xy is None else np.asarray(task.goal_xy, float)
        self.goal_ids = set()
        if task.goal_type == "object" and self.goal is None and self.maps is not None:
            self.goal_ids = {int(g.object.id) for g in self.maps.goals.goals if g.object.category == task.category}
        self.matcher = (GoalMatcher(task.goal_image, self.camera) if task.goal_type == "image" and self.goal is None
                        else None)
        self.evidence = np.zeros(self.frame.shape, bool)     # cells where the goal object was seen
        self.rejected = np.zeros(self.frame.shape, bool)     # cells of objects given up
        self.tried = np.zeros(self.frame.shape, bool)        # approach cells reached without success
        self.tries = 0
        self.estimate = None                                 # (2,) world: the image goal's estimated position
        self.turns = 3                                       # quarter turns left of the current look around
        self.target, self.spent = None, 0
        self.abandoned = np.zeros(self.frame.shape, bool)    # search targets reached or given up
        self.rounds = ROUNDS                                 # search rounds left, this one included
        self.dropped: list = []                              # image-goal estimates reached without success

    # ------------------------------------------------------------------ one inference

    def act(self, obs: dict) -> np.ndarray:
        way = self._act(obs)
        pose = np.asarray(obs["pose"], float)
        self.sent = (pose[:2].copy(), to_world_frame(way[:self.execute], pose) if len(way) else None)
        return way

    def _act(self, obs: dict) -> np.ndarray:
        pose = np.asarray(obs["pose"], float)
        depth = np.asarray(obs["depth"], float)
        self.obstacles.add(depth_obstacles(depth, pose, self.camera, self.max_range))
        self.obstacles.add(self._bump(pose))
        self.free.add(depth_free(depth, pose, self.camera))
        self.trail.append(pose[:2].copy())
        self._detect(obs, pose, depth)
        free, cost = self._map()
        clear_disc(free, self.frame, pose[:2], self.radius + self.cell)
        if self.goal is not None:
            return self._to_point(self.goal, pose, free, cost)
        if self.estimate is not None:
            path = self._path(free, cost, pose, self.estimate)
            if path is not None and np.linalg.norm(pose[:2] - self.estimate) >= ARRIVED:
                return self._waypoints(path, pose)
            self.dropped.append(self.estimate)               # reached without success, or unreachable
            self.estimate, self.turns = None, 3              # look around again: the goal may be near
        here = self.frame.world_to_index(pose[:2])
        field = GoalField(free, here, cost) if self.frame.contains(here) else None
        if self.evidence.any() and field is not None:
            way = self._to_object(pose, free, field)
            if way is not None:
                return way
        return self._search(pose, free, field)

    def _detect(self, obs: dict, pose: np.ndarray, depth: np.ndarray) -> None:
        """Object goals: mark the goal category's pixels (segmentation, privileged); image goals: match."""
        if obs.get("seg") is not None:
            self._place_objects(obs["seg"], depth, pose)
        if self.matcher is not None and self.estimate is None:
            est = self.matcher.locate(obs["rgb"], depth, pose)
            if est is not None and all(np.linalg.norm(est.pose[:2] - d) > 2 * ARRIVED for d in self.dropped):
                self.estimate = est.pose[:2]

    def _place_objects(self, seg: np.ndarray, depth: np.ndarray, pose: np.ndarray) -> None:
        """Every object pixel of the segmentation (H, W) that depth saw within range, placed on the planning
        grid once: the goal category's (MIN_PIXELS or more, not given up) mark the evidence; every object's
        (MIN_PIXELS or more) is remembered for the later goals of a sequence (`next_goal`)."""
        cam = self.camera.camera
        seen = cam.saw(depth) & (depth < self.max_range) & (seg >= 0)          # (H, W)
        ids = seg[seen]                                                        # (M,) object id per pixel
        pts = depth[seen][:, None] * cam.rays(*depth.shape)[seen]              # (M, 3) agent frame
        rc = self.frame.world_to_index(to_world_frame(pts[:, :2], pose))       # (M, 2) planning grid
        inside = self.frame.contains(rc)
        goal = np.isin(ids, list(self.goal_ids))
        if goal.sum() >= MIN_PIXELS:
            cells = rc[goal & inside]
            cells = cells[~self.rejected[cells[:, 0], cells[:, 1]]]
            self.evidence[cells[:, 0], cells[:, 1]] = True
        found, counts = np.unique(ids, return_counts=True)
        for oid in found[counts >= MIN_PIXELS]:
            cells = rc[(ids == oid) & inside]
            self.objects.setdefault(int(oid), np.zeros(self.frame.shape, bool))[cells[:, 0], cells[:, 1]] = True

    def _bump(self, pose: np.ndarray) -> np.ndarray:
        """(0 or 1, 2) world point of an obstacle felt, not seen: when the agent stands short of the waypoints
        it sent last (the protocol stopped it at a collision and returned it), just beyond the body on the
        way to the waypoint after the nearest one it reached."""
        start, way = self.sent
        self.sent = (None, None)
        if way is None or len(way) == 0:
            return np.zeros((0, 2))
        line = np.vstack([start, way])                           # (k + 1, 2) world
        i = int(np.argmin(np.linalg.norm(line - pose[:2], axis=1)))
        if i >= len(way) or np.linalg.norm(line[-1] - pose[:2]) < 0.05:
            return np.zeros((0, 2))
        step = line[i + 1] - pose[:2]
        n = float(np.linalg.norm(step))
        if n < 1e-6:
            return np.zeros((0, 2))
        return (pose[:2] + step / n * (self.radius + self.cell))[None]

    # ------------------------------------------------------------------ maps and paths

    def _map(self) -> tuple[np.ndarray, np.ndarray]:
        """(free (h, w) bool, cost (h, w)) the agent plans on (the module docstring): `explorer` blocks the
        plan's walls and depth's obstacles; `astar-plan-depth-trust` blocks depth's obstacles only and
        makes the cells a plan wall not yet seen free would block cost PRIOR_COST each."""
        if not self.trust:
            return self._free_and_cost(self.plan | self.obstacles.seen)
        prior = self.plan & ~self.free.seen
        hard = clearance_map(self.obstacles.seen, self.cell)
        both = clearance_map(self.obstacles.seen | prior, self.cell)
        cost = clearance_cost(both, self.radius, CLEARANCE_MARGIN, CLEARANCE_WEIGHT) + PRIOR_COST * (both <= self.radius)
        return hard > self.radius, cost

    def _plan_walls(self) -> np.ndarray:
        return self.plan & ~self.free.seen if self.trust else self.plan

    def _free_and_cost(self, blocked: np.ndarray):
        """(free (h, w) bool, cost (h, w)): inflated by the agent radius, the expert's clearance cost."""
        clear = clearance_map(blocked, self.cell)
        return clear > self.radius, clearance_cost(clear, self.radius, CLEARANCE_MARGIN, CLEARANCE_WEIGHT)

    def _to_point(self, goal: np.ndarray, pose: np.ndarray, free: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """Waypoints to a goal point: on the map, else on the plan without depth obstacles, else straight."""
        path = self._path(free, cost, pose, goal)
        if path is None:
            f, c = self._free_and_cost(self._plan_walls())
            clear_disc(f, self.frame, pose[:2], self.radius + self.cell)
            path = self._path(f, c, pose, goal)
        return self._waypoints(np.vstack([pose[:2], goal]) if path is None else path, pose)

    def _path(self, free, cost, pose, goal) -> np.ndarray | None:
        """(N, 2) world path from the believed position to world `goal` (its disc cleared), or None."""
        g, here = self.frame.world_to_index(goal), self.frame.world_to_index(pose[:2])
        if not (self.frame.contains(g) and self.frame.contains(here)):
            return None
        free = free.copy()
        clear_disc(free, self.frame, goal, self.radius + self.cell)
        rc = GoalField(free, g, cost).path_rc(here)
        if rc is None:
            return None
        path = self.frame.index_to_world(rc)
        path[0], path[-1] = pose[:2], goal
        return path

    def _along(self, field: GoalField, rc, pose) -> np.ndarray:
        """Waypoints along the agent's field (cheapest paths from the agent) to cell `rc`."""
        cells = field.path_rc(rc)[::-1]                        # agent -> rc
        path = self.frame.index_to_world(cells)
        path[0] = pose[:2]
        return self._waypoints(path, pose)

    def _waypoints(self, path: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(predict, 2) agent-frame waypoints every `spacing` m along a world path (N, 2), the last repeated."""
        way = resample_path(path, self.spacing)[1:self.predict + 1]
        if len(way) == 0:
            way = path[-1:]
        way = np.vstack([way, np.repeat(way[-1:], self.predict - len(way), axis=0)])
        return to_agent_frame(way, pose)

    # ------------------------------------------------------------------ a seen object

    def _to_object(self, pose, free, field) -> np.ndarray | None:
        """Waypoints to the cheapest untried free cell within APPROACH of the goal object's seen points; None
        when the object is given up (MAX_TRIES cells reached without success, or none reachable)."""
        from scipy.ndimage import distance_transform_edt

        near = distance_transform_edt(~self.evidence) * self.cell <= APPROACH
        here = self.frame.world_to_index(pose[:2])
        if self.target == "object" and near[here[0], here[1]] and not self.tried[here[0], here[1]]:
            clear_disc(self.tried, self.frame, pose[:2], 0.4)  # there, and the episode did not end
            self.tries += 1
        cand = near & free & ~self.tried & np.isfinite(field.cost_to_goal)
        if self.tries >= MAX_TRIES or not cand.any():
            self.rejected |= self.evidence                     # this object is given up
            self.evidence[:] = False
            self.tries, self.target = 0, None
            return None
        self.target = "object"
        rc = np.unravel_index(np.argmin(np.where(cand, field.cost_to_goal, np.inf)), cand.shape)
        return self._along(field, rc, pose)

    # ------------------------------------------------------------------ searching

    def _search(self, pose, free, field) -> np.ndarray:
        """A quarter turn of a look around, else the way to the next room or frontier, else the end."""
        if self.turns == 0 and field is not None:
            self._update_target(pose, field, free)
        if self.turns > 0:
            self.turns -= 1
            return self._turn(pose)
        if field is None or not isinstance(self.target, tuple):
            self.stop_reason = "search_exhausted"
            return np.zeros((0, 2))
        return self._along(field, self.target[2], pose)

    def _update_target(self, pose, field, free) -> None:
        """Keep the current room or frontier target, or choose the next (the module docstring)."""
        reach = np.isfinite(field.cost_to_goal)
        if isinstance(self.target, tuple):
            kind, k, rc = self.target
            self.spent += 1
            arrived = np.linalg.norm(self.frame.index_to_world(np.array(rc)) - pose[:2]) < ARRIVED
            stuck = self.spent >= 3 and np.linalg.norm(self.trail[-1] - self.trail[-3]) < STUCK
            seen = kind == "room" and self.rounds > 1 and self._seen_room(k)
            if arrived or stuck or self.spent > PATIENCE or not reach[rc] or seen:
                if kind == "room":
                    self.done_rooms.add(k)
                clear_disc(self.abandoned, self.frame, self.frame.index_to_world(np.array(rc)), 0.5)
                self.turns = 3 if arrived and kind == "room" else 0
                self.target = None
        if not isinstance(self.target, tuple):
            self.target, self.spent = self._next_target(field, reach, free), 0
        if self.target is None and self.rounds > 1:            # searched everything once: once more, every room
            self.rounds -= 1
            self.done_rooms.clear()
            self.abandoned[:] = False
            self.target = self._next_target(field, reach, free)

    def _seen_room(self, k: int) -> bool:
        """Depth has seen SEEN_ENOUGH of room k's floor."""
        cells = self.room_cells[k]
        return bool(cells.any()) and (self.free.seen & cells).sum() >= SEEN_ENOUGH * cells.sum()

    def _next_target(self, field, reach, free):
        """("room", k, rc) of the nearest reachable room not visited nor seen, else ("frontier", -1, rc) of the
        nearest reachable free inside cell depth has not seen (and not given up), else None."""
        cost = field.cost_to_goal
        rooms = []
        for k, c in enumerate(self.rooms.centres):
            rc = tuple(int(v) for v in self.frame.world_to_index(c))
            if k not in self.done_rooms and reach[rc] and (self.rounds == 1 or not self._seen_room(k)):
                rooms.append((float(cost[rc]), k, rc))
        if rooms:
            _, k, rc = min(rooms)
            return ("room", k, rc)
        unseen = self.inside & free & reach & ~self.free.seen & ~self.abandoned
        if not unseen.any():
            return None
        rc = np.unravel_index(np.argmin(np.where(unseen, cost, np.inf)), cost.shape)
        return ("frontier", -1, tuple(int(v) for v in rc))

    def _turn(self, pose) -> np.ndarray:
        """(1, 2) a LOOK_STEP step to the left (a quarter turn; the yaw follows the motion), or to the right
        when depth has seen an obstacle on the left."""
        for side in (1.0, -1.0):
            way = np.array([[0.0, side * LOOK_STEP]])
            xy = pose[:2] + LOOK_STEP * side * np.array([-np.sin(pose[2]), np.cos(pose[2])])
            rc = self.frame.world_to_index(xy)
            if not self.frame.contains(rc) or not self.obstacles.seen[rc[0], rc[1]]:
                return way
        return way


def make_searcher(name: str, maps=None, camera: SimConfig | None = None, eval_config=None) -> ExplorerAgent:
    """`explorer` or `astar-plan-depth-trust`, called as an agent factory is (see `baselines.make_baseline`)."""
    if name not in SEARCHERS:
        raise ValueError(f"{name!r} is not one of the search agents {SEARCHERS}")
    p = None if eval_config is None else eval_config.protocol
    return ExplorerAgent(name == SEARCHERS[1], camera=camera, maps=maps, predict=16 if p is None else p.predict,
                         execute=10 if p is None else p.execute)
