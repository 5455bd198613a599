"""Procedural furnished apartments, deterministic from a seed.

The paper's scenes (HM3D, Gibson) are licensed, so the kit makes its own. An
apartment is built in the order an architect would sketch it:

1. a footprint of 50-150 m^2, a rectangle or an L-shape (two rectangles);
2. rooms by recursive splitting of the footprint (optionally a corridor strip
   first), typed by size: the largest is the living room, the smallest are
   bathrooms;
3. doors on shared walls along a random spanning tree of the room adjacency
   graph (plus a few extra), so every room is reachable;
4. walls (exterior thicker than interior) with the door openings cut out and a
   lintel above each opening, a floor slab and a ceiling slab;
5. furniture from `floverse_lite.catalogue`, by room type, against walls, in
   corners or in the middle, never overlapping, never in front of a door, and
   never cutting a room off (checked on a free-space raster after each item).

Everything is in the world frame: metres, Z up, level 0's floor at z = 0.
`generate_apartment(seed)` returns a `floverse_lite.sceneio.Scene`;
`save_scene` writes it as a scene folder.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from .catalogue import (CATALOGUE, CEILING_COLOR, FLOOR_COLOR, ROOM_CONTENTS, WALL_COLOR,
                        category_color)
from .sceneio import Part, Scene, SceneObject

EPS = 1e-6


@dataclass(frozen=True)
class ApartmentConfig:
    """Parameters of the apartment generator (metres, m^2, probabilities)."""

    area: tuple[float, float] = (50.0, 150.0)            # footprint area range, m^2
    l_shape_prob: float = 0.4                            # chance of an L-shaped footprint
    rooms: tuple[int, int] = (4, 9)                      # number of rooms (corridor included)
    m2_per_room: float = 16.0                            # rooms ~ area / this, clipped to `rooms`
    min_room_side: float = 2.0                           # shortest side a room may have, m
    corridor_prob: float = 0.5                           # chance of a corridor when the area allows
    corridor_width: tuple[float, float] = (1.2, 1.5)     # m
    exterior_wall: tuple[float, float] = (0.18, 0.25)    # exterior wall thickness, m
    interior_wall: tuple[float, float] = (0.10, 0.15)    # interior wall thickness, m
    wall_height: tuple[float, float] = (2.5, 2.8)        # floor to ceiling, m
    door_width: tuple[float, float] = (0.8, 1.0)         # door opening width, m
    lintel_height: tuple[float, float] = (2.0, 2.1)      # underside of the lintel above a door, m
    extra_door_prob: float = 0.25                        # chance of a door on a non-tree adjacency
    slab: float = 0.15                                   # floor / ceiling slab thickness, m
    storeys: int = 1                                     # 1 or 2 levels
    door_clear_depth: float = 0.9                        # kept free in front of a door, each side, m
    furniture_gap: float = 0.05                          # least gap between furniture footprints, m
    agent_radius: float = 0.18                           # rooms must stay reachable for this radius, m
    check_resolution: float = 0.05                       # raster of the reachability check, m/px


def generate_apartment(seed: int, config: ApartmentConfig | None = None, name: str | None = None) -> Scene:
    """A furnished apartment, identical for identical (seed, config).

    Returns a Scene in the world frame (metres, Z up) with `levels`, `rooms`,
    `doors`, `walls`, `objects` and one mesh part per wall, lintel, slab and
    piece of furniture (see `floverse_lite.sceneio` for the fields).
    """
    cfg = config or ApartmentConfig()
    if cfg.storeys not in (1, 2):
        raise ValueError(f"storeys must be 1 or 2, not {cfg.storeys}")
    rng = np.random.default_rng(seed)
    footprint = _footprint(rng, cfg)
    b = _Builder(cfg, rng)
    z = 0.0
    b.slab_part(footprint, z - cfg.slab, z, "floor", "L0_floor")
    for level in range(cfg.storeys):
        height = float(rng.uniform(*cfg.wall_height))
        b.levels.append(z)
        rooms = _split_rooms(footprint, rng, cfg)
        room_ids = b.add_rooms(rooms, level)
        doors = b.add_doors(room_ids, level)
        b.add_walls(room_ids, doors, level, z, height)
        for rid in room_ids:
            b.furnish(rid, level, z)
        z += height
        kind = "ceiling" if level == cfg.storeys - 1 else "floor"
        b.slab_part(footprint, z, z + cfg.slab, kind, f"L{level}_ceiling")
        z += cfg.slab
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in footprint)
    meta = {"generator": "floverse_lite.scenes.generate_apartment", "seed": int(seed),
            "config": asdict(cfg), "footprint": [list(map(float, r)) for r in footprint],
            "area_m2": round(float(area), 3), "shape": "L" if len(footprint) == 2 else "rectangle",
            "exterior_wall": b.t_ext, "interior_wall": b.t_int}
    name = name or f"apartment_{seed:04d}" + ("_2storey" if cfg.storeys == 2 else "")
    return Scene(name, b.parts, b.levels, b.rooms, b.doors, b.walls, b.objects, meta)


# ----------------------------------------------------------------------------- 1. footprint


def _footprint(rng, cfg) -> list[tuple[float, float, float, float]]:
    """One or two axis-aligned rectangles (x0, y0, x1, y1), metres, whose union is the footprint."""
    area = rng.uniform(*cfg.area)
    aspect = rng.uniform(1.0, 1.7)
    if rng.random() >= cfg.l_shape_prob:
        w = np.sqrt(area * aspect)
        return [_snap((0.0, 0.0, w, area / w))]
    fx, fy = rng.uniform(0.3, 0.5, size=2)        # share of the bounding box cut from one corner
    box = area / (1 - fx * fy)
    w = np.sqrt(box * aspect)
    h = box / w
    cut_w, cut_h = fx * w, fy * h
    # the main arm spans the whole width; the second arm stands on it, leaving the cut corner empty
    main = (0.0, 0.0, w, h - cut_h)
    arm = (0.0, h - cut_h, w - cut_w, h) if rng.random() < 0.5 else (cut_w, h - cut_h, w, h)
    return [_snap(main), _snap(arm)]


def _snap(r, q=0.01):
    """Round a rectangle to centimetres so that shared edges compare equal."""
    return tuple(float(round(v / q) * q) for v in r)


# ----------------------------------------------------------------------------- 2. rooms


def _split_rooms(footprint, rng, cfg) -> list[dict]:
    """Split the footprint into typed rectangular rooms: [{"rect": (x0, y0, x1, y1), "type": str}]."""
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in footprint)
    n = int(np.clip(round(area / cfg.m2_per_room) + rng.integers(-1, 2), *cfg.rooms))
    cells = [{"rect": r, "corridor": False} for r in footprint]
    big = max(cells, key=lambda c: _area(c["rect"]))
    r = big["rect"]
    long_side = max(r[2] - r[0], r[3] - r[1])
    if n >= 6 and long_side > 7.0 and rng.random() < cfg.corridor_prob:
        cells.remove(big)
        cells += _corridor_split(r, rng, cfg)
    n_bath = 2 if n >= 8 else 1
    while len(cells) < n - n_bath and _split_largest(cells, rng, cfg):
        pass
    for _ in range(n_bath):   # a small bathroom off a narrow room, else one more split
        if not _carve_bathroom(cells, rng, cfg):
            _split_largest(cells, rng, cfg)
    _assign_types(cells, rng)
    return cells


def _split_largest(cells, rng, cfg) -> bool:
    """Split the largest splittable room in two; False if none can be split."""
    splittable = [c for c in cells if not c["corridor"] and not c.get("bath") and _can_split(c["rect"], cfg)]
    if not splittable:
        return False
    c = max(splittable, key=lambda c: _area(c["rect"]))
    cells.remove(c)
    cells += [{"rect": s, "corridor": False} for s in _split(c["rect"], rng, cfg)]
    return True


def _carve_bathroom(cells, rng, cfg) -> bool:
    """Cut a small bathroom (2.0-2.6 m deep) off the end of a narrow room; False if none allows it."""
    fits = []
    for c in cells:
        x0, y0, x1, y1 = c["rect"]
        short, long_ = sorted((x1 - x0, y1 - y0))
        if not c["corridor"] and not c.get("bath") and short <= 3.6 and long_ >= 2.6 + cfg.min_room_side:
            fits.append(c)
    if not fits:
        return False
    c = min(fits, key=lambda c: min(c["rect"][2] - c["rect"][0], c["rect"][3] - c["rect"][1]))
    x0, y0, x1, y1 = c["rect"]
    depth = float(round(rng.uniform(2.0, 2.6), 2))
    at_start = rng.random() < 0.5
    if x1 - x0 >= y1 - y0:
        cut = x0 + depth if at_start else x1 - depth
        bath, rest = ((x0, y0, cut, y1), (cut, y0, x1, y1)) if at_start else ((cut, y0, x1, y1), (x0, y0, cut, y1))
    else:
        cut = y0 + depth if at_start else y1 - depth
        bath, rest = ((x0, y0, x1, cut), (x0, cut, x1, y1)) if at_start else ((x0, cut, x1, y1), (x0, y0, x1, cut))
    cells.remove(c)
    cells += [{"rect": _snap(rest), "corridor": False}, {"rect": _snap(bath), "corridor": False, "bath": True}]
    return True


def _corridor_split(r, rng, cfg):
    """Cut a corridor strip along the long axis of rectangle r: [side, corridor, side]."""
    x0, y0, x1, y1 = r
    w = float(round(rng.uniform(*cfg.corridor_width), 2))
    if x1 - x0 >= y1 - y0:  # corridor runs along x
        c = float(round(rng.uniform(y0 + 0.4 * (y1 - y0), y0 + 0.6 * (y1 - y0)), 2))
        parts = [(x0, y0, x1, c - w / 2), (x0, c - w / 2, x1, c + w / 2), (x0, c + w / 2, x1, y1)]
    else:
        c = float(round(rng.uniform(x0 + 0.4 * (x1 - x0), x0 + 0.6 * (x1 - x0)), 2))
        parts = [(x0, y0, c - w / 2, y1), (c - w / 2, y0, c + w / 2, y1), (c + w / 2, y0, x1, y1)]
    parts = [_snap(p) for p in parts]
    return [{"rect": parts[0], "corridor": False}, {"rect": parts[1], "corridor": True},
            {"rect": parts[2], "corridor": False}]


def _can_split(r, cfg) -> bool:
    return max(r[2] - r[0], r[3] - r[1]) >= 2 * cfg.min_room_side


def _split(r, rng, cfg):
    """Split rectangle r across its longer side at 35-65 %, both halves at least min_room_side."""
    x0, y0, x1, y1 = r
    along_x = (x1 - x0) >= (y1 - y0)
    lo, hi = (x0, x1) if along_x else (y0, y1)
    a = max(lo + cfg.min_room_side, lo + 0.35 * (hi - lo))
    b = min(hi - cfg.min_room_side, lo + 0.65 * (hi - lo))
    cut = float(round(rng.uniform(a, b), 2)) if b > a else float(round((lo + hi) / 2, 2))
    if along_x:
        return [_snap((x0, y0, cut, y1)), _snap((cut, y0, x1, y1))]
    return [_snap((x0, y0, x1, cut)), _snap((x0, cut, x1, y1))]


def _area(r) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _assign_types(cells, rng) -> None:
    """Type rooms by size: living room largest, bathrooms smallest, the rest by a fixed menu."""
    for c in cells:
        if c["corridor"]:
            c["type"] = "corridor"
        elif c.get("bath"):
            c["type"] = "bathroom"
    rooms = sorted((c for c in cells if "type" not in c), key=lambda c: -_area(c["rect"]))
    n_bath = 2 if len(cells) >= 8 else 1
    while sum(c.get("type") == "bathroom" for c in cells) < n_bath:   # none carved: the smallest one is it
        rooms[-1]["type"] = "bathroom"
        rooms = rooms[:-1]
    rooms[0]["type"] = "living room"
    middle = rooms[1:]
    menu = ["bedroom", "kitchen", "bedroom", "study", "dining room", "bedroom", "study", "bedroom"][:len(middle)]
    # the kitchen is one of the smaller middle rooms, the first bedroom the largest
    order = list(rng.permutation(len(menu) - 1) + 1) if len(menu) > 1 else []
    types = ["bedroom"] + [menu[i] for i in order]
    if "kitchen" in types and len(middle) > 2:
        types.remove("kitchen")
        types.insert(len(types) - int(rng.integers(0, 2)), "kitchen")
    for c, t in zip(middle, types):
        c["type"] = t


# ----------------------------------------------------------------------------- 3-5. the builder


class _Builder:
    """Accumulates parts and annotations of one apartment."""

    def __init__(self, cfg: ApartmentConfig, rng):
        self.cfg, self.rng = cfg, rng
        self.parts: list[Part] = []
        self.levels: list[float] = []
        self.rooms: list[dict] = []
        self.doors: list[dict] = []
        self.walls: list[dict] = []
        self.objects: list[SceneObject] = []
        self.t_ext = float(round(rng.uniform(*cfg.exterior_wall), 3))
        self.t_int = float(round(rng.uniform(*cfg.interior_wall), 3))
        self._rect = {}        # room id -> rect
        self._occ = {}         # level -> (raster frame, wall-occupancy raster) for the reachability check

    # --- rooms and doors
    def add_rooms(self, cells, level) -> list[int]:
        ids = []
        for c in cells:
            rid = len(self.rooms)
            x0, y0, x1, y1 = c["rect"]
            self.rooms.append({"id": rid, "type": c["type"], "level": level,
                               "polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
                               "area_m2": round(_area(c["rect"]), 3)})
            self._rect[rid] = c["rect"]
            ids.append(rid)
        return ids

    def add_doors(self, room_ids, level) -> list[dict]:
        """Doors along a random spanning tree of the adjacency graph, plus a few extra."""
        cfg, rng = self.cfg, self.rng
        edges = []
        for i, a in enumerate(room_ids):
            for b in room_ids[i + 1:]:
                s = _shared_edge(self._rect[a], self._rect[b])
                if s is not None and s[2] - s[1] >= cfg.door_width[1] + 2 * (self.t_ext + 0.15):
                    # prefer doors from the living room or corridor; bathrooms as leaves
                    ta, tb = self.rooms[a]["type"], self.rooms[b]["type"]
                    w = rng.random() + (0 if {"living room", "corridor"} & {ta, tb} else 1.0)
                    w += 2.0 * (ta == "bathroom") + 2.0 * (tb == "bathroom")
                    edges.append((w, a, b, s))
        edges.sort(key=lambda e: e[0])
        parent = {r: r for r in room_ids}

        def find(r):
            while parent[r] != r:
                r = parent[r]
            return r

        chosen = []
        for w, a, b, s in edges:
            ra, rb = find(a), find(b)
            bath = "bathroom" in (self.rooms[a]["type"], self.rooms[b]["type"])
            if ra != rb:
                parent[ra] = rb
                chosen.append((a, b, s))
            elif not bath and rng.random() < cfg.extra_door_prob:
                chosen.append((a, b, s))
        if len({find(r) for r in room_ids}) != 1:
            raise RuntimeError("room adjacency graph is disconnected; this is a generator bug")
        doors = []
        for a, b, (axis, lo, hi, c) in chosen:
            w = float(round(rng.uniform(*cfg.door_width), 2))
            margin = self.t_ext + 0.1
            centre = float(round(rng.uniform(lo + margin + w / 2, hi - margin - w / 2), 2))
            pos = [centre, c] if axis == "x" else [c, centre]
            d = {"id": len(self.doors), "level": level, "center": pos, "width": w, "axis": axis,
                 "rooms": [a, b], "thickness": self.t_int}
            self.doors.append(d)
            doors.append(d)
        return doors

    # --- walls, lintels, slabs
    def add_walls(self, room_ids, doors, level, z0, height) -> None:
        """Wall boxes on every room edge, door openings cut out, a lintel above each door."""
        lines = {}
        for rid in room_ids:
            x0, y0, x1, y1 = self._rect[rid]
            # (axis the wall runs along, its coordinate across) -> list of (lo, hi, side)
            lines.setdefault(("x", y0), []).append((x0, x1, +1))
            lines.setdefault(("x", y1), []).append((x0, x1, -1))
            lines.setdefault(("y", x0), []).append((y0, y1, +1))
            lines.setdefault(("y", x1), []).append((y0, y1, -1))
        cuts = {}
        for d in doors:
            c = d["center"][1] if d["axis"] == "x" else d["center"][0]
            along = d["center"][0] if d["axis"] == "x" else d["center"][1]
            cuts.setdefault((d["axis"], c), []).append((along - d["width"] / 2, along + d["width"] / 2))
        k = 0
        for (axis, c), spans in sorted(lines.items()):
            for lo, hi, t in _wall_runs(spans, cuts.get((axis, c), []), self.t_ext, self.t_int):
                self._box_part(axis, c, lo, hi, t, z0, z0 + height, "wall", f"L{level}_wall_{k:03d}")
                self.walls.append({"level": level, "polygon": _wall_polygon(axis, c, lo, hi, t)})
                k += 1
        for d in doors:
            c = d["center"][1] if d["axis"] == "x" else d["center"][0]
            along = d["center"][0] if d["axis"] == "x" else d["center"][1]
            lint = float(round(self.rng.uniform(*self.cfg.lintel_height), 2))
            d["lintel"] = lint
            self._box_part(d["axis"], c, along - d["width"] / 2, along + d["width"] / 2, self.t_int,
                           z0 + lint, z0 + height, "lintel", f"L{level}_lintel_{d['id']:03d}")

    def _box_part(self, axis, c, lo, hi, t, z0, z1, kind, name):
        if axis == "x":
            lo3, hi3 = (lo, c - t / 2, z0), (hi, c + t / 2, z1)
        else:
            lo3, hi3 = (c - t / 2, lo, z0), (c + t / 2, hi, z1)
        v, f = box_mesh(lo3, hi3)
        self.parts.append(Part(name, kind, v, f, WALL_COLOR.copy()))

    def slab_part(self, footprint, z0, z1, kind, name) -> None:
        vs, fs, off = [], [], 0
        pad = self.t_ext / 2
        for x0, y0, x1, y1 in footprint:
            v, f = box_mesh((x0 - pad, y0 - pad, z0), (x1 + pad, y1 + pad, z1))
            vs.append(v)
            fs.append(f + off)
            off += len(v)
        color = FLOOR_COLOR if kind == "floor" else CEILING_COLOR
        self.parts.append(Part(name, kind, np.concatenate(vs), np.concatenate(fs), color.copy()))

    # --- furniture
    def furnish(self, rid, level, z0) -> None:
        """Place the room type's furniture; reject items that overlap, block doors or cut the room off."""
        rtype = self.rooms[rid]["type"]
        inner = self._inner_rect(rid)
        keep_out = self._door_zones(rid)
        placed: list[SceneObject] = []
        for cat_name, prob, count in ROOM_CONTENTS[rtype]:
            cat = CATALOGUE[cat_name]
            if cat.placement.split(":")[0] in ("on", "front", "around", "beside"):
                anchor = cat.placement.split(":")[1]
                if not any(o.category == anchor for o in placed):
                    continue  # a tv needs its cabinet, a chair its table
            if self.rng.random() >= prob:
                continue
            n = 1 if count == 1 else int(self.rng.integers(1, count + 1))
            for _ in range(n):
                for cand in self._candidates(cat, inner, placed, z0):
                    obj = SceneObject(len(self.objects), cat.name, cand[0], cand[1], cand[2], rid, level)
                    if self._fits(obj, inner, placed, keep_out) and self._keeps_rooms_connected(obj, level):
                        self._add_object(obj, cat)
                        placed.append(obj)
                        break

    def _inner_rect(self, rid):
        """The room's floor inside its walls (x0, y0, x1, y1): room rect shrunk by half the thickest wall."""
        x0, y0, x1, y1 = self._rect[rid]
        m = self.t_ext / 2 + 0.01
        return (x0 + m, y0 + m, x1 - m, y1 - m)

    def _door_zones(self, rid):
        """Rectangles (x0, y0, x1, y1) in front of each door of room `rid` that furniture must leave free."""
        out, dd = [], self.cfg.door_clear_depth
        for d in self.doors:
            if rid not in d["rooms"]:
                continue
            cx, cy = d["center"]
            h = d["width"] / 2 + 0.15
            if d["axis"] == "x":
                out.append((cx - h, cy - dd, cx + h, cy + dd))
            else:
                out.append((cx - dd, cy - h, cx + dd, cy + h))
        return out

    def _candidates(self, cat, inner, placed, z0, tries=40):
        """Yield candidate (center (3,), size (3,), yaw) for a category, by its placement rule."""
        rng = self.rng
        x0, y0, x1, y1 = inner
        rule, _, anchor = cat.placement.partition(":")
        for _ in range(tries):
            size = np.array([rng.uniform(a, b) for a, b in zip(cat.size_min, cat.size_max)]).round(3)
            w, d, h = size
            if rule in ("wall", "corner"):
                side = int(rng.integers(4))       # 0: south wall (faces +y), 1: east, 2: north, 3: west
                yaw = side * np.pi / 2            # local +y (front) turned to face into the room
                ex, ey = (w, d) if side % 2 == 0 else (d, w)
                if ex > x1 - x0 or ey > y1 - y0:
                    continue  # does not fit against this wall
                if rule == "corner":   # at one end of the chosen wall
                    end = int(rng.integers(2))
                    if side % 2 == 0:
                        cx = x0 + ex / 2 if end == 0 else x1 - ex / 2
                        cy = y0 + ey / 2 if side == 0 else y1 - ey / 2
                    else:
                        cx = x1 - ex / 2 if side == 1 else x0 + ex / 2
                        cy = y0 + ey / 2 if end == 0 else y1 - ey / 2
                elif side == 0:
                    cx, cy = rng.uniform(x0 + ex / 2, x1 - ex / 2), y0 + ey / 2
                elif side == 1:
                    cx, cy = x1 - ex / 2, rng.uniform(y0 + ey / 2, y1 - ey / 2)
                elif side == 2:
                    cx, cy = rng.uniform(x0 + ex / 2, x1 - ex / 2), y1 - ey / 2
                else:
                    cx, cy = x0 + ex / 2, rng.uniform(y0 + ey / 2, y1 - ey / 2)
                zc = z0 + h / 2
            elif rule == "center":
                yaw = float(rng.integers(2)) * np.pi / 2
                ex, ey = (w, d) if yaw == 0 else (d, w)
                mx, my = (x1 - x0 - ex) / 2, (y1 - y0 - ey) / 2
                if mx < 0 or my < 0:
                    continue
                cx = (x0 + x1) / 2 + rng.uniform(-0.3, 0.3) * mx
                cy = (y0 + y1) / 2 + rng.uniform(-0.3, 0.3) * my
                zc = z0 + h / 2
            else:  # relative to an anchor already placed in this room
                anchors = [o for o in placed if o.category == anchor]
                a = anchors[int(rng.integers(len(anchors)))]
                yaw, c, s = a.yaw, np.cos(a.yaw), np.sin(a.yaw)
                fwd, right = np.array([-s, c]), np.array([c, s])   # the anchor's local +y and +x, world
                if rule == "on":
                    off = rng.uniform(-0.25, 0.25) * max(a.size[0] - w, 0)
                    p = a.center[:2] + right * off
                    zc = a.center[2] + a.size[2] / 2 + h / 2
                elif rule == "front":
                    p = a.center[:2] + fwd * (a.size[1] / 2 + d / 2 + rng.uniform(0.25, 0.45))
                    yaw = a.yaw + np.pi   # facing the anchor (a chair faces its desk)
                    zc = z0 + h / 2
                elif rule == "beside":
                    sign = 1 if rng.random() < 0.5 else -1
                    p = a.center[:2] + right * sign * (a.size[0] / 2 + w / 2 + 0.05) \
                        - fwd * (a.size[1] / 2 - d / 2)
                    zc = z0 + h / 2
                else:  # around a table: on one of its four sides, facing it
                    k = int(rng.integers(4))
                    ang = a.yaw + k * np.pi / 2
                    dirv = np.array([-np.sin(ang), np.cos(ang)])
                    half = a.size[1] / 2 if k % 2 == 0 else a.size[0] / 2
                    along = np.array([np.cos(ang), np.sin(ang)])
                    span = (a.size[0] if k % 2 == 0 else a.size[1]) / 2 - w / 2
                    p = a.center[:2] + dirv * (half + d / 2 + 0.06) + along * rng.uniform(-span, span)
                    yaw = ang + np.pi
                    zc = z0 + h / 2
                cx, cy = p
                yaw = float(np.round(yaw / (np.pi / 2)) % 4) * np.pi / 2
            yield np.array([cx, cy, zc]).round(4), size, float(yaw)

    def _fits(self, obj, inner, placed, keep_out) -> bool:
        lo, hi = _aabb(obj)
        x0, y0, x1, y1 = inner
        if lo[0] < x0 - EPS or lo[1] < y0 - EPS or hi[0] > x1 + EPS or hi[1] > y1 + EPS:
            return False
        for zx0, zy0, zx1, zy1 in keep_out:
            if lo[0] < zx1 and hi[0] > zx0 and lo[1] < zy1 and hi[1] > zy0:
                return False
        g = self.cfg.furniture_gap
        for o in placed:
            plo, phi = _aabb(o)
            if lo[2] < phi[2] - EPS and hi[2] > plo[2] + EPS:  # overlapping heights: need a gap
                if lo[0] < phi[0] + g and hi[0] > plo[0] - g and lo[1] < phi[1] + g and hi[1] > plo[1] - g:
                    return False
        return True

    def _keeps_rooms_connected(self, obj, level) -> bool:
        """True if, with `obj` added, one free region (for the agent radius) still touches every room."""
        cfg = self.cfg
        z0 = self.levels[level]
        lo, hi = _aabb(obj)
        if hi[2] < z0 + 0.3 or lo[2] > z0 + 2.0:
            return True  # rugs and shelves above head height do not block the agent
        frame, occ = self._occupancy(level)
        trial = occ.copy()
        _mark(trial, frame, lo, hi)
        free = ndimage.distance_transform_edt(~trial) * cfg.check_resolution > cfg.agent_radius
        labels, _ = ndimage.label(free)
        common = None
        for room in self.rooms:
            if room["level"] != level:
                continue
            x0, y0, x1, y1 = self._rect[room["id"]]
            r0, c0 = _px(frame, x0, y1)
            r1, c1 = _px(frame, x1, y0)
            ids = set(np.unique(labels[r0:r1, c0:c1])) - {0}
            common = ids if common is None else common & ids
            if not common:
                return False
        if common is not None:
            self._occ[level] = (frame, trial)
        return bool(common)

    def _occupancy(self, level):
        if level not in self._occ:
            res = self.cfg.check_resolution
            corners = np.array([p for r in self.rooms if r["level"] == level for p in r["polygon"]])  # (K, 2)
            (x0, y0), (x1, y1) = corners.min(0), corners.max(0)
            frame = (x0 - 0.5, y1 + 0.5, res)  # (x of column 0, y of row 0, m/px), 0.5 m margin
            shape = (int((y1 - y0 + 1.0) / res) + 1, int((x1 - x0 + 1.0) / res) + 1)
            occ = np.ones(shape, bool)
            for room in self.rooms:   # free inside rooms, then walls drawn back in
                if room["level"] == level:
                    x0, y0, x1, y1 = self._rect[room["id"]]
                    r0, c0 = _px(frame, x0, y1)
                    r1, c1 = _px(frame, x1, y0)
                    occ[r0:r1, c0:c1] = False
            for w in self.walls:
                if w["level"] == level:
                    p = np.array(w["polygon"])
                    _mark(occ, frame, p.min(0), p.max(0))
            self._occ[level] = (frame, occ)
        return self._occ[level]

    def _add_object(self, obj, cat) -> None:
        v, f = _object_mesh(obj, cat)
        self.parts.append(Part(f"obj_{obj.id:03d}_{cat.name.replace(' ', '_')}", "object", v, f,
                               category_color(cat.name), obj.id))
        self.objects.append(obj)


# ----------------------------------------------------------------------------- geometry helpers


def box_mesh(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box from corner `lo` to `hi` (metres): (8, 3) vertices, (12, 3) outward faces."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], np.int64)
    return v, f


def _object_mesh(obj: SceneObject, cat) -> tuple[np.ndarray, np.ndarray]:
    """The category's unit boxes scaled to the object's size, turned by yaw, moved to its centre."""
    vs, fs = [], []
    c, s = np.cos(obj.yaw), np.sin(obj.yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    base = obj.center - np.array([0, 0, obj.size[2] / 2])
    for k, (bx0, bx1, by0, by1, bz0, bz1) in enumerate(cat.boxes):
        v, f = box_mesh((bx0, by0, bz0), (bx1, by1, bz1))
        vs.append((v * obj.size) @ rot.T + base)
        fs.append(f + 8 * k)
    return np.concatenate(vs), np.concatenate(fs)


def _aabb(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned box (lo (3,), hi (3,)) of an object whose yaw is a multiple of 90 degrees."""
    quarter = int(round(obj.yaw / (np.pi / 2))) % 2
    sx, sy = (obj.size[1], obj.size[0]) if quarter else (obj.size[0], obj.size[1])
    half = np.array([sx, sy, obj.size[2]]) / 2
    return obj.center - half, obj.center + half


def _shared_edge(a, b):
    """The wall two rectangles share: (axis it runs along, lo, hi, coordinate across) or None."""
    for (p, q, lo1, hi1, lo2, hi2, axis) in (
            (a[2], b[0], a[1], a[3], b[1], b[3], "y"), (b[2], a[0], a[1], a[3], b[1], b[3], "y"),
            (a[3], b[1], a[0], a[2], b[0], b[2], "x"), (b[3], a[1], a[0], a[2], b[0], b[2], "x")):
        if abs(p - q) < EPS:
            lo, hi = max(lo1, lo2), min(hi1, hi2)
            if hi - lo > EPS:
                return axis, lo, hi, p
    return None


def _wall_runs(spans, cuts, t_ext, t_int):
    """Split one wall line into runs (lo, hi, thickness) with door openings removed.

    spans: (lo, hi, side) room edges on this line, side +1/-1 = room above/below.
    A stretch with rooms on both sides is interior (t_int), else exterior (t_ext).
    A run is extended by half the exterior thickness at an end where the line
    stops (so that corners close); at a door it stops exactly at the opening.
    """
    pts = sorted({v for s in spans for v in s[:2]} | {v for c in cuts for v in c})
    pieces = []  # (lo, hi, thickness | "door" | None for no wall)
    for lo, hi in zip(pts[:-1], pts[1:]):
        mid = (lo + hi) / 2
        if any(c0 - EPS <= mid <= c1 + EPS for c0, c1 in cuts):
            pieces.append((lo, hi, "door"))
            continue
        sides = {s for a, b, s in spans if a - EPS <= mid <= b + EPS}
        pieces.append((lo, hi, (t_int if len(sides) == 2 else t_ext) if sides else None))
    out, i = [], 0
    while i < len(pieces):
        t = pieces[i][2]
        if t in ("door", None):
            i += 1
            continue
        j = i
        while j + 1 < len(pieces) and pieces[j + 1][2] == t:
            j += 1
        before = pieces[i - 1][2] if i > 0 else None
        after = pieces[j + 1][2] if j + 1 < len(pieces) else None
        out.append((pieces[i][0] - (t_ext / 2 if before is None else 0.0),
                    pieces[j][1] + (t_ext / 2 if after is None else 0.0), t))
        i = j + 1
    return out


def _wall_polygon(axis, c, lo, hi, t):
    if axis == "x":
        x0, x1, y0, y1 = lo, hi, c - t / 2, c + t / 2
    else:
        x0, x1, y0, y1 = c - t / 2, c + t / 2, lo, hi
    return [[round(x0, 4), round(y0, 4)], [round(x1, 4), round(y0, 4)],
            [round(x1, 4), round(y1, 4)], [round(x0, 4), round(y1, 4)]]


def _px(frame, x, y):
    ox, oy, res = frame
    return int(round((oy - y) / res)), int(round((x - ox) / res))


def _mark(occ, frame, lo, hi) -> None:
    """Mark the world box [lo, hi] (x, y used) occupied on the check raster, rounding outwards."""
    ox, oy, res = frame
    r0 = max(int(np.floor((oy - hi[1]) / res)), 0)
    r1 = int(np.ceil((oy - lo[1]) / res))
    c0 = max(int(np.floor((lo[0] - ox) / res)), 0)
    c1 = int(np.ceil((hi[0] - ox) / res))
    occ[r0:r1, c0:c1] = True
