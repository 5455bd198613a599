"""`distill`: a few-step student of a planner, from the teacher's closed-loop conditions in training apartments."""
from __future__ import annotations

from .common import add_batch, add_goal_types, add_output, add_scenes, add_seed, add_threads, goal_types_from_args

CONDITIONS = "conditions.npz"     # the teacher's recorded conditions in --out (reused by a rerun)


def register(sub) -> None:
    # the defaults are DistillConfig()'s (tested), spelled out so that the command line starts without torch
    p = sub.add_parser("distill", help="distil a planner into a student that samples in a few DDIM steps",
                       description="Run the teacher planner in closed loop in training apartments (the kit's "
                                   "sampling; half the scenes with the mean, half with the seen check, swapped in "
                                   "every second pass of --seeds), record "
                                   "every condition its U-Net is asked about, then train a copy of its U-Net to "
                                   "reach in K DDIM steps where the teacher's 10 DDIM steps reach from the same "
                                   "noise (floverse_lite/train/distill.py). Writes OUT/checkpoint.pt (sample it "
                                   "with --sampler ddim --denoise-steps K), OUT/log.csv and OUT/" + CONDITIONS +
                                   " (a rerun with the same OUT reuses the conditions and trains afresh).")
    p.add_argument("--teacher", default=None,
                   help="the planner checkpoint to distil (default: the bundled ThreeDiff)")
    add_scenes(p, "folder of training apartments the teacher runs in (never the development apartments, "
                  "seeds 70000+, which judge the student, nor the evaluation ones)")
    add_output(p, f"the student's checkpoint.pt and log.csv, and the teacher's {CONDITIONS}")
    p.add_argument("--denoise-steps", type=int, default=2, metavar="K",
                   help="the student's DDIM steps, a divisor of the teacher's trained steps below them "
                        "(DistillConfig.denoise_steps; default %(default)s)")
    p.add_argument("--episodes-per-scene", type=int, default=6, metavar="N",
                   help="teacher episodes per apartment (default %(default)s)")
    add_goal_types(p, "the teacher's episodes")
    p.add_argument("--noises", type=int, default=16,
                   help="initial noises per recorded condition (default %(default)s)")
    p.add_argument("--steps", type=int, default=4000, help="optimiser steps (default %(default)s)")
    p.add_argument("--batch-size", type=int, default=128,
                   help="(condition, noise) rows per optimiser step (default %(default)s)")
    p.add_argument("--lr", type=float, default=3e-4,
                   help="AdamW learning rate, cosine-annealed (default %(default)s)")
    p.add_argument("--seeds", default="0,1", metavar="S,S,...",
                   help="one pass of teacher episodes per seed; in the j-th pass the aggregations of the scenes "
                        "swap when j is odd, so every scene is run with both (default %(default)s)")
    add_batch(p)
    add_seed(p, "the held-out conditions, the noises and the batches")
    add_threads(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import validate
    from ..evaluation.conditions import closed_loop_conditions
    from ..evaluation.protocol import ProtocolConfig
    from ..evaluation.runner import EvalConfig
    from ..fileio import atomic_save_npz
    from ..models.checkpoint import peek
    from ..samples import THREEDIFF_CHECKPOINT
    from ..train.distill import DistillConfig, check_student_steps, distill

    import numpy as np
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    config = DistillConfig(denoise_steps=args.denoise_steps, noises=args.noises, steps=args.steps,
                           batch_size=args.batch_size, lr=args.lr, seed=args.seed)   # refused before any episode
    seeds = _seeds(args.seeds)
    teacher = args.teacher or str(THREEDIFF_CHECKPOINT)
    check_student_steps(config.denoise_steps, int(peek(teacher).config.get("diffusion_steps", 10)))
    out = validate.writable_dir(args.out)
    path = out / CONDITIONS
    if path.is_file():
        conds = np.load(path, allow_pickle=False)["cond"]
        print(f"{len(conds)} conditions read from {path}")
    else:
        conds = []
        for j, seed in enumerate(seeds):
            cfg = EvalConfig(goal_types=goal_types_from_args(args), episodes_per_scene=args.episodes_per_scene,
                             seed=seed, protocol=ProtocolConfig())
            conds.append(closed_loop_conditions(teacher, args.scenes, cfg, aggregations=("mean", "seen"), rotate=j,
                                                batch=args.batch))
        conds = np.concatenate(conds)
        atomic_save_npz(path, cond=conds)
        print(f"{len(conds)} conditions recorded to {path}")
    result = distill(teacher, conds, out, config)
    print(f"wrote {result['checkpoint']} ({config.denoise_steps} DDIM steps; held-out RMS distance to the "
          f"teacher's 10 steps {result['held_rmse']:.3f} m) in {result['seconds'] / 60:.1f} min")
    return 0


def _seeds(text: str) -> list[int]:
    """`--seeds` as a list of whole numbers >= 0 (ValueError naming the option otherwise)."""
    from .. import validate

    try:
        seeds = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--seeds must be whole numbers separated by commas, e.g. 0,1; not {text!r}") from None
    if not seeds:
        raise ValueError("--seeds needs at least one seed")
    return [validate.seed("--seeds", v) for v in seeds]
