"""`FloVerseEnv`: the navigation problem of paper §4 as a `gymnasium.Env` on the kit's simulator.

§4 states the problem: at step t the agent sees s_t = (I_t, D_t, p_t), an
RGB image, a depth image and its pose p_t = (x, y, theta); it is given the
floor plan F of the level and a goal g, which is a point (PointNav), an
object label (ObjectNav) or an image (ImageNav). It acts, the pose moves,
p_{t+1} = Tr(E, p_t, a_t), and the episode succeeds when the agent gets
within d of the goal before T_max steps and before more than delta_max
collisions. The action space is either discrete (forward, turn left, turn
right, stop) or continuous 2-D waypoints; the kit uses the continuous one,
as the paper's policy does.

One step of this environment (a step here is one action; the evaluator, `evaluation.protocol`, runs this
env with one waypoint per action, so its step, and its T_max = 500, count 10 cm waypoints: docs/reference.md,
"Conventions"):

1. the action is `waypoints_per_action` (default 8) waypoints (x, y) in the
   **agent frame at the start of the step**: metres, x forward, y to the
   left, each a position relative to the agent (cumulative, not per-waypoint
   deltas); repeat the last waypoint to stop early;
2. the agent moves in a straight line to each waypoint in turn, each motion
   checked by `Simulator.motion_collides` (the agent is an upright cylinder,
   see `floverse_lite.sim.simulator`);
3. on a collision the agent stops at the last collision-free pose before the
   obstacle, the collision counter goes up by one and the rest of the action
   is dropped. (The paper's evaluator adds a "safety mechanism": after a
   collision it returns the agent to its previous state and turns it towards
   the goal; that belongs to the evaluator, not to the environment.) Leaving
   the mapped area (the box of the floor plan and the navigable map) is
   stopped the same way and counts as a collision;
4. the yaw becomes the heading of the last segment actually moved (unchanged
   when the agent did not move), and the camera renders the new view.

Success rule (§4, §6): after a step, the agent is within
`episode.success_distance` (d = 1 m) of any of `episode.success_xy` (for
ObjectNav: the viewpoints of every instance of the category) and has had at
most `max_collisions` collisions (delta_max = 15; §4 and supp. fail episodes
that "exceed" / have "more than" 15, §6 says "fewer than 15"; the kit takes
more than 15 as failure). Then `terminated` is True. `terminated` is also True
(a failure) as soon as collisions exceed `max_collisions`; `truncated` is True
after `max_steps` (T_max = 500) steps, each one action of `waypoints_per_action` waypoints (the evaluator's
`ProtocolConfig.max_steps` counts waypoints instead). There is no stop action: reaching the goal ends the
episode.

Random episodes: `reset()` without `episodes` draws a PointNav episode whose start and goal are at least
MIN_RANDOM_DISTANCE (3 m) apart in a straight line, when possible; the episodes of `collect` and `evaluate`
are drawn by `data.episodes.sample_episode`, at least `EpisodeConfig.min_geodesic` (5 m) geodesic.

SPL (Anderson et al. 2018, "On Evaluation of Embodied Navigation Agents";
paper §6): S * l / max(p, l), S = 1 on success else 0, p = the path the agent
walked, l = the shortest path from the start to the success region, every
free cell of the 5 cm planning grid within d of a success position (for
ObjectNav: of any instance), `Episode.spl_reference`: the evaluator's l
(`evaluation.metrics` says why not the path to the goal point, with which
every shortest-way success scored 1.0). It costs a Dijkstra on the grid, so
it is measured once per episode, when first asked for (`spl_reference()`).
`info["spl"]` is given on the last step.

Reward (the paper trains by imitation; this is for one's own RL experiments):
the decrease of the Euclidean distance to the nearest success position during
the step, +10 on success, -1 for a collision.

Frames: world = metres, Z up, yaw counter-clockwise from +x (`p_t`, goal
points, `info`); agent = origin at the agent, x along its yaw, y to its left
(`to_agent_frame`, `to_world_frame`, the action); floor-plan pixels = the
plan's `GridFrame` (row 0 at the top/north, columns along +x).
"""
from __future__ import annotations

import math
import string
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import validate
from ..errors import EpisodeError, FloorPlanError
from ..geometry.astar import PLANNING_CELL, downsample_free, plan_path
from ..geometry.floorplan import FloorPlan
from ..geometry.floorplan import floor_plan as build_floor_plan
from ..geometry.frames import to_agent_frame, to_world_frame, wrap_angle  # noqa: F401 - to_agent_frame re-exported
from ..geometry.navmap import NavMap, NavMapConfig, navigable_map
from ..geometry.pathlength import spl
from ..geometry.sceneio import Scene, load_scene
from .episode import GOAL_TYPES, Episode
from .simulator import SimConfig, Simulator

SUCCESS_REWARD = 10.0      # added on the step that reaches the goal
COLLISION_REWARD = -1.0    # added on a step that ends in a collision
MIN_RANDOM_DISTANCE = 3.0  # m, straight-line start-goal distance of random PointNav episodes (when possible);
                           # collected and evaluation episodes: EpisodeConfig.min_geodesic, 5 m geodesic
GOAL_CHARSET = string.ascii_letters + string.digits + string.punctuation + " "   # object labels' characters


# ----------------------------------------------------------------------------- maps of this scene?

MAP_FIT_TOLERANCE = 0.5   # m: a map's box may miss the level's geometry, or pass the scene's, by this much
MAP_HEIGHT_TOLERANCE = 0.1  # m: a map's floor height may differ from the level's by this much


def check_maps_fit(scene: Scene, level: int, level_height: float, maps: dict) -> None:
    """Raise FloorPlanError naming the map when one of `maps` ({name: FloorPlan | NavMap}) is not of this level.

    A map of this scene and level covers the xy box of the level's geometry
    (faces from its floor up to the next floor) and stays inside the scene's
    box, each within MAP_FIT_TOLERANCE, and its floor height is the level's
    (within MAP_HEIGHT_TOLERANCE, when the scene records floor heights).
    Maps of another apartment or another storey fail one of these.
    """
    v, f = scene.arrays()
    tri = v[f]                                                              # (F, 3, 3) world, m
    zc = tri[:, :, 2].mean(1)
    above = [h for h in scene.levels if h > level_height + MAP_HEIGHT_TOLERANCE]
    sel = (zc >= level_height - 0.05) & (zc < (min(above) - 0.05 if above else np.inf))
    lv = tri[sel][:, :, :2].reshape(-1, 2) if sel.any() else tri[:, :, :2].reshape(-1, 2)
    need_lo, need_hi = lv.min(0) + MAP_FIT_TOLERANCE, lv.max(0) - MAP_FIT_TOLERANCE    # must be covered
    allxy = tri[:, :, :2].reshape(-1, 2)
    may_lo, may_hi = allxy.min(0) - MAP_FIT_TOLERANCE - 0.25, allxy.max(0) + MAP_FIT_TOLERANCE + 0.25  # + plan pad
    for name, m in maps.items():
        x0, x1, y0, y1 = m.frame.extent
        lo, hi = np.array([x0, y0]), np.array([x1, y1])
        if (lo > need_lo).any() or (hi < need_hi).any() or (lo < may_lo).any() or (hi > may_hi).any():
            raise FloorPlanError(
                f"the {name} given does not belong to scene {scene.name!r} level {level}: it covers x "
                f"{x0:.1f}..{x1:.1f} m, y {y0:.1f}..{y1:.1f} m, the level's geometry spans x {lv[:, 0].min():.1f}.."
                f"{lv[:, 0].max():.1f} m, y {lv[:, 1].min():.1f}..{lv[:, 1].max():.1f} m; pass the maps of this "
                "scene and level (or none, to build them)")
        if scene.levels and abs(m.level_height - level_height) > MAP_HEIGHT_TOLERANCE:
            raise FloorPlanError(f"the {name} given is of a floor at z = {m.level_height:.2f} m, but level {level} "
                                 f"of scene {scene.name!r} is at z = {level_height:.2f} m; pass the maps of this "
                                 "scene and level (or none, to build them)")


# ----------------------------------------------------------------------------- the environment


class FloVerseEnv(gym.Env):
    """Floor-plan-guided navigation in one level of a scene (paper §4), with continuous waypoint actions.

    scene: a `Scene` or a scene folder (`load_scene`). level: the level (floor) index.
    episodes: Episodes (or their JSON dicts) that `reset()` draws from with
        `self.np_random`; None: `reset()` samples a random PointNav episode.
    sim_config: the simulator's camera and agent (`SimConfig`; default 96 x 96 px, no segmentation).
    floor_plan / navmap: the level's `FloorPlan` and `NavMap` (e.g. loaded from a
        collected dataset); built with `floor_plan()` / `navigable_map()` when not given.
        The floor height the simulator uses is the navmap's, else `scene.levels[level]`,
        else the floor plan's estimate.
    waypoints_per_action: K, waypoints per action. max_step_distance: metres, bound of
        every waypoint coordinate. max_steps: T_max, in actions of K waypoints (the evaluator's
        `ProtocolConfig.max_steps` counts single 10 cm waypoints). max_collisions: delta_max.
    goal_modalities: "own" gives only the episode's own goal modality (an ObjectNav
        agent is not told the point); "all" gives every modality the episode has
        (object and image episodes carry point, label and image, supp. D).
    render_mode: None or "rgb_array" (`render()` returns the current RGB view).

    Observation (a dict; H x W the camera, Hf x Wf the floor plan):
        rgb         (H, W, 3) uint8, the camera view I_t
        depth       (H, W, 1) float32, metric z-depth D_t, metres in [0, far] (a Gymnasium Box keeps the
                    channel axis; the evaluator hands an agent (H, W), `evaluation.agent`)
        pose        (3,) float32, world [x, y, yaw] p_t
        floor_plan  (Hf, Wf) uint8, the level's plan F: walls 0, elsewhere 255 (fixed per env)
        goal_point  (2,) float32, world [x, y] of the goal (zeros when not given)
        goal_object str, the goal category ("" when not given)
        goal_image  (H, W, 3) uint8, the goal view (zeros when not given)
        goal_mask   (3,) int8, which goals are given, over (point, object, image)
    Action: (K, 2) float32 agent-frame waypoints at the start of the step (see the module
        docstring), every coordinate in [-max_step_distance, max_step_distance].
    info: collisions (so far), collided (this step), distance_to_goal (m, Euclidean, to the
        nearest success position), success, steps, path_length (m walked), episode_id,
        goal_type, and "spl" on the step that ends the episode. `record()` gives the ended episode as a
        record `evaluation.metrics.summarize` reads.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scene: Scene | str | Path, level: int = 0, episodes=None,
                 sim_config: SimConfig | None = None, floor_plan: FloorPlan | None = None,
                 navmap: NavMap | None = None, waypoints_per_action: int = 8, max_step_distance: float = 2.0,
                 max_steps: int = 500, max_collisions: int = 15, goal_modalities: str = "own",
                 render_mode: str | None = None):
        validate.check_choice("goal_modalities", goal_modalities, ("own", "all"))
        validate.check_choice("render_mode", render_mode, (None, "rgb_array"))
        validate.positive_int("waypoints_per_action", waypoints_per_action)
        validate.finite("max_step_distance", max_step_distance, above=0.0)
        validate.positive_int("max_steps", max_steps)
        validate.positive_int("max_collisions", max_collisions, minimum=0)
        self.scene = scene if isinstance(scene, Scene) else load_scene(scene)
        self.level = int(level)
        self.waypoints_per_action, self.max_step_distance = int(waypoints_per_action), float(max_step_distance)
        self.max_steps, self.max_collisions = int(max_steps), int(max_collisions)
        self.goal_modalities, self.render_mode = goal_modalities, render_mode
        self.sim_config = cfg = sim_config or SimConfig(segmentation=False)

        # The level's maps, and one floor height for all of them and the simulator.
        self.floor_plan = floor_plan if floor_plan is not None else build_floor_plan(self.scene, self.level)
        if navmap is not None:
            height = navmap.level_height
        elif self.scene.levels:
            height = float(self.scene.levels[self.level]) if self.level < len(self.scene.levels) else None
            if height is None:
                raise FloorPlanError(f"scene {self.scene.name!r} has levels {self.scene.levels}; "
                                     f"level {self.level} does not exist")
        else:
            height = self.floor_plan.level_height
        self.navmap = navmap if navmap is not None else navigable_map(
            self.scene, self.level, NavMapConfig(agent_radius=cfg.agent_radius), level_height=height)
        for name, m in (("floor_plan", self.floor_plan), ("navmap", self.navmap)):
            if m.level != self.level:
                raise FloorPlanError(f"the {name} given is of level {m.level}, not of level {self.level}")
        check_maps_fit(self.scene, self.level, height, {"floor_plan": self.floor_plan, "navmap": self.navmap})
        self.sim = Simulator(self.scene, cfg, level=self.level, level_height=height)

        # The mapped area (world box): the agent may not leave it.
        boxes = np.array([self.floor_plan.frame.extent, self.navmap.frame.extent])   # (2, 4) x0 x1 y0 y1
        self.bounds = (boxes[:, 0].min(), boxes[:, 1].max(), boxes[:, 2].min(), boxes[:, 3].max())
        x0, x1, y0, y1 = self.bounds
        self.episodes = [e if isinstance(e, Episode) else Episode.from_json(e) for e in (episodes or [])]

        H, W = cfg.height, cfg.width
        world_lo, world_hi = np.array([x0, y0], np.float32), np.array([x1, y1], np.float32)
        self.observation_space = spaces.Dict({
            "rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
            "depth": spaces.Box(0.0, cfg.far, (H, W, 1), np.float32),
            "pose": spaces.Box(np.append(world_lo, -np.pi).astype(np.float32),
                               np.append(world_hi, np.pi).astype(np.float32), dtype=np.float32),
            "floor_plan": spaces.Box(0, 255, self.floor_plan.image.shape, np.uint8),
            "goal_point": spaces.Box(np.minimum(world_lo, 0), np.maximum(world_hi, 0), dtype=np.float32),
            "goal_object": spaces.Text(max_length=128, min_length=0, charset=GOAL_CHARSET),
            "goal_image": spaces.Box(0, 255, (H, W, 3), np.uint8),
            "goal_mask": spaces.MultiBinary(3),
        })
        d = self.max_step_distance
        self.action_space = spaces.Box(-d, d, (self.waypoints_per_action, 2), np.float32)

        self.episode: Episode | None = None
        self.pose = np.zeros(3)                 # (3,) world [x, y, yaw], float64
        self.path_xy = np.zeros((0, 2))         # (N, 2) world positions visited this episode
        self._plan_grid = None                  # (free (h, w) bool, GridFrame): random episodes and SPL, lazily
        self._spl_reference = None              # metres, the episode's l, lazily (one Dijkstra)
        self._done = False

    # ------------------------------------------------------------------------- reset

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: options["episode"] (an Episode or its JSON dict), else one drawn from
        `episodes` with `self.np_random`, else a random PointNav episode. Returns (obs, info).

        seed: seeds `self.np_random` (Gymnasium's convention), which draws the episode when none is given.
        """
        super().reset(seed=seed)
        options = options or {}
        if options.get("episode") is not None:
            ep = options["episode"]
            ep = ep if isinstance(ep, Episode) else Episode.from_json(ep)
        elif self.episodes:
            ep = self.episodes[int(self.np_random.integers(len(self.episodes)))]
        else:
            ep = self._random_episode()
        self._check_episode(ep)
        self.episode = ep
        self.pose = np.array([ep.start[0], ep.start[1], float(wrap_angle(ep.start[2]))])
        self.path_xy = self.pose[None, :2].copy()
        self.collisions, self.steps, self.path_length = 0, 0, 0.0
        self._done, self._success = False, False
        self._spl_reference = None

        # Goals (fixed for the episode): which modalities, and the goal image if given.
        own = GOAL_TYPES.index(ep.goal_type)
        has = np.array([True, ep.goal_type != "point", ep.goal_type != "point"])   # point, object, image
        mask = has if self.goal_modalities == "all" else np.arange(3) == own
        H, W = self.sim_config.height, self.sim_config.width
        self._goal = {
            "goal_point": (ep.goal if mask[0] else np.zeros(2)).astype(np.float32),
            "goal_object": ep.category if mask[1] else "",
            "goal_image": (self.sim.render(*ep.goal_view, segmentation=False).rgb if mask[2]
                           else np.zeros((H, W, 3), np.uint8)),
            "goal_mask": mask.astype(np.int8),
        }
        self._view = self.sim.render(*self.pose, segmentation=False)
        return self._observation(), self._info()

    def _check_episode(self, ep: Episode) -> None:
        """Raise EpisodeError when `ep` cannot be run in this env (other scene or level, bad start)."""
        where = f"episode {ep.episode_id!r}"
        if ep.scene != self.scene.name or ep.level != self.level:
            raise EpisodeError(f"{where} is in scene {ep.scene!r} level {ep.level}, but this env simulates "
                               f"scene {self.scene.name!r} level {self.level}; make an env for that scene")
        if not (np.isfinite(ep.start).all() and np.isfinite(ep.success_xy).all() and len(ep.success_xy)):
            raise EpisodeError(f"{where} has a non-finite start or no success positions")
        x0, x1, y0, y1 = self.bounds
        for name, xy in (("start", ep.start[:2]), ("goal", ep.goal)):
            if not (x0 < xy[0] < x1 and y0 < xy[1] < y1):
                raise EpisodeError(f"{where}: its {name} ({xy[0]:.2f}, {xy[1]:.2f}) m lies outside the "
                                   f"mapped area x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f} m")
        if self.sim.collides(ep.start[0], ep.start[1]):
            raise EpisodeError(f"{where}: the agent at its start ({ep.start[0]:.2f}, {ep.start[1]:.2f}) m "
                               "touches scene geometry, so it could never move; pick a free start")
        if ep.goal_view is not None and not np.isfinite(ep.goal_view).all():
            raise EpisodeError(f"{where} has a non-finite goal_view")
        if any(ch not in GOAL_CHARSET for ch in ep.category) or len(ep.category) > 128:
            raise EpisodeError(f"{where}: category {ep.category!r} must be at most 128 printable ASCII characters")

    def _random_episode(self) -> Episode:
        """A PointNav episode: start and goal free (on the 5 cm planning grid and in the simulator),
        connected, at least MIN_RANDOM_DISTANCE apart in a straight line when possible."""
        free, frame = self._planning_grid()
        cells = np.argwhere(free)                                       # (n, 2) row, col
        rng, best = self.np_random, None
        for _ in range(64):
            a, b = frame.index_to_world(cells[rng.integers(len(cells), size=2)])   # (2,) world each
            if self.sim.collides(*a) or self.sim.collides(*b):
                continue
            res = plan_path(free, a, b, frame)
            if not res.found:
                continue
            straight = float(np.linalg.norm(b - a))
            if best is None or straight > best[0]:
                best = (straight, a, b, res.length)
            if straight >= MIN_RANDOM_DISTANCE:
                break
        if best is None:
            raise EpisodeError(f"no random PointNav episode could be made on level {self.level} of "
                               f"{self.scene.name!r}: no two connected free positions found in 64 tries")
        _, a, b, length = best
        yaw = float(rng.uniform(-np.pi, np.pi))
        number = int(rng.integers(10 ** 8))
        return Episode(f"{self.scene.name}_L{self.level}_random_{number:08d}", self.scene.name, self.level,
                       "point", [a[0], a[1], yaw], b, b[None], length)

    def _planning_grid(self):
        """(free (h, w) bool, GridFrame): the navmap downsampled to about 5 cm (computed once per env)."""
        if self._plan_grid is None:
            res = self.navmap.frame.resolution
            cell = max(1, round(PLANNING_CELL / res)) * res
            free, frame = downsample_free(self.navmap.free, self.navmap.frame, cell)
            if not free.any():
                raise FloorPlanError(f"the navigable map of level {self.level} of {self.scene.name!r} has no "
                                     f"free {cell:g} m planning cell; check the map")
            self._plan_grid = (free, frame)
        return self._plan_grid

    # ------------------------------------------------------------------------- step

    def step(self, action):
        """Execute one action: (K, 2) waypoints, agent frame at the step's start pose, metres.

        Returns (obs, reward, terminated, truncated, info). reward: metres gained towards the goal, plus
        SUCCESS_REWARD on success and COLLISION_REWARD per colliding step; terminated on success or on the
        (max_collisions + 1)-th collision, truncated at max_steps (see the module docstring).
        """
        if self.episode is None:
            raise EpisodeError("step() was called before reset(); call reset() to start an episode")
        if self._done:
            raise EpisodeError(f"episode {self.episode.episode_id!r} is over; call reset() to start another")
        local = self._checked_action(action)                           # (K, 2) agent frame
        targets = to_world_frame(local, self.pose)                      # (K, 2) world
        before = self.episode.distance_to_goal(self.pose[:2])
        xy, yaw, collided = self.pose[:2].copy(), self.pose[2], False
        for q in targets:
            stop, hit = self._move(xy, q)
            moved = float(np.linalg.norm(stop - xy))
            if moved > 1e-9:
                yaw = math.atan2(stop[1] - xy[1], stop[0] - xy[0])
                self.path_length += moved
                xy = stop
                self.path_xy = np.vstack([self.path_xy, xy])
            if hit:
                collided = True
                break                                                   # the rest of the action is dropped
        self.pose = np.array([xy[0], xy[1], yaw])
        self.steps += 1
        self.collisions += int(collided)
        self._view = self.sim.render(*self.pose, segmentation=False)

        failed = self.collisions > self.max_collisions
        self._success = (not failed) and self.episode.is_success(xy)
        terminated = self._success or failed
        truncated = (not terminated) and self.steps >= self.max_steps
        self._done = terminated or truncated
        after = self.episode.distance_to_goal(xy)
        reward = (before - after) + SUCCESS_REWARD * self._success + COLLISION_REWARD * collided
        info = self._info(collided)
        if self._done:
            info["spl"] = self.spl()
        return self._observation(), float(reward), bool(terminated), bool(truncated), info

    def _checked_action(self, action) -> np.ndarray:
        """(K, 2) float64 agent-frame waypoints; ValueError naming what is wrong."""
        a = np.asarray(action, dtype=float)
        K, d = self.waypoints_per_action, self.max_step_distance
        if a.shape != (K, 2):
            raise ValueError(f"action must be ({K}, 2) agent-frame waypoints (x forward, y left, metres), "
                             f"got shape {a.shape}; repeat the last waypoint to stop early")
        if not np.isfinite(a).all():
            raise ValueError(f"action has NaN or infinite waypoints at rows {np.flatnonzero(~np.isfinite(a).all(1))}"
                             "; a policy produced invalid numbers")
        if np.abs(a).max() > d * (1 + 1e-6):
            raise ValueError(f"action waypoints must lie within +-{d:g} m in the agent frame, got a coordinate of "
                             f"{np.abs(a).max():.2f} m; are they world coordinates? convert with "
                             "to_agent_frame(waypoints, obs['pose'])")
        return a

    def _move(self, xy: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, bool]:
        """Straight motion xy -> q (world). Returns (where the agent stops (2,), collided)."""
        x0, x1, y0, y1 = self.bounds
        seg, t_out = q - xy, 1.0
        for k, (lo, hi) in enumerate(((x0, x1), (y0, y1))):             # where the motion leaves the box
            if seg[k] > 0 and q[k] >= hi:
                t_out = min(t_out, (hi - 1e-3 - xy[k]) / seg[k])
            elif seg[k] < 0 and q[k] <= lo:
                t_out = min(t_out, (lo + 1e-3 - xy[k]) / seg[k])
        end = xy + max(t_out, 0.0) * seg
        check = self.sim.motion_collides(xy, end)
        if check.collided:
            return check.stop_xy, True
        return end, t_out < 1.0

    # ------------------------------------------------------------------------- metrics and views

    def spl_reference(self) -> float:
        """The episode's l of SPL, metres: the shortest path from its start to the success region on the
        planning grid (`Episode.spl_reference`), measured on the first call of the episode."""
        if self.episode is None:
            raise EpisodeError("spl_reference() was called before reset(); call reset() to start an episode")
        if self._spl_reference is None:
            self._spl_reference = self.episode.spl_reference(*self._planning_grid())
        return self._spl_reference

    def spl(self) -> float:
        """Success weighted by path length, S * l / max(p, l) (Anderson et al. 2018; §6), so far; l is
        `spl_reference()`, the evaluator's (0 without computing l when the agent has not succeeded)."""
        return spl(True, self.spl_reference(), self.path_length) if self._success else 0.0

    def record(self) -> dict:
        """The episode so far as a record that `evaluation.metrics.summarize` reads: episode_id, goal_type,
        success (bool), spl (in [0, 1], 0 until success), collisions, steps (this env's steps: one action of
        `waypoints_per_action` waypoints each; the evaluator's records count single waypoints), path_length
        (metres walked) and failure ("" on success, "collisions" past `max_collisions`, "steps" otherwise).
        Call it when the episode has ended (terminated or truncated)."""
        if self.episode is None:
            raise EpisodeError("record() was called before reset(); call reset() to start an episode")
        failure = "" if self._success else ("collisions" if self.collisions > self.max_collisions else "steps")
        return {"episode_id": self.episode.episode_id, "goal_type": self.episode.goal_type,
                "success": bool(self._success), "spl": float(self.spl()), "collisions": int(self.collisions),
                "steps": int(self.steps), "path_length": float(self.path_length), "failure": failure}

    def _observation(self) -> dict:
        v = self._view
        return {"rgb": v.rgb.copy(), "depth": v.depth[..., None].astype(np.float32),
                "pose": self.pose.astype(np.float32), "floor_plan": self.floor_plan.image.astype(np.uint8),
                "goal_point": self._goal["goal_point"].copy(), "goal_object": self._goal["goal_object"],
                "goal_image": self._goal["goal_image"].copy(), "goal_mask": self._goal["goal_mask"].copy()}

    def _info(self, collided: bool = False) -> dict:
        ep = self.episode
        return {"collisions": int(self.collisions), "collided": bool(collided),
                "distance_to_goal": ep.distance_to_goal(self.pose[:2]), "success": bool(self._success),
                "steps": int(self.steps), "path_length": float(self.path_length), "episode_id": ep.episode_id,
                "goal_type": ep.goal_type}

    def render(self):
        """The current RGB view, (H, W, 3) uint8, for render_mode "rgb_array" (None otherwise)."""
        if self.render_mode == "rgb_array" and self.episode is not None:
            return self._view.rgb.copy()
        return None

    def close(self) -> None:
        """Close the simulator (safe to call twice)."""
        if hasattr(self, "sim"):
            self.sim.close()
