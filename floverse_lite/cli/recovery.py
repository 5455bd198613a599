"""`recovery`: add recovery samples (perturbed poses, re-planned expert targets) to a dataset's train split."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("recovery", help="add recovery samples (perturbed poses, A* re-planned targets) to a dataset")
    p.add_argument("--data", required=True, help="dataset folder written by `collect`")
    p.add_argument("--scenes", required=True, help="the scene folders the dataset was collected from")
    p.add_argument("--per-episode", type=int, default=4, help="recovery samples per train episode")
    p.add_argument("--position-sigma", type=float, default=0.3, help="m, position perturbation (per axis)")
    p.add_argument("--yaw-range", type=float, default=60.0, help="degrees, heading perturbation (uniform +-)")
    p.add_argument("--contact-fraction", type=float, default=0.0,
                   help="share of samples drawn next to an obstacle after a blocked move, facing the goal or the "
                        "obstacle (the state the safety mechanism leaves an agent in); default 0")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args) -> int:
    import math

    from ..data.recovery import add_recovery

    r = add_recovery(args.data, args.scenes, args.per_episode, args.seed, args.position_sigma,
                     math.radians(args.yaw_range), contact_fraction=args.contact_fraction)
    print(f"{r['samples']} recovery samples in {r['scenes']} train scenes "
          f"({r['episodes_without']} episodes got none)")
    return 0
