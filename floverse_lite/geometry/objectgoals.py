"""Object goals: which annotated objects an agent can be sent to, and where it sees them from
(paper §3.2, supp. C).

The paper removes "objects whose centers lie within navigable regions" and
objects "in overly confined or cluttered regions, where their placement
prevents feasible observation viewpoints". The kit makes both tests exact on a
`floverse_lite.geometry.navmap.NavMap`:

- an object is kept when its centre is **not** navigable and it has at least
  one **viewpoint**: a navigable position within the success distance (1 m,
  §6) of the object's footprint, with a clear line of sight on the map;
- line of sight: the straight segment from the viewpoint towards the object's
  centre, up to where it enters the footprint (grown by `own_margin`), crosses
  no occupied pixel of the un-eroded occupancy (`NavMap.occupied`);
- structural parts of real meshes (walls, floors, doors, windows, carpets: by
  the head noun of the category name, e.g. "HouseWallB" -> "wall") and objects
  of other levels are dropped first.

Note the line-of-sight test is 2-D: an object standing *on* another (a tablet
on a table) is hidden by its support's footprint and dropped for "no viewpoint".

Frames: world (x, y) in metres, yaw in radians counter-clockwise from +x.
Viewpoints are (K, 3) arrays of [x, y, yaw], the yaw facing the object's centre.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .. import validate
from .navmap import NavMap
from .sceneio import SceneObject

REASONS = ("structural", "other level", "centre navigable", "no viewpoint")


@dataclass(frozen=True)
class ObjectGoalConfig:
    """How object goals are filtered and their viewpoints found."""

    success_distance: float = 1.0     # m, viewpoint to footprint (the success distance d, §6)
    viewpoint_spacing: float = 0.1    # m, lattice step of the candidate viewpoints
    max_viewpoints: int = 16          # per object; a seeded subsample when more are found
    own_margin: float = 0.03          # m around the footprint whose occupied pixels are the object's own
    sight_step: float = 0.25          # pixels between line-of-sight samples along the segment
    structural: tuple[str, ...] = ("wall", "floor", "ceiling", "door", "window", "carpet", "rug")

    def __post_init__(self):
        validate.finite("success_distance", self.success_distance, above=0.0)
        validate.finite("viewpoint_spacing", self.viewpoint_spacing, above=0.0)
        validate.positive_int("max_viewpoints", self.max_viewpoints)
        validate.finite("own_margin", self.own_margin, minimum=0.0)
        validate.finite("sight_step", self.sight_step, above=0.0, maximum=1.0)

    @staticmethod
    def paper() -> "ObjectGoalConfig":
        """The paper's category table keeps windows, carpets and rugs (supp. C); walls, floors,
        ceilings and doors are not goal categories there."""
        return ObjectGoalConfig(structural=("wall", "floor", "ceiling", "door"))


@dataclass
class ObjectGoal:
    """A kept object and where it is seen from.

    viewpoints: (K, 3) float64, world [x, y, yaw]: metres, and radians facing the object's centre.
    """

    object: SceneObject
    viewpoints: np.ndarray

    def to_json(self) -> dict:
        """The object's JSON (`SceneObject.to_json`) plus "viewpoints": [[x, y, yaw], ...], world m and rad."""
        return {**self.object.to_json(),
                "viewpoints": [[round(float(v), 4) for v in vp] for vp in self.viewpoints]}

    @staticmethod
    def from_json(d: dict) -> "ObjectGoal":
        """The goal written by `to_json`."""
        return ObjectGoal(SceneObject.from_json(d), np.asarray(d["viewpoints"], float).reshape(-1, 3))


@dataclass
class ObjectGoalSet:
    """The outcome of `object_goals`: kept goals and the ids dropped, per reason (see REASONS)."""

    goals: list[ObjectGoal]
    dropped: dict[str, list[int]] = field(default_factory=lambda: {r: [] for r in REASONS})
    level: int = 0

    def counts(self) -> dict[str, int]:
        """{"kept": n, reason: n dropped, ...} for every reason in REASONS."""
        return {"kept": len(self.goals), **{r: len(self.dropped.get(r, [])) for r in REASONS}}

    def to_json(self) -> list[dict]:
        """JSON-able list of dicts: id, category, room, center, size, yaw, level, viewpoints."""
        return [g.to_json() for g in self.goals]


def object_goals(objects, navmap: NavMap, config: ObjectGoalConfig | None = None,
                 seed: int = 0) -> ObjectGoalSet:
    """Filter objects into goals with viewpoints on `navmap` (§3.2, supp. C).

    objects: a Scene (its `.objects`) or an iterable of `SceneObject`.
    seed: the viewpoint subsample of each object is drawn from
        `numpy.random.default_rng((seed, object.id))`, so it does not depend on the other objects.
    """
    seed = validate.seed("seed", seed)
    cfg = config or ObjectGoalConfig()
    objs = list(getattr(objects, "objects", objects))
    out = ObjectGoalSet([], {r: [] for r in REASONS}, navmap.level)
    for obj in objs:
        if category_head(obj.category) in cfg.structural:
            reason = "structural"
        elif obj.level != navmap.level:
            reason = "other level"
        elif navmap.is_free(np.asarray(obj.center[:2], float)):
            reason = "centre navigable"
        else:
            vps = find_viewpoints(obj, navmap, cfg, np.random.default_rng((seed, int(obj.id))))
            if len(vps):
                out.goals.append(ObjectGoal(obj, vps))
                continue
            reason = "no viewpoint"
        out.dropped[reason].append(int(obj.id))
    return out


def find_viewpoints(obj: SceneObject, navmap: NavMap, config: ObjectGoalConfig,
                    rng: np.random.Generator) -> np.ndarray:
    """(K, 3) world [x, y, yaw] viewpoints of `obj`: navigable lattice points within the success
    distance of its footprint that see it; at most `config.max_viewpoints`, subsampled with `rng`."""
    cand = _candidates(obj, navmap, config)                              # (N, 2) world xy
    if len(cand):
        cand = cand[_distance_to_box(obj, cand) <= config.success_distance]
    if len(cand):
        cand = cand[_line_of_sight(obj, cand, navmap, config)]
    if len(cand) > config.max_viewpoints:
        cand = cand[np.sort(rng.choice(len(cand), config.max_viewpoints, replace=False))]
    d = np.asarray(obj.center[:2], float) - cand                         # (K, 2) towards the centre
    return np.column_stack([cand, np.arctan2(d[:, 1], d[:, 0])]).reshape(-1, 3)


def category_head(category: str) -> str:
    """The head noun of a category name, lower case: "HouseWallB" -> "wall", "kitchen_cabinet" ->
    "cabinet", "floor-standing_lamp" -> "lamp" (single letters and digits, variant tags, are skipped)."""
    words = [w.lower() for w in re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])", category) if len(w) > 1]
    return words[-1] if words else category.lower()


# ----------------------------------------------------------------------------- helpers


def _candidates(obj: SceneObject, navmap: NavMap, config: ObjectGoalConfig) -> np.ndarray:
    """(N, 2) world centres of navigable pixels on a fixed lattice near the object's footprint.

    The lattice is the raster's own pixel grid every `viewpoint_spacing`, so it is the same
    whatever window is searched.
    """
    fr = navmap.frame
    step = max(1, int(round(config.viewpoint_spacing / fr.resolution)))
    fp = obj.footprint()                                                 # (4, 2) world
    reach = config.success_distance + fr.resolution
    rc = fr.world_to_index(np.array([[fp[:, 0].min() - reach, fp[:, 1].max() + reach],
                                     [fp[:, 0].max() + reach, fp[:, 1].min() - reach]]))
    r0, c0 = np.maximum(rc[0], 0)
    r1, c1 = np.minimum(rc[1], np.array(fr.shape) - 1)
    rows = np.arange(-(-r0 // step) * step, r1 + 1, step)
    cols = np.arange(-(-c0 // step) * step, c1 + 1, step)
    if len(rows) == 0 or len(cols) == 0:
        return np.zeros((0, 2))
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    ok = navmap.free[rr, cc]
    return fr.index_to_world(np.stack([rr[ok], cc[ok]], 1))


def _to_local(obj: SceneObject, xy: np.ndarray) -> np.ndarray:
    """(..., 2) world xy -> the object's box frame (origin at its centre, axes along its sides)."""
    c, s = np.cos(obj.yaw), np.sin(obj.yaw)
    d = xy - np.asarray(obj.center[:2], float)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)


def _distance_to_box(obj: SceneObject, xy: np.ndarray) -> np.ndarray:
    """(N,) metres from world points (N, 2) to the object's footprint rectangle (0 inside)."""
    loc = np.abs(_to_local(obj, xy))
    out = np.maximum(loc - np.asarray(obj.size[:2], float) / 2, 0)
    return np.hypot(out[:, 0], out[:, 1])


def _line_of_sight(obj: SceneObject, xy: np.ndarray, navmap: NavMap, config: ObjectGoalConfig) -> np.ndarray:
    """(N,) bool: the segment from each world point (N, 2) to the object's centre crosses no occupied
    pixel before it enters the footprint grown by `own_margin` (at least 2 px, so the
    object's own outline pixels never block)."""
    fr = navmap.frame
    margin = max(config.own_margin, 2.0 * fr.resolution)
    half = np.asarray(obj.size[:2], float) / 2 + margin                  # (2,) grown box half-sizes
    p = _to_local(obj, xy)                                               # (N, 2) start, box frame
    d = -p                                                               # to the centre (local origin)
    # entry parameter into the box |x| <= half (Liang-Barsky; the end t = 1 is inside)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_axis = np.where(np.abs(p) > half, (np.abs(p) - half) / np.abs(d), 0.0)
    t_in = np.clip(np.nan_to_num(t_axis.max(1)), 0.0, 1.0)               # (N,)
    centre = np.asarray(obj.center[:2], float)
    seg = (centre - xy) * t_in[:, None]                                  # (N, 2) world, up to entry
    n = np.ceil(np.linalg.norm(seg, axis=1) / (fr.resolution * config.sight_step)).astype(np.int64) + 1
    idx = np.repeat(np.arange(len(xy)), n)                               # (S,) owning viewpoint
    k = np.arange(len(idx)) - np.repeat(np.cumsum(n) - n, n)
    t = k / np.maximum(n - 1, 1)[idx]
    pts = xy[idx] + t[:, None] * seg[idx]                                # (S, 2) world samples
    rc = fr.world_to_index(pts)
    inside = fr.contains(rc)
    hit = np.zeros(len(idx), bool)
    hit[inside] = navmap.occupied[rc[inside, 0], rc[inside, 1]]
    return np.bincount(idx[hit], minlength=len(xy)) == 0               # (N,) no sample hit
