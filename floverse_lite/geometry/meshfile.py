"""Loading the meshes a user brings (.glb, .gltf, .obj, .ply, ...) into a `Scene`, world frame, metres, Z up.

`load_mesh(path, up=..., objects=...)` reads a mesh file with trimesh, turns it Z-up (`detect_up` finds the
up axis from the geometry when not told), keeps one `Part` per mesh node (its kind and colour from its name
and material) and links an optional object list (JSON: category, box centre and size, yaw) to the parts.
The result is a `geometry.sceneio.Scene` without annotations: floor heights are then estimated from
the mesh (`geometry.floorplan.estimate_levels`).
"""
from __future__ import annotations

import json
import numbers
import os
from pathlib import Path

import numpy as np

from .. import validate
from ..errors import MeshError, SceneError
from .sceneio import Part, Scene, SceneObject, read_geometries

# up axis of a user's mesh -> the rotation that turns it into world Z-up
UP_AXES = ("auto", "z", "y", "x")
_UP_ROTATIONS = {"z": np.eye(3),
                 "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),     # (x, y, z) -> (x, -z, y): +y becomes +z
                 "x": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])}     # (x, y, z) -> (-z, y, x): +x becomes +z
UP_MARGIN = 1.5   # the best axis must score this many times the second best to be chosen


def detect_up(vertices: np.ndarray, faces: np.ndarray, name: str = "mesh") -> tuple[str, str]:
    """Find the up axis of a mesh from its geometry: ("z" | "y" | "x", a sentence saying why).

    A building's floors and ceilings are large flat faces perpendicular to the
    up axis, and a floor is one plane across every room at one height, whereas
    the walls perpendicular to a horizontal axis are spread over many planes
    (one per wall). So for each axis a the score is (area of the faces within
    10 degrees of perpendicular to a) x (area of the largest single plane among
    them, 2 cm bins along a), both as shares of the total area; the best axis
    must score UP_MARGIN times the second. Raises MeshError suggesting `--up`
    (`up=` of `load_mesh`) when no axis does (a cube, a sphere, a lone wall).
    vertices: (V, 3) in the file's frame; faces: (F, 3). The sign is not
    decided: a mesh must not be upside down.
    """
    tri = np.asarray(vertices, float)[np.asarray(faces, np.int64)]              # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(n, axis=1)                                           # twice the face areas
    total = area2.sum()
    scores = {}
    if total > 0:
        unit = n / np.maximum(area2, 1e-300)[:, None]
        for a, axis in enumerate("xyz"):
            perp = np.abs(unit[:, a]) >= np.cos(np.radians(10.0))
            if not perp.any():
                scores[axis] = 0.0
                continue
            c = tri[perp][:, :, a].mean(1)
            bins = np.floor((c - c.min()) / 0.02).astype(np.int64)
            largest = np.bincount(bins, weights=area2[perp]).max()
            scores[axis] = float(area2[perp].sum() / total) * float(largest / total)
    ranked = sorted(scores, key=scores.get, reverse=True)
    shown = ", ".join(f"{k} {scores[k]:.3f}" for k in ranked)
    if not ranked or scores[ranked[0]] <= 0 or scores[ranked[0]] < UP_MARGIN * scores[ranked[1]]:
        raise MeshError(f"the up axis of {name} cannot be told from its geometry (no axis has clearly the "
                        f"largest floor-like planes: {shown or 'no faces with area'}); give it with --up z, "
                        "--up y (glTF, most Blender exports and HM3D) or --up x (up= in load_mesh)")
    best = ranked[0]
    return best, (f"found from the geometry: the largest flat planes are perpendicular to {best} "
                  f"(score {scores[best]:.3f}, next {ranked[1]} {scores[ranked[1]]:.3f}); give --up to override")


def load_mesh(path: str | os.PathLike, up: str = "auto", objects: str | os.PathLike | list | None = None,
              name: str | None = None, recolor: bool | None = None) -> Scene:
    """Load a user's mesh file (GLB, GLTF, OBJ, PLY, ...) as a `Scene`.

    up: "auto" (default): found from the geometry by `detect_up` (MeshError
    when it cannot be told); "z" (coordinates used as they are), "y" (a Y-up
    file, e.g. a standard glTF: rotated +90 degrees about x so that its +y
    becomes world +z) or "x". Trimesh reads glTF coordinates as stored, without
    the specification's Y-up conversion, so a GLB written Z-up (the real house
    in `data_samples/real_house/`, the kit's own scene folders) is
    Z-up here and a standard Y-up glTF is Y-up; "auto" tells them apart.
    `meta["up"]` is the axis used, `meta["up_reason"]` says why.
    objects: an optional object list (a JSON file or a list of dicts), each with
    `category` and either `aabb_min`/`aabb_max` (world boxes, metres, as in
    `data_samples/real_house/small_house_objects.json`) or
    `center`/`size`/`yaw`. Boxes are given in the file's frame and rotated like
    the mesh. When an entry has `instance` equal to a node name, that part's
    `object_id` points at it (instance segmentation then reports it).
    recolor: give each part a colour of its own from its name (walls and floors
    the kit's colours); None (default) does so when the file is untextured,
    i.e. its parts share at most two colours.
    The scene has no `levels`: `floverse_lite.geometry.floorplan` estimates them.
    """
    path = Path(path)
    validate.check_choice("up", up, UP_AXES)
    geoms = read_geometries(path)
    if up == "auto":
        offsets = np.cumsum([0] + [len(v) for v, _, _ in geoms.values()][:-1])
        up, reason = detect_up(np.concatenate([v for v, _, _ in geoms.values()]),
                               np.concatenate([f + o for (_, f, _), o in zip(geoms.values(), offsets)]), str(path))
    else:
        reason = "given"
    rot = _UP_ROTATIONS[up]
    parts = [Part(n, _kind_from_name(n), v @ rot.T, f, c) for n, (v, f, c) in geoms.items()]
    objs = _read_objects(objects, rot) if objects is not None else []
    by_instance = {o_name: i for i, o_name in enumerate(_instances(objects))} if objects is not None else {}
    for p in parts:  # tie a part to its object when the list names node instances (segmentation ids)
        if p.name in by_instance:
            p.object_id = by_instance[p.name]
            if p.kind == "other":
                p.kind = "object"
    recolored = recolor if recolor is not None else (len(parts) > 4 and len({tuple(p.color) for p in parts}) <= 2)
    if recolored:  # an untextured mesh: one colour per part name, so that RGB carries semantics
        for p in parts:
            p.color = _color_from_name(p.name, p.kind)
    return Scene(name or path.stem, parts, objects=objs,
                 meta={"source": path.name, "up": up, "up_reason": reason, "recolored": recolored})


def _kind_from_name(name: str) -> str:
    n = name.lower()
    for key, kind in (("wall", "wall"), ("floor", "floor"), ("ceiling", "ceiling")):
        if key in n:
            return kind
    return "other"


def _color_from_name(name: str, kind: str) -> np.ndarray:
    """A fixed colour per name stem (trailing _NN numbers dropped): walls and floors get the kit's colours."""
    import colorsys
    import re
    import zlib

    from .catalogue import FLOOR_COLOR, WALL_COLOR

    if kind == "wall":
        return WALL_COLOR.copy()
    if kind == "floor":
        return FLOOR_COLOR.copy()
    stem = re.sub(r"(_\d+)+$", "", name)
    h = (zlib.crc32(stem.encode()) % 1000) / 1000
    r, g, b = colorsys.hsv_to_rgb(h, 0.6, 0.85)
    return np.array([round(r * 255), round(g * 255), round(b * 255), 255], np.uint8)


def _instances(objects) -> list:
    if not isinstance(objects, list):
        try:
            objects = json.loads(Path(objects).read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            return []
        if isinstance(objects, dict):
            objects = objects.get("objects", [])
    return [d.get("instance") for d in objects if isinstance(d, dict)] if isinstance(objects, list) else []


def _check_object_entry(d, i: int, where: str) -> None:
    """SceneError naming the list and the entry when entry `i` of a user's object list is unusable."""
    def bad(what):
        raise SceneError(f"{where}: object {i} {what}; each entry needs category and either aabb_min/aabb_max "
                         "or center/size (3 numbers each, metres)")

    if not isinstance(d, dict):
        bad(f"is a {type(d).__name__}, not a JSON object")
    keys = ("aabb_min", "aabb_max") if "aabb_min" in d else ("center", "size") if "center" in d else None
    if keys is None:
        bad("has neither aabb_min/aabb_max nor center/size")
    for k in keys:
        if k not in d:
            bad(f"has {keys[0]} but no {k}")
        try:
            a = np.asarray(d[k], float)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if a.shape != (3,) or not np.isfinite(a).all():
            bad(f"{k} must be 3 finite numbers, not {d[k]!r}")
    if keys[0] == "aabb_min" and (np.asarray(d["aabb_max"], float) < np.asarray(d["aabb_min"], float)).any():
        bad(f"has aabb_max {d['aabb_max']} below aabb_min {d['aabb_min']}")
    if keys[0] == "center" and (np.asarray(d["size"], float) < 0).any():
        bad(f"has a negative size {d['size']}")
    yaw = d.get("yaw", 0.0)
    if isinstance(yaw, bool) or not isinstance(yaw, numbers.Real) or not np.isfinite(yaw):
        bad(f"yaw must be a finite number (radians), not {yaw!r}")


def _read_objects(objects, rot: np.ndarray) -> list[SceneObject]:
    objects_path = None
    if not isinstance(objects, list):
        p = objects_path = Path(objects)
        try:
            objects = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
            raise SceneError(f"object list {p} cannot be read as JSON ({e})") from e
        if isinstance(objects, dict):
            objects = objects.get("objects")
    where = f"object list {objects_path}" if objects_path else "the object list"
    if not isinstance(objects, list):
        raise SceneError(f"{where} must be a JSON list of objects (or {{\"objects\": [...]}}), "
                         f"not {type(objects).__name__}")
    out = []
    for i, d in enumerate(objects):
        _check_object_entry(d, i, where)
        if "aabb_min" in d:
            lo, hi = np.asarray(d["aabb_min"], float), np.asarray(d["aabb_max"], float)
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])]) @ rot.T
            lo, hi = corners.min(0), corners.max(0)
            center, size, yaw = (lo + hi) / 2, hi - lo, 0.0
        elif "center" in d:
            center, size, yaw = rot @ np.asarray(d["center"], float), np.asarray(d["size"], float), float(d.get("yaw", 0))
        out.append(SceneObject(i, str(d.get("category", "object")), center, size, yaw))
    return out
