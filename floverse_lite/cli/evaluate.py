"""`evaluate`: run an agent under the §6.1 protocol on episodes drawn fresh in a folder of scenes."""
from __future__ import annotations

import math

from .common import (add_batch, add_config_file, add_device, add_episodes, add_goal_types, add_output, add_overwrite,
                     add_plan, add_protocol, add_resolution, add_scenes, add_seed, add_shard, add_workers,
                     goal_types_from_args, protocol_from_args)


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate an agent (a checkpoint or a classical baseline) in scenes",
                       description="Run an agent under the §6.1 protocol on episodes drawn fresh in a folder of "
                                   "scenes; prints SR and SPL per goal type in percent (95% interval of SR in "
                                   "brackets) and writes OUT/episodes.jsonl and OUT/summary.json (fractions).")
    p.add_argument("--agent", required=True,
                   help="a checkpoint file written by `train`, or straight, astar-plan, astar-plan-depth, astar-oracle "
                        "(these need --goal-position-given for object and image goals), or the search agents "
                        "explorer, astar-plan-depth-trust (object goals with a privileged detector, the "
                        "simulator's segmentation; image goals by ORB matching)")
    add_scenes(p, "folder of scene folders (episodes are drawn fresh in them)")
    add_output(p, "the run's records (rerun the same command to resume)")
    add_overwrite(p)
    add_goal_types(p, "cycled per scene", default="point")
    add_episodes(p, "episodes per scene (sequences per scene with --sequence)", default=10)
    p.add_argument("--sequence", type=int, default=None, metavar="K",
                   help="episodes of K goals each in one apartment, GOAT-Bench's setting (evaluation.sequences: "
                        "the goal types of --goal-types in turn, each goal from where the last ended, the "
                        "agent's memory kept; records per goal; default: single goals)")
    add_seed(p, "the episodes and of every random choice: the agents' sampling, the pose noise")
    add_workers(p)
    add_batch(p)
    add_device(p)
    add_shard(p, "scene")
    add_resolution(p)
    add_protocol(p, conditions=True)
    p.add_argument("--no-refiner", action="store_true", help="learned agents: skip the refiner (w/o refiner)")
    add_plan(p)
    p.add_argument("--plan-shift", type=float, default=0.0,
                   help="plan shifted along +x, metres (default %(default)s)")
    p.add_argument("--plan-rotate", type=float, default=0.0,
                   help="plan rotated about its centre, degrees (the library's plan_rotate holds radians; "
                        "default %(default)s)")
    p.add_argument("--plan-scale", type=float, default=1.0,
                   help="plan scaled about its centre, a factor (default %(default)s)")
    p.add_argument("--sweep", nargs=2, default=None, metavar=("NAME", "VALUE"),
                   help="one robustness sweep point, set after the options above (evaluation.sweeps, VALUE in the "
                        "sweep's unit: pose_xy m, pose_yaw degrees, plan_shift m, plan_rotate degrees, plan_scale "
                        "a factor, plan_preset 0 kit / 1 paper; default: none)")
    p.add_argument("--strip", default=None, metavar="EPISODE_ID",
                   help="also write OUT/strip_<id>.png: the views and trajectories of one recorded episode "
                        "(default: none)")
    add_config_file(p, "an evaluation's saved RUN/run.json: evaluate with its settings", SETTINGS)
    p.set_defaults(func=run)


# evaluate's options that are fields of the EvalConfig (those a --config FILE holds)
SETTINGS = ("goal_types", "episodes_per_scene", "sequence", "seed", "resolution", "samples", "sampler",
            "denoise_steps",
            "max_steps", "aggregation",
            "no_safety", "oracle_recovery", "goal_position_given", "pose_noise", "plan", "plan_shift",
            "plan_rotate", "plan_scale")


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
    goals = None if args.goal_types is None else goal_types_from_args(args)
    cfg = replace(base, protocol=protocol_from_args(args, base.protocol), **_given(
        goal_types=goals, episodes_per_scene=args.episodes_per_scene, sequence=getattr(args, "sequence", None),
        seed=args.seed, resolution=args.resolution,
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
    cfg = config_from_args(args)
    agent = args.agent
    if agent not in BASELINES:
        if not Path(agent).is_file():
            raise ValueError(f"--agent {agent!r} is neither a baseline ({', '.join(BASELINES)}) nor a checkpoint file")
        from ..evaluation.learned import learned_factory

        agent = learned_factory(agent, refine=not args.no_refiner, device=args.device)
    if args.batch < 1:
        raise ValueError(f"--batch must be >= 1, not {args.batch}")
    summary = evaluate(agent, args.scenes, args.out, cfg, workers=args.workers, shard=args.shard, batch=args.batch,
                       overwrite=args.overwrite)
    labels = shown_labels(summary["labels"])
    what = (f"{summary['sequences']['sequences']['n']} sequences, {summary['episodes']} goals"
            if "sequences" in summary else f"{summary['episodes']} episodes")
    print(f"{summary['agent']}: {what} ({summary['not_made']} could not be drawn)"
          + (f"; labels {labels}" if labels else ""))
    for g, s in summary["by_goal_type"].items():
        print(f"  {g:6s} n {s['n']:4d}  SR {100 * s['sr']:5.1f} [{100 * s['sr_ci95'][0]:.1f}, "
              f"{100 * s['sr_ci95'][1]:.1f}]  SPL {100 * s['spl']:5.1f}  collisions {s['collisions_mean']:.2f}"
              f"  failures {s['failures']}")
    if "sequences" in summary:
        q = summary["sequences"]["sequences"]
        print(f"  sequences n {q['n']}: every goal reached in {100 * q['all_reached']:.1f} %, "
              f"{100 * q['goals_reached']:.1f} % of a sequence's goals on average")
    if args.strip:
        from ..evaluation.runner import replay_episode
        from ..plots import save_episode_strip

        record, trace, plan = replay_episode(agent, args.scenes, args.strip, cfg)
        png = save_episode_strip(Path(args.out) / f"strip_{args.strip}.png", record, trace, plan)
        print(f"wrote {png}")
    return 0
