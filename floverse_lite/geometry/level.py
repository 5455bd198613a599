"""One level's maps, built one way for every caller: its floor plan, navigable map and object goals.

`build_level(scene, level)` is what the `floorplan` command, `collect`, `evaluate` (through
`data.episodes.LevelMaps.build`) and `import` all use, so the files a user looks at are the maps the
episodes are drawn on and the agents are judged on:

- the navigable map at the level's floor height (`scene.levels[level]`, or the floor estimated from the
  mesh for a bare mesh: `navmap.navigable_map`), its band measured from the floor's own surface;
- the floor plan (Algorithm A1, `floorplan.floor_plan`), which finds its own cut height from the mesh;
- the object goals on that navigable map (`objectgoals.object_goals`, viewpoints drawn with `seed`).

`save_level(folder, maps)` writes floorplan_L.png, navmap_L.png (each with its JSON) and objects_L.json,
and rooms_L.json where the scene types its rooms (`typedrooms.TypedRooms`: a generated apartment does).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..fileio import atomic_write_json
from .floorplan import FloorPlan, FloorPlanConfig, estimate_levels
from .floorplan import floor_plan as build_floor_plan
from .navmap import NavMap, NavMapConfig, navigable_map
from .objectgoals import ObjectGoalSet, object_goals
from .typedrooms import TypedRooms


@dataclass
class LevelGeometry:
    """The maps of one level: floor_plan (None when not asked for), navigable map, object goals, and the
    scene's typed rooms on the level (None for a mesh without room types)."""

    level: int
    floor_plan: FloorPlan | None
    navmap: NavMap
    goals: ObjectGoalSet
    rooms: TypedRooms | None = None


def level_indices(scene, plan_config: FloorPlanConfig | None = None) -> list[int]:
    """The levels of a scene (its declared floor heights), or those found in a bare mesh, lowest first."""
    if getattr(scene, "levels", None):
        return list(range(len(scene.levels)))
    return [lv.index for lv in estimate_levels(scene, plan_config)]


def build_level(scene, level: int = 0, plan_config: FloorPlanConfig | None = None,
                navmap_config: NavMapConfig | None = None, seed: int = 0, navmap: NavMap | None = None,
                floor_plan: FloorPlan | None = None, with_plan: bool = True) -> LevelGeometry:
    """The floor plan, navigable map and object goals of `scene`'s level `level` (module docstring).

    navmap, floor_plan: maps already built for this level (e.g. loaded from a dataset), used as they are.
    seed: the object goals' viewpoint draw. with_plan=False skips the floor plan (`import` reports none).
    """
    nav = navmap if navmap is not None else navigable_map(scene, level, navmap_config)
    goals = object_goals(scene, nav, seed=seed)
    if floor_plan is None and with_plan:
        floor_plan = build_floor_plan(scene, level, plan_config)
    return LevelGeometry(level, floor_plan, nav, goals, TypedRooms.from_scene(scene, level))


def save_level(folder, maps: LevelGeometry) -> Path:
    """Write floorplan_L.png, navmap_L.png (each with its JSON frame file), objects_L.json and, where the level
    has typed rooms, rooms_L.json into `folder`."""
    folder, L = Path(folder), maps.level
    folder.mkdir(parents=True, exist_ok=True)
    if maps.floor_plan is not None:
        maps.floor_plan.save(folder / f"floorplan_{L}.png")
    maps.navmap.save(folder / f"navmap_{L}.png")
    atomic_write_json(folder / f"objects_{L}.json", {"level": L, "kept": maps.goals.to_json(),
                                                     "counts": maps.goals.counts()})
    if maps.rooms is not None:
        maps.rooms.save(folder / f"rooms_{L}.json")
    return folder
