"""`collect`: expert episodes with RGB-D for a folder of scenes (the dataset)."""
from __future__ import annotations

from .common import (add_episodes, add_goal_types, add_output, add_overwrite, add_resolution, add_scenes, add_seed,
                     add_shard, add_workers, goal_types_from_args)


def register(sub) -> None:
    p = sub.add_parser("collect", help="expert episodes with RGB-D for a folder of scenes (the dataset)")
    add_scenes(p)
    add_episodes(p, "expert episodes per scene", required=True)
    add_output(p, "the dataset (DATA of `train`, `recovery`, `dagger`); rerun the same command to resume")
    add_overwrite(p)
    add_resolution(p)
    add_goal_types(p, "cycled per scene")
    add_workers(p, "parallel processes, one scene each")
    add_shard(p, "scene")
    add_seed(p, "every random choice: episodes, starts, goals")
    p.add_argument("--margin", type=float, default=0.10,
                   help="expert clearance margin beyond the agent radius, metres (0 = plain shortest path; "
                        "default %(default)s)")
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from .. import validate
    from ..data.collect import CollectConfig, collect
    from ..data.episodes import EpisodeConfig

    # every number is checked here under its flag's name (the library checks them again, by field name)
    validate.positive_int("--episodes-per-scene", args.episodes_per_scene)
    validate.image_size("--resolution", args.resolution)
    validate.positive_int("--workers", args.workers)
    validate.seed("--seed", args.seed)
    validate.finite("--margin", args.margin, minimum=0.0)
    goal_types = goal_types_from_args(args)
    cfg = CollectConfig(episodes_per_scene=args.episodes_per_scene, goal_types=goal_types,
                        resolution=args.resolution, seed=args.seed,
                        episode=replace(EpisodeConfig(), margin=args.margin))
    summary = collect(args.scenes, args.out, cfg, workers=args.workers, shard=args.shard,
                      overwrite=args.overwrite)
    by = ", ".join(f"{k} {v}" for k, v in summary["by_type"].items())
    print(f"{summary['scenes']} scenes, {summary['episodes']} episodes ({by}), {summary['frames']} frames; "
          f"{summary['failed']} episodes could not be made (see report.json in each scene folder)")
    for e in summary["errors"]:
        print(f"skipped scene {e}")
    for note in summary.get("notes", []):
        print(note)
    return 0
