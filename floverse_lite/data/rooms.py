"""A dataset's typed rooms (`rooms_<L>.json`) and the room prior of its training apartments.

`collect` writes `OUT/scenes/<scene>/rooms_<L>.json` for every level whose scene types its rooms (a
generated apartment). For a dataset collected without them, `add_typed_rooms(dataset, scenes_dir)` writes
them from the scene folders the dataset comes from (`scene.json`'s rooms); nothing else changes.

`dataset_room_prior(dataset, scenes)`: P(room type | category) over the goal objects (`objects_<L>.json`) of
the given scenes, the prior a planner with `PlannerConfig.plan_rooms` reads (`geometry.typedrooms`). The
dataset's unseen categories (`dataset.json`) are left out, so that the prior says nothing of them either.
"""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import EpisodeError
from ..geometry.sceneio import load_scene
from ..geometry.typedrooms import TypedRooms, add_counts, count_rooms, room_prior


def rooms_path(root, scene: str, level: int) -> Path:
    """Where a dataset keeps the typed rooms of `scene`'s level `level`."""
    return Path(root) / "scenes" / scene / f"rooms_{level}.json"


def load_rooms(root, scene: str, level: int) -> TypedRooms | None:
    """The typed rooms of the level, or None when the dataset has none for it."""
    path = rooms_path(root, scene, level)
    return TypedRooms.load(path) if path.is_file() else None


def add_typed_rooms(root, scenes_dir) -> int:
    """Write rooms_<L>.json into dataset `root` for each of its scenes (folders under root/scenes) from the
    scene of that name under `scenes_dir`; returns how many files were written. A SceneError or
    EpisodeError names a scene folder that is missing."""
    root, src = Path(root), Path(scenes_dir)
    names = sorted(p.name for p in (root / "scenes").iterdir() if p.is_dir()) if (root / "scenes").is_dir() else []
    if not names:
        raise EpisodeError(f"{root} holds no scenes/ folders: is it a dataset written by `collect`?")
    written = 0
    for name in names:
        if not (src / name / "scene.json").is_file():
            raise EpisodeError(f"{src / name} has no scene.json: give the scenes folder {root} comes from")
        scene = load_scene(src / name)
        for level in range(max(1, len(scene.levels))):
            rooms = TypedRooms.from_scene(scene, level)
            if rooms is not None:
                rooms.save(rooms_path(root, name, level))
                written += 1
    return written


def dataset_room_prior(root, scenes) -> dict[str, dict[str, float]]:
    """P(room type | category) over the goal objects of `scenes` (names under root/scenes) on every level
    with typed rooms. EpisodeError when none of them has a rooms_<L>.json (collect them again, or run
    `add_typed_rooms`)."""
    root, counts, typed = Path(root), {}, 0
    try:
        unseen = set(json.loads((root / "dataset.json").read_text()).get("unseen_categories", []))
    except (OSError, ValueError) as e:
        raise EpisodeError(f"{root} has no readable dataset.json: is it a dataset written by `collect`? ({e})") from e
    for name in scenes:
        for objects in sorted((root / "scenes" / name).glob("objects_*.json")):
            level = int(objects.stem.split("_")[1])
            rooms = load_rooms(root, name, level)
            if rooms is None:
                continue
            typed += 1
            add_counts(counts, count_rooms(json.loads(objects.read_text())["kept"], rooms))
    if not typed:
        raise EpisodeError(f"no scene of {root} has typed rooms (rooms_<L>.json), which plan_rooms needs: collect "
                           f"it again, or write them with floverse_lite.data.rooms.add_typed_rooms(dataset, scenes)")
    return room_prior({c: row for c, row in counts.items() if c not in unseen})
