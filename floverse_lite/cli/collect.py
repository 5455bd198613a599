"""`collect`: expert episodes with RGB-D for a folder of scenes (the dataset)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("collect", help="expert episodes with RGB-D for a folder of scenes (the dataset)")
    p.add_argument("--scenes", required=True, help="folder of scene folders")
    p.add_argument("--episodes-per-scene", type=int, required=True, help="episodes per scene")
    p.add_argument("--out", required=True, help="dataset folder to write (rerun the same command to resume)")
    p.add_argument("--overwrite", action="store_true", help="clear this folder's earlier results first")
    p.add_argument("--resolution", type=int, default=96, help="image width and height, pixels (default 96)")
    p.add_argument("--goal-types", default="point,object,image", help="comma-separated, cycled per scene")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (one scene each)")
    p.add_argument("--shard", default="0/1", help="i/N: collect every N-th scene starting at i (job arrays)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    p.add_argument("--margin", type=float, default=0.10,
                   help="expert clearance margin beyond the agent radius, m (0 = plain shortest path)")
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from .. import validate
    from ..data.collect import CollectConfig, collect
    from ..data.episodes import EpisodeConfig
    from ..sim.episode import GOAL_TYPES

    try:
        i, n = (int(v) for v in args.shard.split("/"))
    except ValueError:
        raise ValueError(f"--shard must look like i/N (e.g. 0/4), not {args.shard!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"--shard i/N needs N >= 1 and 0 <= i < N, not {args.shard!r}")
    # every number is checked here under its flag's name (the library checks them again, by field name)
    validate.positive_int("--episodes-per-scene", args.episodes_per_scene)
    validate.image_size("--resolution", args.resolution)
    validate.positive_int("--workers", args.workers)
    validate.seed("--seed", args.seed)
    validate.finite("--margin", args.margin, minimum=0.0)
    goal_types = validate.choices("--goal-types", tuple(g.strip() for g in args.goal_types.split(",") if g.strip()),
                                  GOAL_TYPES)
    cfg = CollectConfig(episodes_per_scene=args.episodes_per_scene, goal_types=goal_types,
                        resolution=args.resolution, seed=args.seed,
                        episode=replace(EpisodeConfig(), margin=args.margin))
    summary = collect(args.scenes, args.out, cfg, workers=args.workers, shard=(i, n), overwrite=args.overwrite)
    by = ", ".join(f"{k} {v}" for k, v in summary["by_type"].items())
    print(f"{summary['scenes']} scenes, {summary['episodes']} episodes ({by}), {summary['frames']} frames; "
          f"{summary['failed']} episodes could not be made (see report.json in each scene folder)")
    for e in summary["errors"]:
        print(f"skipped scene {e}")
    for note in summary.get("notes", []):
        print(note)
    return 0
