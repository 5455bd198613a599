"""`train`: train the ThreeDiff planner on a collected dataset, then with `--refiner` planner and refiner jointly
(paper §5.3; see `floverse_lite.train.trainer`)."""
from __future__ import annotations

from .common import add_dataset, add_output, add_overwrite, add_seed, add_threads


def register(sub) -> None:
    p = sub.add_parser("train", help="train the ThreeDiff planner on a collected dataset (rerun to resume)")
    add_arguments(p)
    p.set_defaults(func=run)


def add_arguments(p) -> None:
    """train's options on parser `p` (the `develop` command takes them too)."""
    add_dataset(p)
    add_output(p, "the run's checkpoint.pt and log.csv (rerun the same command to resume)")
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
    p.add_argument("--recovery", action="store_true",
                   help="add the dataset's recovery samples, DATA/scenes/<scene>/recovery/ (made by "
                        "`python -m floverse_lite recovery`)")
    p.add_argument("--dagger", type=int, default=0, metavar="K",
                   help="add the dataset's DAgger rounds 1..K, DATA/scenes/<scene>/dagger_<k>/ (made by "
                        "`python -m floverse_lite dagger`; default %(default)s: none)")
    p.add_argument("--dagger-path", default="walked", choices=("walked", "none"),
                   help="a DAgger state's walked-path input: its own (walked), or none (the current position "
                        "repeated), as the round-1 planner (README, the second recipe) was trained; default "
                        "%(default)s")
    p.add_argument("--refiner", action="store_true",
                   help="then train planner and refiner jointly (§5.3; the refiner is stored in the checkpoint)")
    p.add_argument("--refiner-steps", type=int, default=300,
                   help="joint-stage steps after --steps, with --refiner (default %(default)s)")
    p.add_argument("--refiner-standin", type=float, default=0.0,
                   help="fraction in [0, 1] of joint-stage rows whose coarse plan is the stand-in (the expert "
                        "turned towards an obstacle) instead of the planner's own; default %(default)s, the paper")
    add_seed(p, "the weights' initialisation, the sample order and the diffusion noise")


def run(args) -> int:
    from ..models.planner import PlannerConfig
    from ..train.trainer import TrainConfig, train

    kw = {"modalities": tuple(m.strip() for m in args.modalities.split(",") if m.strip())}
    if args.plan_view:
        kw["plan_view"] = args.plan_view
    config = PlannerConfig.named(args.size, **kw).with_options(args.planner_options)   # ValueError: `error:`
    tc = TrainConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr, eval_every=args.eval_every,
                     max_episodes=args.max_episodes, seed=args.seed, threads=args.threads,
                     recovery=args.recovery, dagger=args.dagger, dagger_path=args.dagger_path,
                     refiner_steps=args.refiner_steps if args.refiner else 0, refiner_standin=args.refiner_standin)
    r = train(args.data, args.out, config, tc, overwrite=args.overwrite)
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
