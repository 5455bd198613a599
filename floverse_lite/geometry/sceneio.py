"""The kit's scene type and its folder format (a user's own mesh is read by `geometry.meshfile.load_mesh`).

A `Scene` is a list of mesh `Part`s in the **world frame** (metres, Z up, yaw
counter-clockwise from +x) plus the annotations the rest of the kit reads:
floor heights (`levels`), typed `rooms`, `doors`, ground-truth `walls` and
`objects`. Generated apartments (`floverse_lite.geometry.scenes`) fill all of them; a
real mesh loaded with `meshfile.load_mesh` has parts, objects when an object list is
given, and nothing else (floor heights are then estimated from the mesh by
`floverse_lite.geometry.floorplan`).

A scene folder holds
- `mesh.glb`: one glTF node per part, node name = part name, vertex colours,
  coordinates stored **Z up, metres** (the glTF Y-up rule is not applied, as for
  the bundled real house in `data_samples/real_house/`);
- `scene.json`: `format`, `name`, `levels` (floor heights, m), `rooms`
  (`id`, `type`, `level`, `polygon` [[x, y], ...]), `doors` (`id`, `level`,
  `center` [x, y], `width`, `axis` "x"/"y" the wall runs along, `rooms`
  [a, b], `thickness`), `walls` (`level`, `polygon`: ground-truth wall
  footprints as counter-clockwise rectangles), `objects` (`id`, `category`,
  `room`, `center` [x, y, z] of the box, `size` [sx, sy, sz] before yaw, `yaw`,
  `level`), `parts` (`name`, `kind`, `object_id`, and for a textured part
  `texture`, an index into `textures`, and `texture_scale`, m), `meta`, and,
  only when some part is textured, `textures` (base64 PNG images).
- optionally `render_mesh.glb` (named by scene.json's `render_mesh`): a
  simplified copy of the mesh, same part names, that the simulator draws
  instead (`python -m floverse_lite import --simplify`); maps use `mesh.glb`.
"""
from __future__ import annotations

import json
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MeshError, SceneError
from ..fileio import atomic_write as _atomic_write

SCENE_FORMAT = "floverse-lite-scene/1"
RENDER_MESH = "render_mesh.glb"   # optional simplified mesh the simulator draws (scene.json `render_mesh`)
PART_KINDS = ("floor", "ceiling", "wall", "lintel", "object", "other")


@dataclass
class Part:
    """One piece of scene geometry with one colour.

    vertices: (V, 3) float64, world frame, metres.
    faces: (F, 3) int64 vertex indices, counter-clockwise seen from outside.
    color: (4,) uint8 RGBA.
    kind: one of PART_KINDS; object_id: index into `Scene.objects` or -1.
    texture: None, or an (S, S, 3) uint8 image multiplied with `color`, tiled over the part by a box
        projection of world coordinates, one image per `texture_scale` metres (varied apartments,
        `floverse_lite.geometry.appearance`; parts may share one image).
    """

    name: str
    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    color: np.ndarray
    object_id: int = -1
    texture: np.ndarray | None = None
    texture_scale: float = 1.0


@dataclass
class SceneObject:
    """An annotated object: an oriented box in the world frame.

    center: (3,) box centre (x, y, z), metres; size: (3,) extent along the
    object's own x, y, z before `yaw` (radians, about +z) is applied.
    """

    id: int
    category: str
    center: np.ndarray
    size: np.ndarray
    yaw: float = 0.0
    room: int = -1
    level: int = 0

    def footprint(self) -> np.ndarray:
        """(4, 2) corners of the box's ground footprint, world frame, counter-clockwise."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + self.center[:2]

    def to_json(self) -> dict:
        """{"id", "category", "room", "center" [x, y, z] m, "size" [sx, sy, sz] m, "yaw" rad, "level"}, world frame."""
        return {"id": int(self.id), "category": self.category, "room": int(self.room),
                "center": [round(float(v), 4) for v in self.center],
                "size": [round(float(v), 4) for v in self.size],
                "yaw": round(float(self.yaw), 6), "level": int(self.level)}

    @staticmethod
    def from_json(d: dict) -> "SceneObject":
        """The object written by `to_json` (yaw 0, room -1 and level 0 when absent)."""
        return SceneObject(int(d["id"]), str(d["category"]), np.asarray(d["center"], float),
                           np.asarray(d["size"], float), float(d.get("yaw", 0.0)),
                           int(d.get("room", -1)), int(d.get("level", 0)))


@dataclass
class Scene:
    """A scene: mesh parts plus annotations (see the module docstring)."""

    name: str
    parts: list[Part]
    levels: list[float] = field(default_factory=list)
    rooms: list[dict] = field(default_factory=list)
    doors: list[dict] = field(default_factory=list)
    walls: list[dict] = field(default_factory=list)
    objects: list[SceneObject] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    # what the simulator draws instead of `parts` when not empty: a simplified copy of a large
    # mesh (`import --simplify`, `floverse_lite.geometry.simplify`); maps and collisions use `parts`
    render_parts: list[Part] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """All parts merged: vertices (V, 3) float64, world frame, metres, and faces (F, 3) int64.

        Raises MeshError when the scene has no geometry.
        """
        if not self.parts:
            raise MeshError(f"scene {self.name!r} has no parts (an empty mesh)")
        offsets = np.cumsum([0] + [len(p.vertices) for p in self.parts[:-1]])
        v = np.concatenate([np.asarray(p.vertices, float) for p in self.parts])
        f = np.concatenate([np.asarray(p.faces, np.int64) + o for p, o in zip(self.parts, offsets)])
        return v, f

    def mesh(self):
        """All parts merged into one `trimesh.Trimesh` (world frame), face colours kept."""
        import trimesh

        v, f = self.arrays()
        colors = np.concatenate([np.repeat(p.color[None], len(p.faces), axis=0) for p in self.parts])
        return trimesh.Trimesh(v, f, face_colors=colors, process=False)

    @property
    def n_faces(self) -> int:
        """Triangles in all parts."""
        return int(sum(len(p.faces) for p in self.parts))

    def bounds(self) -> np.ndarray:
        """(2, 3) world axis-aligned bounds [min, max], metres."""
        v = np.concatenate([p.vertices for p in self.parts])
        return np.stack([v.min(0), v.max(0)])

    def objects_on_level(self, level: int) -> list[SceneObject]:
        """The annotated objects of level `level` (0 the lowest)."""
        return [o for o in self.objects if o.level == level]


# ----------------------------------------------------------------------------- save / load


def save_scene(scene: Scene, folder: str | os.PathLike) -> Path:
    """Write `scene` as a scene folder (`mesh.glb` + `scene.json`), each file atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / "mesh.glb", _glb(scene.parts))
    if scene.render_parts:
        _atomic_write(folder / RENDER_MESH, _glb(scene.render_parts))
    doc = {
        "format": SCENE_FORMAT, "name": scene.name, "levels": [float(h) for h in scene.levels],
        "rooms": scene.rooms, "doors": scene.doors, "walls": scene.walls,
        "objects": [o.to_json() for o in scene.objects],
        "parts": [{"name": p.name, "kind": p.kind, "object_id": int(p.object_id)} for p in scene.parts],
        "meta": scene.meta,
    }
    _write_textures(scene.parts, doc)
    if scene.render_parts:
        doc["render_mesh"] = RENDER_MESH
    _atomic_write(folder / "scene.json", json.dumps(doc, indent=1).encode())
    return folder


def _glb(parts: list[Part]) -> bytes:
    """GLB bytes of `parts`: one node per part (node name = part name), vertex colours, Z up."""
    import trimesh

    tscene = trimesh.Scene()
    for p in parts:
        m = trimesh.Trimesh(p.vertices, p.faces, process=False,
                            vertex_colors=np.repeat(p.color[None], len(p.vertices), axis=0))
        tscene.add_geometry(m, node_name=p.name, geom_name=p.name)
    return tscene.export(file_type="glb")


def load_scene(folder: str | os.PathLike) -> Scene:
    """Read a scene folder written by `save_scene` (or by `python -m floverse_lite scenes`)."""
    folder = Path(folder)
    jpath, mpath = folder / "scene.json", folder / "mesh.glb"
    if not folder.is_dir():
        raise SceneError(f"scene folder {folder} does not exist")
    if not jpath.is_file():
        raise SceneError(f"{folder} has no scene.json; make scenes with `python -m floverse_lite scenes`"
                         " or load a bare mesh with floverse_lite.load_mesh")
    try:
        doc = json.loads(jpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SceneError(f"{jpath} is not valid JSON ({e}); regenerate the scene") from e
    validate_scene_doc(doc, jpath)
    if not mpath.is_file():
        raise SceneError(f"{folder} has scene.json but no mesh.glb")
    geoms = read_geometries(mpath)
    kinds = {d["name"]: d for d in doc["parts"]}
    parts = []
    for name, (v, f, c) in geoms.items():
        d = kinds.get(name, {"kind": "other", "object_id": -1})
        parts.append(Part(name, d["kind"], v, f, c, int(d["object_id"])))
    order = {d["name"]: i for i, d in enumerate(doc["parts"])}
    parts.sort(key=lambda p: order.get(p.name, len(order)))
    _read_textures(parts, kinds, doc, jpath)
    render_parts = []
    if doc.get("render_mesh"):   # a simplified copy for the simulator to draw (parts keep their names)
        rpath = folder / doc["render_mesh"]
        if not rpath.is_file():
            raise SceneError(f"{jpath} names a render mesh {doc['render_mesh']!r} that {folder} lacks; "
                             "rerun `python -m floverse_lite import` or delete the field")
        for name, (v, f, c) in read_geometries(rpath).items():
            d = kinds.get(name, {"kind": "other", "object_id": -1})
            render_parts.append(Part(name, d["kind"], v, f, c, int(d["object_id"])))
        render_parts.sort(key=lambda p: order.get(p.name, len(order)))
    return Scene(doc.get("name", folder.name), parts, [float(h) for h in doc["levels"]],
                 doc.get("rooms", []), doc.get("doors", []), doc.get("walls", []),
                 [SceneObject.from_json(o) for o in doc["objects"]], doc.get("meta", {}), render_parts)


def _write_textures(parts: list[Part], doc: dict) -> None:
    """Put textured parts' images in doc["textures"] (each image once) and their index and scale in doc["parts"]."""
    from .textures import encode_png

    index: dict[int, int] = {}
    images = []
    for p, entry in zip(parts, doc["parts"]):
        if p.texture is not None:
            if id(p.texture) not in index:
                index[id(p.texture)] = len(images)
                images.append(encode_png(p.texture))
            entry["texture"] = index[id(p.texture)]
            entry["texture_scale"] = float(p.texture_scale)
    if images:   # untextured scenes keep the format they always had
        doc["textures"] = images


def _read_textures(parts: list[Part], entries: dict, doc: dict, jpath: Path) -> None:
    """Give parts the textures scene.json names (one shared array per image); SceneError for bad ones."""
    from .textures import decode_png

    images = doc.get("textures", [])
    if not isinstance(images, list):
        raise SceneError(f"{jpath}: 'textures' must be a list of base64 PNG images")
    decoded: dict[int, np.ndarray] = {}
    for p in parts:
        k = entries.get(p.name, {}).get("texture")
        if k is None:
            continue
        if not isinstance(k, int) or not 0 <= k < len(images):
            raise SceneError(f"{jpath}: part {p.name!r} names texture {k!r}, but the file has "
                             f"{len(images)} texture(s)")
        if k not in decoded:
            decoded[k] = decode_png(images[k], f"{jpath} texture {k}")
        p.texture = decoded[k]
        p.texture_scale = float(entries[p.name].get("texture_scale", 1.0))
        if not p.texture_scale > 0:
            raise SceneError(f"{jpath}: part {p.name!r} has texture_scale {p.texture_scale}; it must be > 0 m")



def validate_scene_doc(doc, where) -> None:
    """Check a scene.json document; SceneError names the file and the field that is missing or wrong."""
    fix = "fix that field or regenerate the scene with `python -m floverse_lite scenes`"

    def bad(field_, what):
        raise SceneError(f"{where}: {field_} {what}; {fix}")

    def vector(field_, v, n, nonneg=False):
        try:
            a = np.asarray(v, float)
        except (TypeError, ValueError):
            bad(field_, f"must be {n} numbers, not {v!r}")
        if a.shape != (n,) or not np.isfinite(a).all() or (nonneg and (a < 0).any()):
            bad(field_, f"must be {n} finite{' non-negative' if nonneg else ''} numbers, not {v!r}")

    def number(field_, v, kind=float):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v) \
                or (kind is int and v != int(v)):
            bad(field_, f"must be {'a whole number' if kind is int else 'a finite number'}, not {v!r}")

    if not isinstance(doc, dict):
        raise SceneError(f"{where} must hold a JSON object, not {type(doc).__name__}; {fix}")
    if "format" in doc and doc["format"] != SCENE_FORMAT:
        bad("format", f"is {doc['format']!r}, this kit reads {SCENE_FORMAT!r}")
    for key in ("levels", "objects", "parts"):
        if key not in doc:
            raise SceneError(f"{where} has no {key!r} field; regenerate it with `python -m floverse_lite scenes`")
        if not isinstance(doc[key], list):
            bad(key, f"must be a list, not {type(doc[key]).__name__}")
    for key in ("rooms", "doors", "walls"):
        if not isinstance(doc.get(key, []), list):
            bad(key, f"must be a list, not {type(doc[key]).__name__}")
    if not isinstance(doc.get("meta", {}), dict):
        bad("meta", "must be a JSON object")
    if "name" in doc and not isinstance(doc["name"], str):
        bad("name", f"must be a string, not {doc['name']!r}")
    for i, h in enumerate(doc["levels"]):
        number(f"levels[{i}]", h)
    if sorted(doc["levels"]) != list(doc["levels"]):
        bad("levels", f"must be floor heights from the lowest up, not {doc['levels']}")
    n_levels = max(1, len(doc["levels"]))
    for i, o in enumerate(doc["objects"]):
        f = f"objects[{i}]"
        if not isinstance(o, dict):
            bad(f, "must be a JSON object")
        for key in ("id", "category", "center", "size"):
            if key not in o:
                bad(f, f"has no {key!r} (an object needs id, category, center [x, y, z], size [sx, sy, sz])")
        number(f"{f}.id", o["id"], int)
        if not isinstance(o["category"], str) or not o["category"]:
            bad(f"{f}.category", f"must be a non-empty string, not {o['category']!r}")
        vector(f"{f}.center", o["center"], 3)
        vector(f"{f}.size", o["size"], 3, nonneg=True)
        number(f"{f}.yaw", o.get("yaw", 0.0))
        number(f"{f}.room", o.get("room", -1), int)
        number(f"{f}.level", o.get("level", 0), int)
        if not 0 <= o.get("level", 0) < n_levels:
            bad(f"{f}.level", f"is {o['level']}, but the scene has {n_levels} level(s)")
    for i, d in enumerate(doc["parts"]):
        f = f"parts[{i}]"
        if not isinstance(d, dict) or not isinstance(d.get("name"), str):
            bad(f, "must be an object with a 'name' string")
        if d.get("kind", "other") not in PART_KINDS:
            bad(f"{f}.kind", f"is {d.get('kind')!r}; one of {', '.join(PART_KINDS)}")
        number(f"{f}.object_id", d.get("object_id", -1), int)
        if not -1 <= d.get("object_id", -1) < len(doc["objects"]):
            bad(f"{f}.object_id", f"is {d['object_id']}, but there are {len(doc['objects'])} objects")
    for key, need in (("rooms", "polygon"), ("walls", "polygon"), ("doors", "center")):
        for i, d in enumerate(doc.get(key, [])):
            if not isinstance(d, dict) or need not in d:
                bad(f"{key}[{i}]", f"has no {need!r}")
            if need == "polygon":
                try:
                    poly = np.asarray(d["polygon"], float)
                except (TypeError, ValueError):
                    poly = np.zeros(0)
                if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.isfinite(poly).all():
                    bad(f"{key}[{i}].polygon", "must be 3 or more finite [x, y] points")
            else:
                vector(f"{key}[{i}].center", d["center"], 2)


# ----------------------------------------------------------------------------- mesh files


def read_geometries(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Read every geometry of a mesh file, placed at its node transform.

    Returns {name: (vertices (V,3) float64, faces (F,3) int64, colour (4,) uint8)}.
    Raises MeshError naming the file for missing, corrupt, non-mesh, empty or NaN input.
    """
    import trimesh

    if not path.is_file():
        raise MeshError(f"mesh file {path} does not exist")
    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise MeshError(f"{path} could not be read as a mesh ({type(e).__name__}: {e}); "
                        "supported formats include GLB, GLTF, OBJ and PLY") from e
    out: dict = {}
    for node in loaded.graph.nodes_geometry:
        transform, gname = loaded.graph[node]
        g = loaded.geometry[gname]
        if not hasattr(g, "faces") or len(g.faces) == 0:
            continue  # point clouds and lines carry no surface
        v = trimesh.transform_points(np.asarray(g.vertices, float), transform)
        f = np.asarray(g.faces, np.int64)
        out[_unique(node, out)] = (v, f, _main_color(g))
    if not out:
        raise MeshError(f"{path} holds no triangles (an empty mesh or not a mesh at all)")
    bad = [n for n, (v, _, _) in out.items() if not np.isfinite(v).all()]
    if bad:
        raise MeshError(f"{path} has NaN or infinite vertex coordinates in {len(bad)} part(s), "
                        f"e.g. {bad[0]!r}; repair the mesh before loading it")
    return out


def _main_color(g) -> np.ndarray:
    try:
        kind = g.visual.kind
        if kind == "vertex":
            return np.asarray(g.visual.vertex_colors[0], np.uint8)
        if kind == "face":
            return np.asarray(g.visual.face_colors[0], np.uint8)
        mat = getattr(g.visual, "material", None)
        c = getattr(mat, "baseColorFactor", None) if mat is not None else None
        if c is None and mat is not None:
            c = getattr(mat, "diffuse", None)
        if c is not None:
            c = np.asarray(c, float)
            return (c * 255 if c.max() <= 1.0 else c).astype(np.uint8)[:4]
    except Exception:
        pass
    return np.array([180, 180, 180, 255], np.uint8)


def _unique(name: str, taken: dict) -> str:
    out, k = name, 1
    while out in taken:
        out, k = f"{name}_{k}", k + 1
    return out
