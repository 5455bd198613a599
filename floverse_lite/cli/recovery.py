"""`recovery`: add recovery samples (perturbed poses, re-planned expert targets) to a dataset's train split."""
from __future__ import annotations

from .common import add_dataset, add_scenes, add_seed


def register(sub) -> None:
    p = sub.add_parser("recovery", help="add recovery samples (perturbed poses, A* re-planned targets) to a dataset")
    add_dataset(p, writes="DATA/scenes/<scene>/recovery/<episode_id>.npz (where `train --recovery` reads "
                                 "them)")
    add_scenes(p, "the folder of scene folders the dataset was collected from")
    p.add_argument("--per-episode", type=int, default=4,
                   help="recovery samples per train episode (default %(default)s)")
    p.add_argument("--position-sigma", type=float, default=0.3,
                   help="std of the position perturbation, metres per axis (default %(default)s)")
    p.add_argument("--yaw-range", type=float, default=60.0,
                   help="heading perturbation, degrees, uniform in +-range (default %(default)s)")
    p.add_argument("--contact-share", type=float, default=0.0,
                   help="fraction in [0, 1] of samples drawn next to an obstacle after a blocked move, facing the "
                        "goal or the obstacle (the state the safety mechanism leaves an agent in; default "
                        "%(default)s)")
    add_seed(p, "the perturbations (with each episode's id)")
    p.set_defaults(func=run)


def run(args) -> int:
    import math

    from ..data.recovery import add_recovery

    r = add_recovery(args.data, args.scenes, args.per_episode, args.seed, args.position_sigma,
                     math.radians(args.yaw_range), contact_share=args.contact_share)
    print(f"{r['samples']} recovery samples in {r['scenes']} train scenes "
          f"({r['episodes_without']} episodes got none)")
    return 0
