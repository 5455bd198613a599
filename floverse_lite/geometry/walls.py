"""Steps 3-4 of a procedural apartment: doors, walls, lintels and slabs.

3. Doors on shared walls along a random spanning tree of the room adjacency
   graph (cheapest edges first: doors from the living room or corridor are
   preferred, bathrooms stay leaves), plus a few extra doors, so every room is
   reachable.
4. Walls on every room edge, exterior thicker than interior, with the door
   openings cut out and a lintel above each opening; a floor slab and a
   ceiling slab over the footprint.

The functions add parts and annotations to the apartment draft `apt`
(`floverse_lite.geometry.scenes.ApartmentDraft`); boxes are in the world frame, metres, Z up.
"""
from __future__ import annotations

import numpy as np

from .catalogue import CEILING_COLOR, FLOOR_COLOR, WALL_COLOR
from .rooms import EPS
from .sceneio import Part


def add_doors(apt, room_ids, level) -> list[dict]:
    """Doors along a random spanning tree of the adjacency graph, plus a few extra."""
    cfg, rng = apt.cfg, apt.rng
    edges = []
    for i, a in enumerate(room_ids):
        for b in room_ids[i + 1:]:
            s = _shared_edge(apt.rect[a], apt.rect[b])
            if s is not None and s[2] - s[1] >= cfg.door_width[1] + 2 * (apt.t_ext + 0.15):
                # prefer doors from the living room or corridor; bathrooms as leaves
                ta, tb = apt.rooms[a]["type"], apt.rooms[b]["type"]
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
        bath = "bathroom" in (apt.rooms[a]["type"], apt.rooms[b]["type"])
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
        margin = apt.t_ext + 0.1
        centre = float(round(rng.uniform(lo + margin + w / 2, hi - margin - w / 2), 2))
        pos = [centre, c] if axis == "x" else [c, centre]
        d = {"id": len(apt.doors), "level": level, "center": pos, "width": w, "axis": axis,
             "rooms": [a, b], "thickness": apt.t_int}
        apt.doors.append(d)
        doors.append(d)
    return doors


def add_walls(apt, room_ids, doors, level, z0, height) -> None:
    """Wall boxes on every room edge, door openings cut out, a lintel above each door."""
    lines = {}
    for rid in room_ids:
        x0, y0, x1, y1 = apt.rect[rid]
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
        for lo, hi, t in _wall_runs(spans, cuts.get((axis, c), []), apt.t_ext, apt.t_int):
            _box_part(apt, axis, c, lo, hi, t, z0, z0 + height, "wall", f"L{level}_wall_{k:03d}")
            apt.walls.append({"level": level, "polygon": _wall_polygon(axis, c, lo, hi, t)})
            k += 1
    for d in doors:
        c = d["center"][1] if d["axis"] == "x" else d["center"][0]
        along = d["center"][0] if d["axis"] == "x" else d["center"][1]
        lint = float(round(apt.rng.uniform(*apt.cfg.lintel_height), 2))
        d["lintel"] = lint
        _box_part(apt, d["axis"], c, along - d["width"] / 2, along + d["width"] / 2, apt.t_int,
                       z0 + lint, z0 + height, "lintel", f"L{level}_lintel_{d['id']:03d}")


def _box_part(apt, axis, c, lo, hi, t, z0, z1, kind, name):
    if axis == "x":
        lo3, hi3 = (lo, c - t / 2, z0), (hi, c + t / 2, z1)
    else:
        lo3, hi3 = (c - t / 2, lo, z0), (c + t / 2, hi, z1)
    v, f = box_mesh(lo3, hi3)
    apt.parts.append(Part(name, kind, v, f, WALL_COLOR.copy()))


def slab_part(apt, footprint, z0, z1, kind, name) -> None:
    vs, fs, off = [], [], 0
    pad = apt.t_ext / 2
    for x0, y0, x1, y1 in footprint:
        v, f = box_mesh((x0 - pad, y0 - pad, z0), (x1 + pad, y1 + pad, z1))
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    color = FLOOR_COLOR if kind == "floor" else CEILING_COLOR
    apt.parts.append(Part(name, kind, np.concatenate(vs), np.concatenate(fs), color.copy()))


def box_mesh(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box from corner `lo` to `hi` (metres): (8, 3) vertices, (12, 3) outward faces."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], np.int64)
    return v, f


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
