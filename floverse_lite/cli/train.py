"""`train`: train the ThreeDiff planner on a collected dataset, then with `--refiner` planner and refiner jointly
(paper §5.3; see `floverse_lite.train.trainer`)."""
from __future__ import annotations

from .common import add_config_file, add_dataset, add_device, add_output, add_overwrite, add_seed, add_threads


def register(sub) -> None:
    p = sub.add_parser("train", help="train the ThreeDiff planner on a collected dataset (rerun to resume)")
    add_arguments(p)
    p.set_defaults(func=run)


def add_arguments(p) -> None:
    """train's options on parser `p` (the `develop` command takes them too)."""
    add_dataset(p, required=False, tail="; with --config FILE, default: the one that file names")
    add_output(p, "the run's checkpoint.pt, log.csv and run.json, its resolved settings (rerun the same "
                  "command to resume)")
    add_overwrite(p)
    p.add_argument("--size", default="lite", choices=("lite", "paper"),
                   help="model sizes: lite (PlannerConfig.lite()) or paper (PlannerConfig.paper()); default "
                        "%(default)s")
    from ..models.planviews import PLAN_VIEWS     # numpy only: the CLI starts without torch

    p.add_argument("--plan-view", default=None, choices=PLAN_VIEWS,
                   help="floor-plan view (default: lite route, paper global)")
    p.add_argument("--modalities", default="point,object,image",
                   help="goal modalities trained, comma-separated (one for a single-modality planner; default "
                        "%(default)s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="planner_options",
                   help="a planner config field (models.planner.PlannerConfig), e.g. --set image_size=64 "
                        "--set down_dims=32,64,128 --set obs_rgb=false; repeat for more (default: none)")
    p.add_argument("--steps", type=int, default=2000, help="optimiser steps (default %(default)s)")
    p.add_argument("--batch-size", type=int, default=64,
                   help="samples per optimiser step, over all processes (default %(default)s)")
    p.add_argument("--lr", type=float, default=1e-4,
                   help="AdamW learning rate, cosine-annealed (default %(default)s)")
    p.add_argument("--eval-every", type=int, default=100,
                   help="steps between log rows and checkpoints (default %(default)s)")
    p.add_argument("--max-episodes", type=int, default=None,
                   help="use at most this many training episodes (default: all)")
    add_threads(p)
    add_device(p)
    p.add_argument("--recovery", action="store_true",
                   help="add the dataset's recovery samples, DATA/scenes/<scene>/recovery/ (made by "
                        "`python -m floverse_lite recovery`)")
    p.add_argument("--dagger", type=int, default=0, metavar="K",
                   help="add the dataset's DAgger rounds 1..K, DATA/scenes/<scene>/dagger_<k>/ (made by "
                        "`python -m floverse_lite dagger`; default %(default)s: none)")
    p.add_argument("--dagger-path", default="walked", choices=("walked", "none"),
                   help="a DAgger state's walked-path input: its own (walked), or none (the current position "
                        "repeated), as the round-1 planner (docs/threediff.md) was trained; default "
                        "%(default)s")
    p.add_argument("--refiner", action="store_true",
                   help="then train planner and refiner jointly (§5.3; the refiner is stored in the checkpoint)")
    p.add_argument("--refiner-steps", type=int, default=300,
                   help="joint-stage steps after --steps, with --refiner (default %(default)s)")
    p.add_argument("--refiner-standin", type=float, default=0.0,
                   help="fraction in [0, 1] of joint-stage rows whose coarse plan is the stand-in (the expert "
                        "turned towards an obstacle) instead of the planner's own; default %(default)s, the paper")
    p.add_argument("--init", default=None, metavar="CHECKPOINT",
                   help="start the planner from this planner file's weights, and its configuration (--size, "
                        "--plan-view, --modalities and --set are then the file's, but --set plan_visited=true adds "
                        "the visited channel at zero weights); with --steps 0 the run goes "
                        "straight to the joint stage, e.g. the paper's joint stage behind a bundled planner "
                        "(default: none, a new planner)")
    p.add_argument("--keep-every", type=int, default=0, metavar="N",
                   help="also keep RUN/checkpoint_<step>.pt every N steps of the run (both stages counted; a "
                        "multiple of --eval-every), so closed-loop success can be read per checkpoint "
                        "(default %(default)s: none)")
    add_seed(p, "the weights' initialisation, the sample order and the diffusion noise")
    # an option left out takes its value from --config FILE, else from the configs' defaults
    # (PlannerConfig.named(--size), TrainConfig), which the defaults written above repeat
    add_config_file(p, "a training run's saved RUN/run.json: train with its settings (with --out RUN: resume that "
                       "run)", SETTINGS)


# train's options that are settings of the run (those a --config FILE can hold)
SETTINGS = ("size", "plan_view", "modalities", "planner_options", "steps", "batch_size", "lr", "eval_every",
            "max_episodes", "threads", "recovery", "dagger", "dagger_path", "refiner", "refiner_steps",
            "refiner_standin", "seed", "init", "keep_every")
JOINT_STEPS = 300           # --refiner's joint-stage steps when --refiner-steps is not given


def train_run(args):
    """The run asked for (`experiments.commands.TrainRun`): the settings of --config FILE, or the defaults of
    --size, with every option given on the command line applied over them."""
    from dataclasses import replace

    from ..experiments.commands import TrainRun
    from ..models.planner import PlannerConfig
    from ..train.trainer import TrainConfig

    saved = None
    if args.config:
        from ..experiments.configs import load_train_run

        saved = load_train_run(args.config)                 # ValueError naming the file: `error:`
        if args.size not in (None, saved.planner.name):
            raise ValueError(f"--size {args.size} sets every model size at once, and {args.config} holds a "
                             f"{saved.planner.name} planner; with --config FILE change single planner fields with "
                             "--set KEY=VALUE")
    init = args.init or (saved.train.init if saved else None)
    if init:
        others = [o for o in args.planner_options or () if o.split("=")[0].strip() != "plan_visited"]
        if args.plan_view is not None or others:
            raise ValueError(f"--init {init} starts from that file's planner, configuration included: leave out "
                             "--plan-view and --set (but --set plan_visited=true, which adds the visited channel)")
        from ..models.checkpoint import peek      # torch: only a run that starts from a file reads one

        planner = PlannerConfig.from_dict(peek(init).config)          # CheckpointError naming the file: `error:`
        planner = planner.with_options(args.planner_options or ())
    else:
        planner = saved.planner if saved else PlannerConfig.named(args.size or "lite")
        kw = {} if args.plan_view is None else {"plan_view": args.plan_view}
        if args.modalities is not None:
            kw["modalities"] = tuple(m.strip() for m in args.modalities.split(",") if m.strip())
        planner = replace(planner, **kw).with_options(args.planner_options or ())    # ValueError: `error:`
    given = {k: getattr(args, k) for k in ("steps", "batch_size", "lr", "eval_every", "max_episodes", "seed",
                                           "threads", "recovery", "dagger", "dagger_path", "refiner_standin",
                                           "init", "keep_every")}
    tc = replace(saved.train if saved else TrainConfig(), **{k: v for k, v in given.items() if v is not None})
    if args.refiner or (tc.refiner_steps and args.refiner_steps is not None):
        tc = replace(tc, refiner_steps=args.refiner_steps if args.refiner_steps is not None
                     else tc.refiner_steps or JOINT_STEPS)
    data = args.data or (saved.data if saved else None)
    if data is None:
        raise ValueError("train needs --data (the dataset folder) or --config FILE naming one")
    return TrainRun(str(data), str(args.out), planner, tc)


def run(args) -> int:
    from ..train.trainer import train

    spec = train_run(args)
    r = train(spec.data, spec.out, spec.planner, spec.train, overwrite=args.overwrite,
              device=args.device)                                                      # writes RUN/run.json
    if r.get("rank", 0) == 0:
        joint = ""
        if r["joint_step"]:
            joint = (f" ({r['planner_step']} planner steps, then {r['joint_step']} joint steps with the refiner: "
                     f"last noise {r['refiner_noise']:.4f}, collision {r['refiner_collision']:.4f})")
        print(f"{r['step']} steps{joint} on {r['train_samples']} samples ({r['recovery_samples']} of them recovery "
              f"or DAgger, {r['heldout_samples']} held out) in "
              f"{r['seconds']:.0f} s (+{r['prepare_seconds']:.0f} s preparing samples); wrote {r['checkpoint']} "
              f"and {r['log']}")
    return 0
