"""`evaluate`: run an agent under the §6.1 protocol on episodes drawn fresh in a folder of scenes."""
from __future__ import annotations

import math


def register(sub) -> None:
    from ..evaluation.aggregation import AGGREGATIONS

    p = sub.add_parser("evaluate", help="evaluate an agent (a checkpoint or a classical baseline) in scenes")
    p.add_argument("--agent", required=True,
                   help="a checkpoint file written by `train`, or straight, astar-plan, astar-plan-depth, astar-oracle")
    p.add_argument("--scenes", required=True, help="folder of scene folders (episodes are drawn fresh in them)")
    p.add_argument("--out", required=True, help="output folder (rerun the same command to resume)")
    p.add_argument("--goal-types", default="point", help="comma-separated, cycled per scene (default point)")
    p.add_argument("--episodes-per-scene", type=int, default=10, help="episodes per scene (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episodes and of every random choice")
    p.add_argument("--workers", type=int, default=1, help="parallel processes")
    p.add_argument("--batch", type=int, default=8,
                   help="learned agents: episodes per job run in lock-step, one batched inference for all "
                        "(the same records as --batch 1; default 8, measured fastest)")
    p.add_argument("--shard", default="0/1", help="i/N: evaluate every N-th scene starting at i (job arrays)")
    p.add_argument("--resolution", type=int, default=96, help="image width and height, pixels (default 96)")
    p.add_argument("--samples", type=int, default=30, help="sampled trajectories per inference (learned agents)")
    p.add_argument("--aggregation", default="mean", choices=AGGREGATIONS,
                   help="how the samples become one trajectory (learned agents)")
    p.add_argument("--no-refiner", action="store_true", help="learned agents: skip the refiner (w/o refiner)")
    p.add_argument("--goal-position-given", action="store_true",
                   help="object/image goals: also give the goal point (labelled in every output)")
    p.add_argument("--oracle-recovery", action="store_true",
                   help="the released code's fallback along the true shortest path after a collision (labelled)")
    p.add_argument("--no-safety", action="store_true", help="turn the safety mechanism off")
    p.add_argument("--pose-noise", type=float, nargs=2, default=(0.0, 0.0), metavar=("M", "DEG"),
                   help="std of the noise on the pose the agent is given: metres per axis, degrees of yaw")
    p.add_argument("--plan", default="kit", choices=("kit", "paper"), help="floor plan preset the agent gets")
    p.add_argument("--plan-shift", type=float, default=0.0, help="plan shifted along +x, metres")
    p.add_argument("--plan-rotate", type=float, default=0.0, help="plan rotated about its centre, degrees")
    p.add_argument("--plan-scale", type=float, default=1.0, help="plan scaled about its centre")
    p.add_argument("--sweep", nargs=2, default=None, metavar=("NAME", "VALUE"),
                   help="one robustness sweep point (evaluation.sweeps: pose_xy, pose_yaw, plan_shift, plan_rotate, "
                        "plan_scale, plan_preset), set after the options above")
    p.add_argument("--strip", default=None, metavar="EPISODE_ID",
                   help="also write OUT/strip_<id>.png: the views and trajectories of one recorded episode")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="an evaluation's saved RUN/run.json: evaluate with its settings; the options given here "
                        "override them")
    # the parser leaves these None: an option left out takes its value from --config FILE, else from EvalConfig's
    # defaults, which the defaults written above repeat
    p.set_defaults(func=run, **dict.fromkeys(SETTINGS))


# evaluate's options that are fields of the EvalConfig (those a --config FILE holds)
SETTINGS = ("goal_types", "episodes_per_scene", "seed", "resolution", "samples", "aggregation", "no_safety",
            "oracle_recovery", "goal_position_given", "pose_noise", "plan", "plan_shift", "plan_rotate", "plan_scale")


def _given(**values) -> dict:
    """The values that are not None (the options given)."""
    return {k: v for k, v in values.items() if v is not None}


def config_from_args(args):
    """The EvalConfig asked for: --config FILE's (or the defaults), each option given applied over it, then the
    sweep point of --sweep."""
    from dataclasses import replace

    from ..evaluation.runner import EvalConfig

    if getattr(args, "config", None):
        from ..experiments.configs import load_eval_config

        base = load_eval_config(args.config)               # ValueError naming the file: `error:`
    else:
        base = EvalConfig()
    noise = args.pose_noise
    protocol = replace(base.protocol, **_given(
        n_samples=args.samples, aggregation=args.aggregation, oracle_recovery=args.oracle_recovery,
        goal_position_given=args.goal_position_given, safety=None if args.no_safety is None else not args.no_safety,
        pose_noise_xy=None if noise is None else noise[0],
        pose_noise_yaw=None if noise is None else math.radians(noise[1])))
    goals = None if args.goal_types is None else tuple(g.strip() for g in args.goal_types.split(",") if g.strip())
    cfg = replace(base, protocol=protocol, **_given(
        goal_types=goals, episodes_per_scene=args.episodes_per_scene, seed=args.seed, resolution=args.resolution,
        plan=args.plan, plan_shift=args.plan_shift, plan_scale=args.plan_scale,
        plan_rotate=None if args.plan_rotate is None else math.radians(args.plan_rotate)))
    if getattr(args, "sweep", None):
        from ..evaluation.sweeps import sweep_config

        name, value = args.sweep
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"--sweep {name} needs a number, not {value!r}") from None
        cfg = sweep_config(cfg, name, value)          # ValueError naming the sweeps for an unknown one
    return cfg


def shown_labels(labels: dict) -> dict:
    """The labels that differ from their defaults (privileged information, noise, a wrong plan), for the console.

    Each is compared with its own default: `True in (False, 0, 0.0, 1.0)` is true in Python, so a test against
    a list of "default-looking" values hid goal_position_given, oracle_recovery, privileged_map and a 1 m shift.
    """
    from ..evaluation.runner import EvalConfig

    base = EvalConfig()
    defaults = {**base.protocol.labels(), "privileged_map": False, "plan": base.plan, "plan_shift": base.plan_shift,
                "plan_rotate": base.plan_rotate, "plan_scale": base.plan_scale}
    return {k: v for k, v in labels.items()
            if k not in defaults or isinstance(v, bool) != isinstance(defaults[k], bool) or v != defaults[k]}


def run(args) -> int:
    from pathlib import Path

    from ..evaluation.baselines import BASELINES
    from ..evaluation.runner import evaluate

    # bad arguments are ValueErrors: the command line's one `error: ...` line and exit status 2
    try:
        i, n = (int(v) for v in args.shard.split("/"))
    except ValueError:
        raise ValueError(f"--shard must look like i/N (e.g. 0/4), not {args.shard!r}") from None
    cfg = config_from_args(args)
    agent = args.agent
    if agent not in BASELINES:
        if not Path(agent).is_file():
            raise ValueError(f"--agent {agent!r} is neither a baseline ({', '.join(BASELINES)}) nor a checkpoint file")
        from ..evaluation.learned import learned_factory

        agent = learned_factory(agent, refine=not args.no_refiner)
    if args.batch < 1:
        raise ValueError(f"--batch must be >= 1, not {args.batch}")
    summary = evaluate(agent, args.scenes, args.out, cfg, workers=args.workers, shard=(i, n), batch=args.batch)
    labels = shown_labels(summary["labels"])
    print(f"{summary['agent']}: {summary['episodes']} episodes ({summary['not_made']} could not be drawn)"
          + (f"; labels {labels}" if labels else ""))
    for g, s in summary["by_goal_type"].items():
        print(f"  {g:6s} n {s['n']:4d}  SR {100 * s['sr']:5.1f} [{100 * s['sr_ci95'][0]:.1f}, "
              f"{100 * s['sr_ci95'][1]:.1f}]  SPL {100 * s['spl']:5.1f}  collisions {s['collisions_mean']:.2f}"
              f"  failures {s['failures']}")
    if args.strip:
        from ..evaluation.runner import replay_episode
        from ..plots import save_episode_strip

        record, trace, plan = replay_episode(agent, args.scenes, args.strip, cfg)
        png = save_episode_strip(Path(args.out) / f"strip_{args.strip}.png", record, trace, plan)
        print(f"wrote {png}")
    return 0
