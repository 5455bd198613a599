"""`train-refiner`: the depth-based refiner alone, on coarse stand-ins (expert plans turned into obstacles)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("train-refiner", help="train the refiner alone on stand-in coarse plans (no planner needed)",
                       description="Train the refiner of §5.2 on the train split of a dataset, with the expert "
                                   "rotated towards obstacles as its coarse input (floverse_lite/train/refiner.py). "
                                   "Rerun the same command to resume.")
    p.add_argument("--data", required=True, help="dataset folder written by `collect`")
    p.add_argument("--out", required=True, help="checkpoint to write (.pt; resumed when it exists)")
    p.add_argument("--steps", type=int, default=600, help="optimiser steps in all (default 600)")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3, help="AdamW learning rate, cosine-annealed (default 1e-3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads (default torch's; 1 is fastest on a busy machine)")
    p.add_argument("--export", default=None, help="also write the weights alone (no optimiser) to this path")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..train.refiner import export_refiner, train_refiner

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    out = train_refiner(args.data, args.out, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                        seed=args.seed)
    if args.export:
        export_refiner(out, args.export)
        print(f"weights written to {args.export}")
    return 0
