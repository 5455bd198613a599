"""Step 5 of a procedural apartment: furniture, placed by room type.

For each room, the categories its type holds (`catalogue.ROOM_CONTENTS`) are
tried in order, each with a probability and a count. A candidate position
comes from the category's placement rule (against a wall, in a corner, in the
middle, or on, in front of, beside or around an item already placed), and is
kept only when it
- lies inside the room's walls,
- leaves the zone in front of every door free (`door_clear_depth`),
- keeps `furniture_gap` from every item at overlapping heights, and
- keeps every room of the level reachable for an agent of `agent_radius`,
  checked on a free-space raster after each item.

Objects are `SceneObject`s (world frame, metres, yaw a multiple of 90 degrees);
their meshes are the category's unit boxes scaled, turned and moved.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from .catalogue import CATALOGUE, ROOM_CONTENTS, category_color
from .rooms import EPS
from .sceneio import Part, SceneObject
from .walls import box_mesh


def furnish(apt, rid, level, z0) -> None:
    """Place the room type's furniture; reject items that overlap, block doors or cut the room off."""
    rtype = apt.rooms[rid]["type"]
    inner = _inner_rect(apt, rid)
    keep_out = _door_zones(apt, rid)
    placed: list[SceneObject] = []
    for cat_name, prob, count in ROOM_CONTENTS[rtype]:
        cat = CATALOGUE[cat_name]
        if cat.placement.split(":")[0] in ("on", "front", "around", "beside"):
            anchor = cat.placement.split(":")[1]
            if not any(o.category == anchor for o in placed):
                continue  # a tv needs its cabinet, a chair its table
        if apt.rng.random() >= prob:
            continue
        n = 1 if count == 1 else int(apt.rng.integers(1, count + 1))
        for _ in range(n):
            for cand in _candidates(apt, cat, inner, placed, z0):
                obj = SceneObject(len(apt.objects), cat.name, cand[0], cand[1], cand[2], rid, level)
                if _fits(apt, obj, inner, placed, keep_out) and _keeps_rooms_connected(apt, obj, level):
                    _add_object(apt, obj, cat)
                    placed.append(obj)
                    break


def _inner_rect(apt, rid):
    """The room's floor inside its walls (x0, y0, x1, y1): room rect shrunk by half the thickest wall."""
    x0, y0, x1, y1 = apt.rect[rid]
    m = apt.t_ext / 2 + 0.01
    return (x0 + m, y0 + m, x1 - m, y1 - m)


def _door_zones(apt, rid):
    """Rectangles (x0, y0, x1, y1) in front of each door of room `rid` that furniture must leave free."""
    out, dd = [], apt.cfg.door_clear_depth
    for d in apt.doors:
        if rid not in d["rooms"]:
            continue
        cx, cy = d["center"]
        h = d["width"] / 2 + 0.15
        if d["axis"] == "x":
            out.append((cx - h, cy - dd, cx + h, cy + dd))
        else:
            out.append((cx - dd, cy - h, cx + dd, cy + h))
    return out


def _candidates(apt, cat, inner, placed, z0, tries=40):
    """Yield candidate (center (3,), size (3,), yaw) for a category, by its placement rule."""
    rng = apt.rng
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


def _fits(apt, obj, inner, placed, keep_out) -> bool:
    lo, hi = _aabb(obj)
    x0, y0, x1, y1 = inner
    if lo[0] < x0 - EPS or lo[1] < y0 - EPS or hi[0] > x1 + EPS or hi[1] > y1 + EPS:
        return False
    for zx0, zy0, zx1, zy1 in keep_out:
        if lo[0] < zx1 and hi[0] > zx0 and lo[1] < zy1 and hi[1] > zy0:
            return False
    g = apt.cfg.furniture_gap
    for o in placed:
        plo, phi = _aabb(o)
        if lo[2] < phi[2] - EPS and hi[2] > plo[2] + EPS:  # overlapping heights: need a gap
            if lo[0] < phi[0] + g and hi[0] > plo[0] - g and lo[1] < phi[1] + g and hi[1] > plo[1] - g:
                return False
    return True


def _keeps_rooms_connected(apt, obj, level) -> bool:
    """True if, with `obj` added, one free region (for the agent radius) still touches every room."""
    cfg = apt.cfg
    z0 = apt.levels[level]
    lo, hi = _aabb(obj)
    if hi[2] < z0 + 0.3 or lo[2] > z0 + 2.0:
        return True  # rugs and shelves above head height do not block the agent
    frame, occ = _occupancy(apt, level)
    trial = occ.copy()
    _mark(trial, frame, lo, hi)
    free = ndimage.distance_transform_edt(~trial) * cfg.check_resolution > cfg.agent_radius
    labels, _ = ndimage.label(free)
    common = None
    for room in apt.rooms:
        if room["level"] != level:
            continue
        x0, y0, x1, y1 = apt.rect[room["id"]]
        r0, c0 = _px(frame, x0, y1)
        r1, c1 = _px(frame, x1, y0)
        ids = set(np.unique(labels[r0:r1, c0:c1])) - {0}
        common = ids if common is None else common & ids
        if not common:
            return False
    if common is not None:
        apt.occ[level] = (frame, trial)
    return bool(common)


def _occupancy(apt, level):
    if level not in apt.occ:
        res = apt.cfg.check_resolution
        corners = np.array([p for r in apt.rooms if r["level"] == level for p in r["polygon"]])  # (K, 2)
        (x0, y0), (x1, y1) = corners.min(0), corners.max(0)
        frame = (x0 - 0.5, y1 + 0.5, res)  # (x of column 0, y of row 0, m/px), 0.5 m margin
        shape = (int((y1 - y0 + 1.0) / res) + 1, int((x1 - x0 + 1.0) / res) + 1)
        occ = np.ones(shape, bool)
        for room in apt.rooms:   # free inside rooms, then walls drawn back in
            if room["level"] == level:
                x0, y0, x1, y1 = apt.rect[room["id"]]
                r0, c0 = _px(frame, x0, y1)
                r1, c1 = _px(frame, x1, y0)
                occ[r0:r1, c0:c1] = False
        for w in apt.walls:
            if w["level"] == level:
                p = np.array(w["polygon"])
                _mark(occ, frame, p.min(0), p.max(0))
        apt.occ[level] = (frame, occ)
    return apt.occ[level]


def _add_object(apt, obj, cat) -> None:
    v, f = _object_mesh(obj, cat)
    apt.parts.append(Part(f"obj_{obj.id:03d}_{cat.name.replace(' ', '_')}", "object", v, f,
                           category_color(cat.name), obj.id))
    apt.objects.append(obj)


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
