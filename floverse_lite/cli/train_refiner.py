"""`train-refiner`: the depth-based refiner alone, on coarse stand-ins (expert plans turned into obstacles), or
behind a frozen planner on that planner's own plans (`--planner`, `train.own_plans`)."""
from __future__ import annotations

from .common import add_dataset, add_output, add_seed, add_threads

CHECKPOINT = "refiner.pt"      # the checkpoint train-refiner writes in --out (resumed when it exists)
PLANS = "plans.npz"            # with --planner: the frozen planner's plans and the maps, made once and reused


def register(sub) -> None:
    p = sub.add_parser("train-refiner", help="train the refiner alone on stand-in coarse plans (no planner needed)",
                       description="Train the refiner of §5.2 on the train split of a dataset, with the expert "
                                   "rotated towards obstacles as its coarse input (floverse_lite/train/refiner.py). "
                                   f"Writes OUT/{CHECKPOINT}; rerun the same command to resume.")
    add_dataset(p)
    add_output(p, f"the run's {CHECKPOINT}, weights with optimiser state (resumed when it exists)")
    p.add_argument("--steps", type=int, default=600, help="optimiser steps in all (default %(default)s)")
    p.add_argument("--batch-size", type=int, default=64, help="samples per optimiser step (default %(default)s)")
    p.add_argument("--lr", type=float, default=1e-3,
                   help="AdamW learning rate, cosine-annealed (default %(default)s)")
    add_seed(p, "the weights' initialisation, the sample order, the stand-ins and the diffusion noise")
    add_threads(p)
    p.add_argument("--export", default=None, metavar="FILE",
                   help="also write the weights alone (no optimiser state) to this .pt file, to ship "
                        "(default: none)")
    q = p.add_argument_group("behind a frozen planner (train.own_plans)")
    q.add_argument("--planner", default=None, metavar="CHECKPOINT",
                   help="train on this planner's own plans at the dataset's states instead of stand-ins; writes "
                        f"OUT/{PLANS} once, then snapshots OUT/refiner_<step>.pt (default: none, stand-ins)")
    q.add_argument("--scenes", default=None,
                   help="with --planner: the scene folders the dataset was collected from (a memory map renders "
                        "the DAgger episodes' inference poses again; default: none)")
    q.add_argument("--dagger", type=int, default=0, metavar="K",
                   help="with --planner: add the states of DAgger rounds 1..K (default %(default)s)")
    q.add_argument("--sdf", choices=("frame", "memory"), default="frame",
                   help="the refiner's map: the current depth frame (the paper) or the episode's depth memory "
                        "(the kit's variant, models.memory; default %(default)s)")
    q.add_argument("--coarse", choices=("sample", "mean"), default="sample",
                   help="with --planner: refine each of the planner's plans, or their mean (the trajectory the "
                        "paper's protocol executes; RefinerConfig.coarse; default %(default)s)")
    q.add_argument("--residual", action="store_true",
                   help="with --planner: denoise the correction to the coarse plan, not the plan itself "
                        "(RefinerConfig.residual; default: off, the paper's)")
    q.add_argument("--plans", type=int, default=4, help="with --planner: plans drawn per state (default %(default)s)")
    q.add_argument("--snapshot-every", type=int, default=500,
                   help="with --planner: steps between snapshots (default %(default)s)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from .. import validate
    from ..train.refiner import export_refiner, train_refiner

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    if args.planner or args.sdf != "frame" or args.coarse != "sample" or args.residual:
        return _behind_planner(args)
    out = validate.writable_dir(args.out) / CHECKPOINT
    out = train_refiner(args.data, out, steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed)
    print(f"wrote {out}")
    if args.export:
        export_refiner(out, Path(args.export))
        print(f"weights written to {args.export}")
    return 0


def _behind_planner(args) -> int:
    from pathlib import Path

    from .. import validate
    from ..models.refiner import RefinerConfig
    from ..train.own_plans import own_plan_arrays, train_on_plans

    if not args.planner:
        raise ValueError("--sdf, --coarse and --residual train behind a planner: give --planner CHECKPOINT")
    validate.positive_int("--plans", args.plans)
    validate.positive_int("--snapshot-every", args.snapshot_every)
    if args.dagger < 0:
        raise ValueError(f"--dagger must be >= 0, got {args.dagger}")
    if args.sdf == "memory" and args.dagger and not args.scenes:
        raise ValueError("--sdf memory with --dagger renders the DAgger episodes again: give --scenes DIR")
    out = validate.writable_dir(args.out)
    kw = {"coarse": args.coarse, "residual": args.residual}
    config = RefinerConfig.memory(**kw) if args.sdf == "memory" else RefinerConfig(**kw)
    plans = own_plan_arrays(args.data, args.scenes, args.planner, config, out / PLANS, n=args.plans,
                            dagger=args.dagger, seed=args.seed)
    saved = train_on_plans(plans, out, config, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                           seed=args.seed, snapshot_every=args.snapshot_every)
    print(f"wrote {len(saved)} snapshots to {out}: {', '.join(Path(s).name for s in saved)}")
    return 0
