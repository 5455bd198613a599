"""Room types written on a floor plan, and where an object category is usually found (the kit's plan variant).

An architect's floor plan names its rooms ("kitchen", "bedroom"); the plan of Algorithm A1 draws walls only.
A generated apartment knows the type of every room (`scene.json`'s `rooms`: polygon, type, level), so the
kit can hand the planner a plan with its rooms named. A mesh a user brings has no room types: `TypedRooms`
is then None and every view that reads it gets zeros.

- `TypedRooms`: the typed room polygons of one level (world metres), saved as `rooms_<L>.json` beside the
  level's floor plan (`geometry.level.save_level`); `raster(frame)` paints the type index of every pixel.
- `room_prior(counts)`: where a category is found, P(room type | category), from counts of the goal
  objects of training apartments (`count_rooms`); `goal_weights(prior, category)` turns one category's row
  into a weight per room type, 1 for the type it is most often found in.

Frames: polygons (k, 2) world (x, y) metres; rasters (h, w) on a `GridFrame` (rows along -y).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..fileio import atomic_write_json
from .catalogue import ROOM_TYPES
from .grid import GridFrame

NO_ROOM = -1   # raster value outside every typed room


@dataclass(frozen=True)
class TypedRooms:
    """The typed rooms of one level: polygons[i] (k_i, 2) world metres, types[i] one of `ROOM_TYPES`,
    ids[i] the room's id in `scene.json` (the `room` an object goal records)."""

    level: int
    ids: tuple[int, ...]
    types: tuple[str, ...]
    polygons: tuple[np.ndarray, ...]

    def __post_init__(self):
        if not (len(self.ids) == len(self.types) == len(self.polygons)):
            raise SceneError(f"TypedRooms needs as many ids, types and polygons, got {len(self.ids)}, "
                             f"{len(self.types)}, {len(self.polygons)}")
        for t in self.types:
            if t not in ROOM_TYPES:
                raise SceneError(f"room type {t!r} is not one of {ROOM_TYPES}")

    @classmethod
    def from_scene(cls, scene, level: int) -> "TypedRooms | None":
        """The rooms of `scene` (a `Scene`) on `level` that have a known type; None when it has none."""
        keep = [r for r in getattr(scene, "rooms", []) or []
                if int(r.get("level", 0)) == level and r.get("type") in ROOM_TYPES and len(r.get("polygon", [])) >= 3]
        if not keep:
            return None
        return cls(level, tuple(int(r["id"]) for r in keep), tuple(r["type"] for r in keep),
                   tuple(np.asarray(r["polygon"], float).reshape(-1, 2) for r in keep))

    def type_of(self) -> dict[int, str]:
        """{room id: type}."""
        return dict(zip(self.ids, self.types))

    def raster(self, frame: GridFrame) -> np.ndarray:
        """(h, w) int8 on `frame`: the `ROOM_TYPES` index of the room each pixel centre lies in, `NO_ROOM`
        elsewhere (walls between rooms belong to whichever polygon covers them; the plan draws the walls)."""
        import cv2

        out = np.full(frame.shape, NO_ROOM, np.int8)
        for t, poly in zip(self.types, self.polygons):
            rc = frame.world_to_pixel(poly) - 0.5                         # continuous (row, col) of pixel centres
            pts = np.round(rc[:, ::-1] * 16).astype(np.int32)             # cv2 wants (x=col, y=row), 1/16 px
            cv2.fillPoly(out, [pts.reshape(-1, 1, 2)], ROOM_TYPES.index(t), lineType=cv2.LINE_8, shift=4)
        return out

    def save(self, path) -> None:
        """Write `rooms_<L>.json`: level and one record (id, type, polygon) per room."""
        atomic_write_json(path, {"level": self.level, "rooms": [
            {"id": i, "type": t, "polygon": np.round(p, 4).tolist()}
            for i, t, p in zip(self.ids, self.types, self.polygons)]})

    @classmethod
    def load(cls, path) -> "TypedRooms":
        """Read a file `save` wrote; a SceneError naming the file when it is not one."""
        import json

        try:
            doc = json.loads(Path(path).read_text())
            rooms = doc["rooms"]
            return cls(int(doc["level"]), tuple(int(r["id"]) for r in rooms), tuple(r["type"] for r in rooms),
                       tuple(np.asarray(r["polygon"], float).reshape(-1, 2) for r in rooms))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise SceneError(f"{path} is not a typed-rooms file (level and rooms with id, type, polygon): {e}") from e


def count_rooms(goals: list[dict], rooms: TypedRooms) -> dict[str, dict[str, int]]:
    """{category: {room type: how many of the goal objects `goals` (the `kept` records of objects_<L>.json,
    each with category and room id) lie in a room of that type}}; objects of untyped rooms are left out."""
    types, out = rooms.type_of(), {}
    for g in goals:
        t = types.get(int(g.get("room", -1)))
        if t is not None:
            row = out.setdefault(g["category"], {})
            row[t] = row.get(t, 0) + 1
    return out


def add_counts(total: dict, more: dict) -> dict:
    """`total` with the counts of `more` added (both as `count_rooms` returns them); `total` is changed."""
    for cat, row in more.items():
        dst = total.setdefault(cat, {})
        for t, n in row.items():
            dst[t] = dst.get(t, 0) + int(n)
    return total


def room_prior(counts: dict[str, dict[str, int]]) -> dict[str, dict[str, float]]:
    """P(room type | category): each category's counts divided by its total, rounded to 4 decimals."""
    out = {}
    for cat, row in sorted(counts.items()):
        n = sum(row.values())
        if n > 0:
            out[cat] = {t: round(v / n, 4) for t, v in sorted(row.items()) if v > 0}
    return out


def goal_weights(prior: dict[str, dict[str, float]], category: str | None) -> np.ndarray:
    """(len(ROOM_TYPES),) float32: the prior of `category` per room type divided by its largest (1 for the
    type it is most often found in); zeros for no category or one the prior has never seen."""
    w = np.zeros(len(ROOM_TYPES), np.float32)
    row = prior.get(category or "", {})
    for t, p in row.items():
        if t in ROOM_TYPES:
            w[ROOM_TYPES.index(t)] = p
    return w / w.max() if w.max() > 0 else w
