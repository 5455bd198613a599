"""Re-score recorded evaluations with the kit's SPL, without running an agent again.

`metrics` defines l (`spl_reference`) as the shortest path from the start to
the success region. An evaluation folder's records store what an agent did
(success, path length, start, goal); what l needs beyond that (every success
position of an object goal, the level's planning grid) comes from the scene:
an episode is a pure function of (seed, scene, level, k) (`episodes`), so it is
set up again in its scene (drawn again where the simulator refused its start), checked against the record (start, goal and
geodesic must agree to the millimetre, else the scenes are not the ones the
evaluation ran in and nothing is written), and its l measured on the grid the
evaluator uses. Each record's `spl_reference` and `spl` are rewritten
(everything else is kept), the episode files atomically, then `summary.json`
(its `by_goal_type`; other keys kept) where the folder has one. Rerunning
gives the same files.

    python -m floverse_lite.evaluation.rescore FOLDER [FOLDER ...] --scenes SCENES

FOLDER: an evaluation folder or a folder above some (every folder holding
episodes*.jsonl below it is re-scored). A folder with summary.json but no
records (a sweep point stored as its summary only) cannot be re-scored and is
listed as such.
"""
from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

from ..errors import EpisodeError, FloverseError
from ..fileio import atomic_write, atomic_write_json
from ..geometry.sceneio import load_scene
from .episodes import SceneSetup, build_level_maps, parse_episode_id
from .metrics import episode_spl_reference, spl, summarize_by
from .runner import EvalConfig, read_records

TOLERANCE = 2e-3   # m: records round positions to 1 mm and lengths to 0.1 mm


def evaluation_folders(roots) -> tuple[list[Path], list[Path]]:
    """(folders with episode records, folders with a summary.json but no records) under `roots`, sorted."""
    with_records, summary_only = set(), set()
    for root in map(Path, roots):
        if not root.is_dir():
            raise FloverseError(f"{root} is not a folder")
        with_records |= {p.parent for p in root.rglob("episodes*.jsonl")}
        summary_only |= {p.parent for p in root.rglob("summary.json")}
    return sorted(with_records), sorted(summary_only - with_records)


def rescore(roots, scenes_dir, progress: bool = True) -> dict:
    """Re-score every evaluation folder under `roots` in the scenes of `scenes_dir` (see the module docstring).

    Returns {"folders": [...], "records": n, "changed": n (records whose spl changed), "summary_only": [...]}.
    Raises FloverseError when an episode cannot be drawn again as it was recorded.
    """
    folders, summary_only = evaluation_folders(roots)
    files = {f: {p: read_records(p) for p in sorted(f.glob("episodes*.jsonl"))} for f in folders}
    seeds = {f: _seed(f) for f in folders}
    # every episode needed, by scene, so each scene's maps are built once for all folders
    wanted = defaultdict(set)
    for f, by_file in files.items():
        for records in by_file.values():
            for r in records:
                wanted[r["scene"]].add((seeds[f], r["episode_id"]))
    refs = {}
    for i, scene_name in enumerate(sorted(wanted)):
        refs.update(_scene_references(Path(scenes_dir), scene_name, wanted[scene_name]))
        if progress:
            print(f"[{i + 1}/{len(wanted)}] {scene_name}: {len(wanted[scene_name])} episodes", flush=True)
    changed = total = 0
    for f, by_file in files.items():          # every record checked and re-scored before anything is written
        for records in by_file.values():
            for r in records:
                ep = refs[(seeds[f], r["episode_id"])]
                _check(f, r, ep)
                new = spl(bool(r["success"]), ep["reference"], float(r["path_length"]))
                changed += abs(new - float(r["spl"])) > 1e-9
                total += 1
                r["spl_reference"], r["spl"] = round(ep["reference"], 4), new
    for f, by_file in files.items():
        for path, records in by_file.items():
            atomic_write(path, "".join(json.dumps(r) + "\n" for r in records).encode())
        if (f / "summary.json").is_file():
            summary = json.loads((f / "summary.json").read_text())
            summary["by_goal_type"] = summarize_by([r for rs in by_file.values() for r in rs])
            atomic_write_json(f / "summary.json", summary)
    return {"folders": [str(f) for f in folders], "records": total, "changed": changed,
            "summary_only": [str(f) for f in summary_only]}


def _seed(folder: Path) -> int:
    """The episode seed of an evaluation folder (its run.json; 0, the default, when it has none)."""
    run = folder / "run.json"
    return int(json.loads(run.read_text())["config"].get("seed", 0)) if run.is_file() else 0


def _scene_references(scenes_dir: Path, scene_name: str, wanted) -> dict:
    """{(seed, episode_id): {"reference", "start", "goal", "geodesic"}} for the episodes of one scene.

    Each episode is set up as the evaluation set it up (`episodes.SceneSetup.draw`: drawn, and drawn again
    where the simulator refused its start), so a redrawn episode gets its own reference.
    """
    where = scenes_dir / scene_name
    if not (where / "scene.json").is_file():
        raise FloverseError(f"no scene folder {where}: give --scenes the folder the evaluation ran in")
    scene = load_scene(where)
    groups = defaultdict(list)                                   # (seed, goal type) -> [(episode id, k)]
    for s, eid in sorted(wanted):
        try:
            _, k, goal_type = parse_episode_id(eid)
        except ValueError as e:
            raise FloverseError(str(e)) from None
        groups[s, goal_type].append((eid, k))
    out, maps_of = {}, {}
    for (seed, goal_type), ids in sorted(groups.items()):
        if seed not in maps_of:
            maps_of[seed] = build_level_maps(scene, seed=seed)
        # one goal type cycled over k draws the same episode k as the evaluation's cycle did
        with SceneSetup(scene, maps_of[seed], EvalConfig(goal_types=(goal_type,), seed=seed)) as setup:
            for eid, k in ids:
                ep, reason = setup.draw(k)
                if ep is None:
                    raise EpisodeError(f"episode {eid} cannot be drawn again in {where}: {reason}")
                m = maps_of[seed][ep.level]
                out[(seed, eid)] = {"reference": episode_spl_reference(ep, m.plan_free, m.plan_frame),
                                    "start": ep.start, "goal": ep.goal, "geodesic": ep.geodesic_distance}
    return out


def _check(folder: Path, r: dict, ep: dict) -> None:
    import numpy as np

    same = (np.allclose(r["start"][:2], ep["start"][:2], atol=TOLERANCE)
            and np.allclose(r["goal"], ep["goal"], atol=TOLERANCE) and abs(r["geodesic"] - ep["geodesic"]) < TOLERANCE)
    if not same:
        raise FloverseError(f"{folder}: episode {r['episode_id']} drawn again starts at {ep['start'][:2].round(3)} "
                            f"for goal {ep['goal'].round(3)} ({ep['geodesic']:.3f} m), the record at {r['start'][:2]} "
                            f"for {r['goal']} ({r['geodesic']} m): these are not the scenes it ran in; nothing "
                            "was written")


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m floverse_lite.evaluation.rescore", description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="+", help="evaluation folders, or folders above them")
    p.add_argument("--scenes", required=True, help="the folder of scene folders the evaluations ran in")
    args = p.parse_args(argv)
    try:
        res = rescore(args.folders, args.scenes)
    except (FloverseError, ValueError, OSError) as e:
        print(f"error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    print(f"re-scored {res['records']} records in {len(res['folders'])} folders ({res['changed']} spl values "
          "changed)")
    for f in res["summary_only"]:
        print(f"not re-scored (a summary without records): {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
