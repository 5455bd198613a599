"""The episode record: where an agent starts, what its goal is, and how success is judged (§3.3, §4).

An `Episode` is plain data (JSON-able): the simulator's environment runs one,
the data layer makes them with an A* expert and stores them in
`episodes.jsonl`. World frame throughout: metres, yaw in radians
counter-clockwise from +x.

Goal types (§4):
- "point":  the goal is a world position `goal` (x, y);
- "object": the goal is a category; success is being within the success
  distance of *any* instance's viewpoint (`success_xy` holds them all);
- "image":  the goal is an image rendered at the viewpoint `goal_view`
  facing the object; success is being within the success distance of it.

Object and image episodes carry every modality (point, category and image),
as the paper's "IO episodes" do (supp. D).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import TYPE_CHECKING

import numpy as np

from .. import validate
from ..errors import EpisodeError
from ..geometry.pathlength import spl_reference

if TYPE_CHECKING:
    from ..geometry.floorplan import FloorPlan
    from ..geometry.typedrooms import TypedRooms

GOAL_TYPES = ("point", "object", "image")


@dataclass
class Task:
    """What an agent is given at the start of an episode (CONTRACT): every agent's one type, classical or
    learned (`evaluation.agent`), numpy only, so that the classical agents need no torch."""

    goal_type: str                      # "point" | "object" | "image"
    floor_plan: FloorPlan               # the level's floor plan
    goal_xy: np.ndarray | None = None   # (2,) world m; always for point goals; object/image only if "goal position given"
    category: str | None = None         # object goals
    goal_image: np.ndarray | None = None  # (H, W, 3) uint8, image goals
    rooms: "TypedRooms | None" = None   # the plan's typed rooms (world frame), where the scene has them and the
                                        # plan is the level's own (`geometry.typedrooms`); None otherwise

    def __post_init__(self):
        validate.check_choice("goal_type", self.goal_type, GOAL_TYPES)
        if self.floor_plan is None:
            raise ValueError("a Task needs the level's floor_plan (a geometry.floorplan.FloorPlan), not None")
        if self.goal_xy is not None:
            xy = np.asarray(self.goal_xy, float)
            if xy.size != 2 or not np.isfinite(xy).all():
                raise ValueError(f"goal_xy must be a finite world (x, y) in metres, not {self.goal_xy!r}")
            self.goal_xy = xy.reshape(2)
        if self.goal_type == "point" and self.goal_xy is None:
            raise ValueError("a point-goal Task needs goal_xy, the goal's world (x, y) in metres")
        if self.goal_type == "object" and not self.category:
            raise ValueError("an object-goal Task needs a category (e.g. 'sofa')")
        if self.goal_type == "image":
            shape = getattr(self.goal_image, "shape", None)
            if shape is None or len(shape) != 3 or shape[-1] != 3:
                raise ValueError(f"an image-goal Task needs goal_image, an (H, W, 3) RGB image, not "
                                 f"{'None' if self.goal_image is None else f'an array of shape {shape}'}")


@dataclass
class Episode:
    """One navigation episode in one level of one scene.

    start: (3,) world [x, y, yaw]. goal: (2,) world [x, y], the expert's end point.
    goal_view: (3,) world [x, y, yaw] the goal image is rendered from (object/image episodes).
    success_xy: (K, 2) world positions; success = within `success_distance` of any of them.
    success_ids: (K,) object id each success position belongs to (-1 for a point goal).
    success_geodesic: (K,) metres, plain shortest path from the start to each success
        position (inf where unreachable).
    geodesic_distance: metres, the plain shortest path (no clearance margin) from the start
        to the nearest success position (on A*'s 8-connected grid). SPL's l is not this but
        the path to within `success_distance` of a success position (`spl_reference`).
    expert_length: metres, length of the expert path (with the clearance margin).
    """

    episode_id: str
    scene: str
    level: int
    goal_type: str
    start: np.ndarray
    goal: np.ndarray
    success_xy: np.ndarray
    geodesic_distance: float
    expert_length: float = float("nan")
    goal_view: np.ndarray | None = None
    object_id: int = -1
    category: str = ""
    category_seen: bool | None = None
    split: str = "train"
    margin: float = 0.0
    n_waypoints: int = 0
    success_distance: float = 1.0
    success_ids: np.ndarray | None = None
    success_geodesic: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.goal_type not in GOAL_TYPES:
            raise EpisodeError(f"episode {self.episode_id}: goal_type must be one of "
                               f"{', '.join(map(repr, GOAL_TYPES))}, not {self.goal_type!r}"
                               f"{validate.did_you_mean(self.goal_type, GOAL_TYPES)}")
        self.start = np.asarray(self.start, float).reshape(3)
        self.goal = np.asarray(self.goal, float).reshape(2)
        self.success_xy = np.asarray(self.success_xy, float).reshape(-1, 2)
        k = len(self.success_xy)
        self.success_ids = (np.full(k, self.object_id, np.int64) if self.success_ids is None
                            else np.asarray(self.success_ids, np.int64).reshape(k))
        self.success_geodesic = (np.full(k, self.geodesic_distance) if self.success_geodesic is None else
                                 np.array([np.inf if v is None else v for v in np.ravel(self.success_geodesic)],
                                          float).reshape(k))
        if self.goal_view is not None:
            self.goal_view = np.asarray(self.goal_view, float).reshape(3)
        if self.goal_type != "point" and (self.goal_view is None or not self.category):
            raise EpisodeError(f"episode {self.episode_id}: a {self.goal_type} goal needs goal_view and category")

    def distance_to_goal(self, xy) -> float:
        """Euclidean distance (m) from world (x, y) to the nearest success position."""
        return float(np.min(np.linalg.norm(self.success_xy - np.asarray(xy, float)[None, :2], axis=1)))

    def is_success(self, xy) -> bool:
        """Within the success distance of a success position (§4: d = 1 m)."""
        return self.distance_to_goal(xy) <= self.success_distance

    def spl_reference(self, free: np.ndarray, frame, graph=None) -> float:
        """The `l` of SPL (§6), metres: the shortest path from the start to the success region, every free
        cell of the planning grid within `success_distance` of a success position (for object goals: of
        any instance), as `geometry.pathlength.spl_reference` measures it (the evaluator's l, see
        `evaluation.metrics`). It costs one Dijkstra on the grid: callers keep it per episode.

        free: (h, w) bool planning grid on `frame` (GridFrame), the 5 cm grid the geodesic is measured
        on; graph: its `reference_graph` when built already. Where the grid finds no way into the
        region (a success cell cut off by the 5 cm downsampling), `geodesic_distance`.
        """
        ref = spl_reference(free, frame, self.start[:2], self.success_xy, self.success_distance, graph)
        return ref if math.isfinite(ref) else float(self.geodesic_distance)

    def to_json(self) -> dict:
        """A JSON-able dict of every field (one line of episodes.jsonl); positions rounded to 0.1 mm."""
        r = lambda a: [round(float(v), 4) for v in a]  # noqa: E731 - millimetre-level rounding for files
        d = {"episode_id": self.episode_id, "scene": self.scene, "level": int(self.level),
             "goal_type": self.goal_type, "start": r(self.start), "goal": r(self.goal),
             "success_xy": [r(p) for p in self.success_xy],
             "geodesic_distance": round(float(self.geodesic_distance), 4),
             "expert_length": round(float(self.expert_length), 4),
             "goal_view": None if self.goal_view is None else r(self.goal_view),
             "object_id": int(self.object_id), "category": self.category, "category_seen": self.category_seen,
             "split": self.split, "margin": float(self.margin), "n_waypoints": int(self.n_waypoints),
             "success_distance": float(self.success_distance),
             "success_ids": [int(v) for v in self.success_ids],
             "success_geodesic": [round(float(v), 4) if np.isfinite(v) else None for v in self.success_geodesic]}
        if self.extra:
            d["extra"] = self.extra
        return d

    @staticmethod
    def from_json(d: dict) -> "Episode":
        """The episode written by `to_json`; EpisodeError names a missing or malformed field."""
        try:
            return Episode(d["episode_id"], d["scene"], int(d["level"]), d["goal_type"], d["start"], d["goal"],
                           d["success_xy"], float(d["geodesic_distance"]), float(d.get("expert_length", "nan")),
                           d.get("goal_view"), int(d.get("object_id", -1)), d.get("category", ""),
                           d.get("category_seen"), d.get("split", "train"), float(d.get("margin", 0.0)),
                           int(d.get("n_waypoints", 0)), float(d.get("success_distance", 1.0)),
                           d.get("success_ids"), d.get("success_geodesic"), d.get("extra", {}))
        except (KeyError, TypeError, ValueError) as e:
            raise EpisodeError(f"episode record {d.get('episode_id', '?')!r} is incomplete or malformed ({e})") from e
