"""`develop`: train a variant (the `train` command, resumable) and compare it in closed loop with the bundled
ThreeDiff (data_samples/threediff.pt) on the development apartments (seeds 70000+, never the evaluation set; see
`floverse_lite.evaluation.development`). Writes RUN/dev_report.md and prints it."""
from __future__ import annotations

from .common import (add_batch, add_episodes, add_goal_types, add_protocol, add_resolution, add_workers,
                     goal_types_from_args, protocol_from_args)
from .train import add_arguments as add_train_arguments
from .train import run as train


def register(sub) -> None:
    p = sub.add_parser("develop", help="train a variant and compare it with the bundled planner on the "
                                       "development apartments (closed loop; rerun to resume)")
    add_train_arguments(p)
    trained_with = tuple(a.dest for a in p._actions
                         if a.dest not in ("help", "out", "overwrite", "device"))   # train's own settings
    next(a for a in p._actions if a.dest == "config").help = (
        "a development run's saved RUN/develop_train.json (train with the options it records), or a training run's "
        "RUN/run.json (train with its settings); the options given here override them (default: none)")
    p.add_argument("--checkpoint", default=None,
                   help="evaluate this checkpoint as the variant, without training (default: train "
                        "OUT/checkpoint.pt)")
    p.add_argument("--dev-scenes", default=None,
                   help="development scene folder (default: OUT/../dev_scenes; the apartments are "
                        "generated there when missing); evaluation apartments (seeds 50000-50039) are refused")
    p.add_argument("--dev-n", type=int, default=20,
                   help="development apartments generated (the missing ones), seeds 70000 on (default "
                        "%(default)s); every scene of the folder is evaluated")
    add_episodes(p, "episodes per scene and goal type", default=2)
    add_goal_types(p, "each evaluated apart")
    p.add_argument("--baseline", default=None,
                   help="checkpoint compared against (default: the bundled ThreeDiff, "
                        "data_samples/threediff.pt); its records are cached in OUT/../dev_eval/ and reused by every "
                        "variant")
    p.add_argument("--eval-seed", type=int, default=0,
                   help="seed of the development episodes and the agents' sampling (default %(default)s; --seed "
                        "seeds the training)")
    add_protocol(p)
    add_resolution(p)
    add_batch(p)
    add_workers(p, "parallel evaluation processes")
    p.set_defaults(func=run, train_options=trained_with)


def run(args) -> int:
    import json
    from pathlib import Path

    from .. import validate
    from ..evaluation.development import (check_not_evaluation, develop_scenes, development_report,
                                             run_development)
    from ..evaluation.runner import EvalConfig
    from ..fileio import atomic_write
    from ..samples import THREEDIFF_CHECKPOINT

    options_from_config_file(args)
    out = Path(args.out)
    baseline = Path(args.baseline) if args.baseline else THREEDIFF_CHECKPOINT
    if not baseline.is_file():
        raise ValueError(f"--baseline {baseline} is not a checkpoint file")
    for flag, v in (("--batch", args.batch), ("--workers", args.workers), ("--dev-n", args.dev_n)):
        validate.positive_int(flag, v)
    cfg = EvalConfig(goal_types=goal_types_from_args(args),
                     episodes_per_scene=args.episodes_per_scene, seed=args.eval_seed, resolution=args.resolution,
                     protocol=protocol_from_args(args))
    scenes = Path(args.dev_scenes) if args.dev_scenes else out.parent / "dev_scenes"
    if args.dev_scenes is None or not any(scenes.glob("*/scene.json")):
        develop_scenes(scenes, args.dev_n, progress=True)      # only the missing ones are written
    check_not_evaluation(scenes)                    # before any training: the evaluation set is never used here
    if args.checkpoint:
        variant = Path(args.checkpoint)
        if not variant.is_file():
            raise ValueError(f"--checkpoint {variant} is not a checkpoint file")
    else:
        variant = out / "checkpoint.pt"
        # train resumes by itself; a finished run with the same options is not even re-prepared
        done = out / "develop_train.json"
        if not (variant.is_file() and done.is_file() and json.loads(done.read_text()) == train_options(args)):
            train(args)
            atomic_write(done, json.dumps(train_options(args), indent=1).encode())
    result = run_development(variant, baseline, scenes, out / "dev_eval", out.parent / "dev_eval", cfg,
                             variant_name=out.name, workers=args.workers, batch=args.batch,
                             overwrite=args.overwrite, device=args.device)
    report = development_report(result, title=f"Development apartments ({scenes})")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "dev_report.md", report.encode())
    print(report)
    print(f"wrote {out / 'dev_report.md'}")
    return 0


def options_from_config_file(args) -> None:
    """With --config RUN/develop_train.json, train's options left out (None) take the values it records, its
    "config" included (a training run's run.json, or none); a training run's run.json goes to `train` as it is."""
    if not args.config:
        return
    from ..experiments.configs import TRAIN_FORMAT, config_kind, load_develop_options

    if config_kind(args.config) == TRAIN_FORMAT:
        return
    saved = load_develop_options(args.config, args.train_options)     # ValueError naming the file: `error:`
    for k in args.train_options:
        if k == "config" or getattr(args, k) is None:
            setattr(args, k, saved.get(k))


def train_options(args) -> dict:
    """The options of `train` given to this run (what its finished checkpoint was trained with)."""
    return {k: getattr(args, k) for k in args.train_options}
