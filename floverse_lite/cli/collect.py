"""`collect`: expert episodes with RGB-D for a folder of scenes (the dataset)."""
from __future__ import annotations

from .common import (add_config_file, add_episodes, add_goal_types, add_output, add_overwrite, add_resolution,
                     add_scenes, add_seed, add_shard, add_workers, goal_types_from_args)


def register(sub) -> None:
    p = sub.add_parser("collect", help="expert episodes with RGB-D for a folder of scenes (the dataset)")
    add_scenes(p)
    add_episodes(p, "expert episodes per scene (needed unless --config FILE gives it; default: none)")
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
    add_config_file(p, "a dataset's saved DATA/dataset.json: collect with its settings (the expert's included)",
                    SETTINGS)
    p.set_defaults(func=run)


# collect's options that are fields of the CollectConfig (those a --config FILE holds)
SETTINGS = ("episodes_per_scene", "resolution", "goal_types", "seed", "margin")


def collect_config_from_args(args):
    """The CollectConfig asked for: --config FILE's (or the defaults), each option given applied over it. Every
    number given is checked under its flag's name (the library checks them again, by field name)."""
    from dataclasses import replace

    from .. import validate
    from ..data.collect import CollectConfig

    if args.config:
        from ..experiments.configs import load_collect_config

        base = load_collect_config(args.config)               # ValueError naming the file: `error:`
    elif args.episodes_per_scene is None:
        raise ValueError("collect needs --episodes-per-scene N (or --config FILE, a dataset.json that gives it)")
    else:
        base = CollectConfig()
    checks = {"episodes_per_scene": ("--episodes-per-scene", validate.positive_int),
              "resolution": ("--resolution", validate.image_size), "seed": ("--seed", validate.seed)}
    given = {}
    for key, (flag, check) in checks.items():
        if getattr(args, key) is not None:
            given[key] = check(flag, getattr(args, key))
    if args.goal_types is not None:
        given["goal_types"] = goal_types_from_args(args)
    episode = base.episode
    if args.margin is not None:
        episode = replace(episode, margin=validate.finite("--margin", args.margin, minimum=0.0))
    return replace(base, episode=episode, **given)


def run(args) -> int:
    from .. import validate
    from ..data.collect import collect

    cfg = collect_config_from_args(args)
    validate.positive_int("--workers", args.workers)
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
