"""Steps 1-2 of a procedural apartment: its footprint and its rooms.

1. A footprint of `ApartmentConfig.area` m^2: a rectangle, or (with
   probability `l_shape_prob`) an L-shape made of two rectangles.
2. Rooms by recursive splitting of the footprint: optionally a corridor strip
   first, then the largest room is cut in two until the apartment has about
   one room per `m2_per_room`; a small bathroom may be carved from a corner.
   Rooms are typed by size: the largest is the living room, the smallest are
   bathrooms, the rest kitchens, dining rooms, bedrooms and studies.

Rectangles are (x0, y0, x1, y1) in the world frame, metres, snapped to 1 cm.
The functions draw from the generator they are given, in a fixed order, so an
apartment is identical for identical seeds (`floverse_lite.geometry.scenes`).
"""
from __future__ import annotations

import numpy as np

EPS = 1e-6


def sample_footprint(rng, cfg) -> list[tuple[float, float, float, float]]:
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


def split_rooms(footprint, rng, cfg) -> list[dict]:
    """Split the footprint into typed rectangular rooms: [{"rect": (x0, y0, x1, y1), "type": str}]."""
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in footprint)
    n = int(np.clip(round(area / cfg.m2_per_room) + rng.integers(-1, 2), *cfg.rooms))
    cells = [{"rect": r, "corridor": False} for r in footprint]
    big = max(cells, key=lambda c: room_area(c["rect"]))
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
    c = max(splittable, key=lambda c: room_area(c["rect"]))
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


def room_area(r) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _assign_types(cells, rng) -> None:
    """Type rooms by size: living room largest, bathrooms smallest, the rest by a fixed menu."""
    for c in cells:
        if c["corridor"]:
            c["type"] = "corridor"
        elif c.get("bath"):
            c["type"] = "bathroom"
    rooms = sorted((c for c in cells if "type" not in c), key=lambda c: -room_area(c["rect"]))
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
