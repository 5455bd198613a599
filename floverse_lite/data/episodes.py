"""Goals, starts and A* expert trajectories for the three goal types (paper §3.3, supp. D).

The paper: "For PointNav, goals are randomly sampled positions on the navigable
map, whereas for ObjectNav and ImageNav, goals correspond to annotated object
locations. The start position is randomly chosen from navigable areas at least
5 m away from the goal. The shortest path between each start-goal pair is
computed using the A* algorithm and discretized into waypoints at 10 cm
intervals. At each waypoint, the agent's pose and RGBD observations are
recorded."

The kit follows it step by step:

1. `LevelMaps.build`: the level's navigable map (supp. B), its object goals
   with viewpoints (supp. C), its floor plan (supp. A), and a 5 cm planning
   grid for A*.
2. `sample_episode`: a goal of the asked type, then a start whose *geodesic*
   distance to the goal is at least 5 m (a Dijkstra distance field from the goal
   over the same 8-connected grid A* uses).
3. `expert_path`: A* from start to goal. A plain shortest path hugs the
   agent-radius boundary, so a policy imitating it scrapes every door frame;
   with `margin` > 0 the expert pays extra for cells closer than
   `agent_radius + margin` to an obstacle (a distance-transform cost), so it
   keeps that clearance wherever a passage allows and still goes through narrow
   ones. `margin = 0` is the paper's plain shortest path; the episode's
   geodesic distance, and SPL's l (the plain shortest path to the success
   region, `geometry.pathlength.spl_reference`), never see the margin.
4. `expert_poses`: waypoints every 10 cm, each with the heading of the path.

Frames: world (x, y) metres, yaw radians counter-clockwise from +x.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix

from .. import validate
from ..errors import EpisodeError, PlanningError
from ..geometry.astar import downsample_free, plan_path, resample_path
from ..geometry.catalogue import UNSEEN_CATEGORIES
from ..geometry.floorplan import FloorPlan
from ..geometry.grid import GridFrame
from ..geometry.level import build_level
from ..geometry.navmap import NavMap, NavMapConfig
from ..geometry.objectgoals import ObjectGoalSet
from ..geometry.pathlength import geodesic_field, grid_graph  # noqa: F401 - re-exported: the episodes' geodesic
from ..geometry.typedrooms import TypedRooms
from ..sim.episode import GOAL_TYPES, Episode


@dataclass(frozen=True)
class EpisodeConfig:
    """How episodes and expert trajectories are made (metres unless stated)."""

    min_geodesic: float = 5.0          # start at least this far from the goal, geodesically (§3.3; FloVerseEnv's
                                       # random episodes use 3 m straight-line, `sim.env.MIN_RANDOM_DISTANCE`)
    waypoint_spacing: float = 0.10     # expert waypoints every 10 cm (§3.3)
    plan_cell: float = 0.05            # A* grid cell; a multiple of the navigable map's pixel
    margin: float = 0.10               # expert clearance beyond the agent radius; 0 = plain shortest path
    margin_weight: float = 4.0         # extra cost per cell step at zero clearance (scaled linearly to 0 at the margin)
    success_distance: float = 1.0      # d of §4 / §6
    max_tries: int = 30                # attempts to sample one episode before giving up
    navmap: NavMapConfig = NavMapConfig(resolution=0.01)

    def __post_init__(self):
        validate.finite("min_geodesic", self.min_geodesic, minimum=0.0)
        validate.finite("waypoint_spacing", self.waypoint_spacing, above=0.0)
        validate.finite("plan_cell", self.plan_cell, above=0.0)
        validate.finite("margin", self.margin, minimum=0.0)
        validate.finite("margin_weight", self.margin_weight, minimum=0.0)
        validate.finite("success_distance", self.success_distance, above=0.0)
        validate.positive_int("max_tries", self.max_tries)
        if not isinstance(self.navmap, NavMapConfig):
            raise ValueError(f"navmap must be a NavMapConfig, not {type(self.navmap).__name__}")
        k = self.plan_cell / self.navmap.resolution
        if k < 1 - 1e-9 or abs(k - round(k)) > 1e-6:
            raise ValueError(f"plan_cell ({self.plan_cell} m) must be a whole multiple of the navigable map's "
                             f"pixel ({self.navmap.resolution} m)")

    @staticmethod
    def paper() -> "EpisodeConfig":
        """The paper's expert: the plain A* shortest path (no clearance margin)."""
        return EpisodeConfig(margin=0.0)


@dataclass
class LevelMaps:
    """Everything about one level of a scene that episodes need.

    navmap: navigable map (supp. B, kept region: the largest).
    plan_free: (h, w) bool planning grid at `config.plan_cell`, on `plan_frame`.
    clearance_cost: (h, w) float extra A* cost per cell for the expert margin.
    goals: object goals with viewpoints (supp. C). floor_plan: the level's floor plan (supp. A).
    rooms: the level's typed rooms (`geometry.typedrooms.TypedRooms`), None for a mesh without room types.
    """

    scene_name: str
    level: int
    navmap: NavMap
    plan_free: np.ndarray
    plan_frame: GridFrame
    clearance_cost: np.ndarray
    goals: ObjectGoalSet
    floor_plan: FloorPlan
    config: EpisodeConfig
    rooms: TypedRooms | None = None

    @staticmethod
    def build(scene, level: int = 0, config: EpisodeConfig | None = None, seed: int = 0,
              navmap: NavMap | None = None, floor_plan: FloorPlan | None = None) -> "LevelMaps":
        """Navigable map, object goals, floor plan (`geometry.level.build_level`, as every caller builds them)
        and planning grid of `scene`'s level `level`.

        navmap, floor_plan: maps already built for this level (built here when not given).
        """
        cfg = config or EpisodeConfig()
        lv = build_level(scene, level, navmap_config=cfg.navmap, seed=seed, navmap=navmap,
                         floor_plan=floor_plan)
        nav = lv.navmap
        free, frame = downsample_free(nav.free, nav.frame, cfg.plan_cell)
        # clearance of a coarse cell: the smallest clearance of its fine pixels (conservative)
        k = int(round(cfg.plan_cell / nav.frame.resolution))
        clr = np.zeros((free.shape[0] * k, free.shape[1] * k), np.float32)
        clr[:nav.frame.shape[0], :nav.frame.shape[1]] = nav.clearance
        clr = clr.reshape(free.shape[0], k, free.shape[1], k).min(axis=(1, 3))
        cost = clearance_cost(clr, nav.agent_radius, cfg.margin, cfg.margin_weight)
        return LevelMaps(scene.name, level, nav, free, frame, cost, lv.goals, lv.floor_plan, cfg, lv.rooms)

    @cached_property
    def graph(self) -> csr_matrix:
        """A*'s graph over the planning grid (see `grid_graph`), built once per level."""
        return grid_graph(self.plan_free)

    def cell_of(self, xy) -> tuple[int, int] | None:
        """Planning-grid (row, col) of a world point, or None when off the grid or not free."""
        rc = self.plan_frame.world_to_index(np.asarray(xy, float))
        if not self.plan_frame.contains(rc) or not self.plan_free[rc[0], rc[1]]:
            return None
        return int(rc[0]), int(rc[1])


def clearance_cost(clearance: np.ndarray, radius: float, margin: float, weight: float) -> np.ndarray:
    """(h, w) extra cost per cell: `weight` at clearance `radius`, falling linearly to 0 at `radius + margin`.

    clearance: (h, w) metres to the nearest obstacle. margin 0 gives all zeros (plain shortest path).
    """
    if margin <= 0:
        return np.zeros(clearance.shape)
    return weight * np.clip((radius + margin - clearance) / margin, 0.0, 1.0)


# ----------------------------------------------------------------------------- 2. goals and starts


def sample_episode(maps: LevelMaps, goal_type: str, rng: np.random.Generator, episode_id: str,
                   split: str = "train") -> tuple[Episode, np.ndarray]:
    """Sample one episode of `goal_type` and its expert trajectory.

    Returns (episode, poses) with poses (N, 3) world [x, y, yaw] at every
    waypoint. Raises EpisodeError naming the reason when no episode could be
    made in `config.max_tries` attempts (no object goals, no start far enough).
    The goal image of object and image episodes is rendered by the caller
    (`floverse_lite.data.collect`) at `episode.goal_view`.
    """
    cfg = maps.config
    if goal_type not in GOAL_TYPES:
        raise EpisodeError(f"goal type must be one of {', '.join(map(repr, GOAL_TYPES))}, not {goal_type!r}"
                           f"{validate.did_you_mean(goal_type, GOAL_TYPES)}")
    validate.check_choice("split", split, ("train", "eval"))
    last = "no attempt made"
    for _ in range(cfg.max_tries):
        try:
            goal_spec, targets_rc = draw_goal(maps, goal_type, rng, split)
        except EpisodeError as e:
            raise EpisodeError(f"{episode_id}: {e}") from e
        if not targets_rc:
            last = "the goal's positions are not on the planning grid"
            continue
        field = geodesic_field(maps.graph, maps.plan_free.shape, targets_rc, maps.plan_frame.resolution)  # (h, w) m
        far = np.argwhere(np.isfinite(field) & (field >= cfg.min_geodesic))
        if not len(far):
            last = f"no navigable start {cfg.min_geodesic} m (geodesic) or more from the goal"
            continue
        start_rc = far[rng.integers(len(far))]
        try:
            return goal_episode(maps, goal_type, goal_spec, targets_rc, start_rc, episode_id, split)
        except PlanningError as e:
            last = str(e)
            continue
    raise EpisodeError(f"{episode_id}: could not make a {goal_type} episode in {cfg.max_tries} tries: {last}")


def goal_episode(maps: LevelMaps, goal_type: str, goal_spec: dict, targets_rc: list, start_rc, episode_id: str,
                 split: str = "train") -> tuple[Episode, np.ndarray]:
    """The episode of a drawn goal (`draw_goal`) from planning-grid cell `start_rc` (row, col), and its expert
    poses (N, 3) world: the expert ends at the success position nearest the start, geodesically.

    targets_rc: the planning-grid cells of the goal's success positions (those on the grid).
    Raises PlanningError when the goal cannot be reached from the start.
    """
    cfg = maps.config
    start_xy = maps.plan_frame.index_to_world(np.asarray(start_rc))
    back = geodesic_field(maps.graph, maps.plan_free.shape, [tuple(int(v) for v in start_rc)],
                          maps.plan_frame.resolution)
    dists = [back[rc] for rc in targets_rc]
    best = int(np.argmin(dists))
    if not np.isfinite(dists[best]):
        raise PlanningError("no success position of the goal is reachable from the start")
    goal_xy = maps.plan_frame.index_to_world(np.array(targets_rc[best]))
    poses, expert_len, geodesic = expert_poses(maps, start_xy, goal_xy)
    spec = dict(goal_spec)
    if goal_type == "object":   # keep the viewpoint of the instance the expert reaches
        spec["goal_view"] = spec["views"][spec["view_index"][best]]
        spec["object_id"] = int(spec["view_object"][best])
    else:
        spec["goal_view"] = spec["views"][0] if spec["views"] is not None else None
    if spec["goal_view"] is not None:
        poses[-1, 2] = spec["goal_view"][2]   # finish facing the object
    success = goal_xy[None] if goal_type == "point" else spec["success_xy"]   # (K, 2) world
    cells = [maps.cell_of(p) for p in success]
    success_geo = np.array([back[rc] if rc is not None else np.inf for rc in cells])  # (K,) m
    ids = spec["view_object"] if goal_type == "object" else np.full(len(success), spec["object_id"])
    ep = Episode(episode_id, maps.scene_name, maps.level, goal_type, poses[0], goal_xy, success,
                 geodesic, expert_len, spec["goal_view"], spec["object_id"],
                 spec["category"], spec["seen"], split, cfg.margin, len(poses),
                 cfg.success_distance, ids, success_geo)
    return ep, poses


def draw_goal(maps: LevelMaps, goal_type: str, rng: np.random.Generator, split: str = "train") -> tuple[dict, list]:
    """A goal of `goal_type` drawn as `sample_episode` draws one: (its spec, the planning-grid cells (row, col)
    of its success positions, [] when none is on the grid). Raises EpisodeError when the level has none."""
    spec = _sample_goal(maps, goal_type, rng, split)
    return spec, [rc for rc in (maps.cell_of(p) for p in spec["success_xy"]) if rc is not None]


def _sample_goal(maps: LevelMaps, goal_type: str, rng, split: str) -> dict:
    """A goal of the asked type: its success positions (K, 2) and, for object goals, the viewpoints."""
    none = {"category": "", "object_id": -1, "seen": None, "views": None}
    if goal_type == "point":
        xy = maps.navmap.sample_free(rng, 1)[0]
        rc = maps.cell_of(xy)
        xy = maps.plan_frame.index_to_world(np.array(rc)) if rc is not None else xy
        return {**none, "success_xy": xy[None]}
    goals = [g for g in maps.goals.goals if split != "train" or g.object.category not in UNSEEN_CATEGORIES]
    if not goals:
        raise EpisodeError(f"level {maps.level} of {maps.scene_name} has no object goals for the {split} split")
    if goal_type == "image":   # one instance, one of its viewpoints
        g = goals[rng.integers(len(goals))]
        v = g.viewpoints[rng.integers(len(g.viewpoints))]
        return {"category": g.object.category, "object_id": int(g.object.id),
                "seen": g.object.category not in UNSEEN_CATEGORIES, "views": v[None], "success_xy": v[None, :2]}
    # object: a category; every viewpoint of every instance counts
    cats = sorted({g.object.category for g in goals})
    cat = cats[rng.integers(len(cats))]
    inst = [g for g in goals if g.object.category == cat]
    views = np.concatenate([g.viewpoints for g in inst])
    owner = np.concatenate([[g.object.id] * len(g.viewpoints) for g in inst])
    return {"category": cat, "object_id": -1, "seen": cat not in UNSEEN_CATEGORIES, "views": views,
            "success_xy": views[:, :2], "view_index": np.arange(len(views)), "view_object": owner}


# ----------------------------------------------------------------------------- 3-4. the expert


def expert_poses(maps: LevelMaps, start_xy, goal_xy) -> tuple[np.ndarray, float, float]:
    """The expert's trajectory from start to goal (world, metres).

    Returns (poses (N, 3) world [x, y, yaw] every `waypoint_spacing` metres,
    yaw = heading towards the next waypoint; expert path length in metres;
    plain shortest-path length in metres, the geodesic distance for SPL).
    Raises PlanningError when the goal cannot be reached.
    """
    cfg = maps.config
    plain = plan_path(maps.plan_free, start_xy, goal_xy, maps.plan_frame)
    if not plain.found:
        raise PlanningError(plain.reason)
    path = plain
    if cfg.margin > 0:
        path = plan_path(maps.plan_free, start_xy, goal_xy, maps.plan_frame, cost=maps.clearance_cost)
    way = resample_path(path.path_xy, cfg.waypoint_spacing)                 # (N, 2) world
    step = np.diff(way, axis=0)                                             # (N-1, 2)
    yaw = np.arctan2(step[:, 1], step[:, 0]) if len(step) else np.zeros(0)
    yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)                      # (N,) last keeps its heading
    return np.column_stack([way, yaw]), float(path.length), float(plain.length)


def episode_rng(seed: int, scene_name: str, level: int, index: int) -> np.random.Generator:
    """The generator of one episode: depends only on (seed, scene, level, index), not on order or sharding."""
    validate.seed("seed", seed)
    return np.random.default_rng([int(seed), zlib.crc32(scene_name.encode()), int(level), int(index)])
