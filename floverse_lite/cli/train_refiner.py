"""`train-refiner`: the depth-based refiner alone, on coarse stand-ins (expert plans turned into obstacles)."""
from __future__ import annotations

from .common import add_dataset, add_output, add_seed, add_threads

CHECKPOINT = "refiner.pt"      # the checkpoint train-refiner writes in --out (resumed when it exists)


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
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from .. import validate
    from ..train.refiner import export_refiner, train_refiner

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    out = validate.writable_dir(args.out) / CHECKPOINT
    out = train_refiner(args.data, out, steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed)
    print(f"wrote {out}")
    if args.export:
        export_refiner(out, Path(args.export))
        print(f"weights written to {args.export}")
    return 0
