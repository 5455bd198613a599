"""Bring your own building: turn a user's mesh (GLB, OBJ, PLY, ...) into a kit scene folder.

`import_building(mesh, out)` (the library side of `python -m floverse_lite import`)
loads the mesh (`meshfile.load_mesh`: world frame, metres, its up axis found from
the geometry or given), finds its floors (`floorplan.estimate_levels`, Algorithm A1 lines
1-4) and stores their heights as the scene's `levels`, puts every listed
object on the level it stands on, and writes `mesh.glb` + `scene.json`: the
folder format generated apartments have, so `floorplan`, `collect` (and
everything fed by its dataset) take it like a generated scene.

It also says what it found, per level: the floor height, the navigable area
(`navmap.navigable_map`, the kit's 1 cm map eroded by the 0.18 m agent, main
region) and the objects kept as goals or dropped, with why
(`objectgoals.object_goals`, §3.2, supp. C: structural, centre navigable, no
viewpoint).

A large mesh works as it is (the simulator cuts it into pieces pybullet
accepts); `simplify=FACES` additionally stores a decimated copy of about
FACES faces (`render_mesh.glb`, `floverse_lite.geometry.simplify`) that the
simulator draws instead, for speed, while maps and collisions keep the full mesh.
"""
from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from .meshfile import load_mesh
from .sceneio import Scene, save_scene

LEVEL_TOLERANCE = 0.5   # m: an object whose box bottom is at most this far below a floor stands on it


@dataclass
class LevelReport:
    """What `import_building` found on one level: heights m, areas m^2, objects by category."""

    index: int
    height: float
    navigable_area: float
    kept: Counter = field(default_factory=Counter)                 # category -> goals kept
    dropped: dict[str, Counter] = field(default_factory=dict)      # reason -> category -> count

    @property
    def n_kept(self) -> int:
        return sum(self.kept.values())


@dataclass
class ImportReport:
    """The outcome of `import_building`: the scene as written, where, and what was found."""

    scene: Scene
    folder: Path
    levels: list[LevelReport]
    n_vertices: int
    largest_part_vertices: int
    render_faces: int | None = None   # faces of the simplified copy the simulator draws (None: none)

    def lines(self) -> list[str]:
        """The report as printed by `python -m floverse_lite import`."""
        s = self.scene
        out = [f"{s.meta.get('source', s.name)}: {len(s.parts)} part(s), {s.n_faces:,} faces, "
               f"{self.n_vertices:,} vertices (largest part {self.largest_part_vertices:,}), "
               f"{len(s.objects)} listed object(s)"]
        if self.render_faces is not None:
            out.append(f"simplified copy for the simulator to draw: {self.render_faces:,} faces "
                       f"(floor plans, navigable maps and collisions use all {s.n_faces:,})")
        out.append(f"{len(self.levels)} level(s) found")
        for lv in self.levels:
            out.append(f"level {lv.index}: floor z = {lv.height:.2f} m, navigable {lv.navigable_area:.1f} m2 "
                       f"(main region, 0.18 m agent), {lv.n_kept} object goal(s) kept"
                       + (f": {_counts(lv.kept)}" if lv.kept else ""))
            for reason, cats in lv.dropped.items():
                if cats:
                    out.append(f"  dropped {sum(cats.values())} ({reason}): {_counts(cats)}")
        out.append(f"wrote {self.folder} (mesh.glb, scene.json"
                   + (", render_mesh.glb" if self.render_faces is not None else "") + ")")
        return out


def import_building(mesh: str | os.PathLike, out: str | os.PathLike, objects=None, up: str = "auto",
                    name: str | None = None, simplify: int | None = None, plan_config=None,
                    navmap_config=None) -> ImportReport:
    """Write the kit scene folder `out` for the mesh file `mesh`; return what was found.

    objects: an optional object list (JSON file or list of dicts; see `meshfile.load_mesh`).
    up: "auto" (found from the geometry, `meshfile.detect_up`), "z", "y" or "x": the file's up axis. name: the scene's name (default: the folder's name,
    as for generated scenes). simplify: a face budget for the drawn copy (None: draw the full mesh).
    Raises MeshError / SceneError for unreadable input, FloorPlanError when no floor is found,
    ValueError for bad arguments (an `out` that holds other files than a scene's).
    """
    from .floorplan import estimate_levels
    from .level import build_level
    from .simplify import simplify_parts

    out = Path(out)
    if simplify is not None and simplify < 1:
        raise ValueError(f"simplify must be a positive face count, not {simplify}")
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / "scene.json").is_file())):
        raise ValueError(f"{out} exists and is not a scene folder; choose a new folder for --out")
    scene = load_mesh(mesh, up=up, objects=objects, name=name or out.name)
    levels = estimate_levels(scene, plan_config)
    scene.levels = [float(lv.height) for lv in levels]
    for o in scene.objects:
        o.level = object_level(o, scene.levels)
    reports = []
    for lv in levels:
        maps = build_level(scene, lv.index, navmap_config=navmap_config, with_plan=False)   # as collect does
        goals = maps.goals
        cats = {o.id: o.category for o in scene.objects if o.level == lv.index}   # each reported on its level
        dropped = {r: Counter(cats[i] for i in ids if i in cats) for r, ids in goals.dropped.items()}
        reports.append(LevelReport(lv.index, float(lv.height), float(maps.navmap.free_area),
                                   Counter(g.object.category for g in goals.goals), dropped))
    render_faces = None
    if simplify is not None:
        scene.render_parts = simplify_parts(scene.parts, simplify)
        render_faces = int(sum(len(p.faces) for p in scene.render_parts))
    scene.meta.update({"imported": True, "faces": scene.n_faces,
                       "render_faces": render_faces if render_faces is not None else scene.n_faces})
    save_scene(scene, out)
    n_vertices = int(sum(len(p.vertices) for p in scene.parts))
    return ImportReport(scene, out, reports, n_vertices, int(max(len(p.vertices) for p in scene.parts)),
                        render_faces)


def object_level(obj, levels: list[float]) -> int:
    """Index of the floor (heights m, lowest first) that object `obj` stands on: the highest floor
    at most LEVEL_TOLERANCE above the bottom of its box (0 when it is below every floor)."""
    bottom = float(obj.center[2] - obj.size[2] / 2)
    on = [i for i, h in enumerate(levels) if h - LEVEL_TOLERANCE <= bottom]
    return on[-1] if on else 0


def _counts(c: Counter) -> str:
    return ", ".join(f"{k} x{v}" if v > 1 else k for k, v in sorted(c.items(), key=lambda kv: (-kv[1], kv[0])))
