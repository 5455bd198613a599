"""`dagger`: one DAgger round: the planner's own closed-loop states in the train split, labelled by the A* expert."""
from __future__ import annotations

from .common import (add_batch, add_dataset, add_device, add_episodes, add_overwrite, add_protocol, add_scenes, add_seed,
                     add_shard, protocol_from_args)


def register(sub) -> None:
    p = sub.add_parser("dagger", help="one DAgger round: run a planner in the train split under the §6.1 protocol, "
                                      "label the states it visits with the A* expert (rerun to resume)")
    add_dataset(p, writes="DATA/scenes/<scene>/dagger_<K>/<episode_id>.npz and DATA/dagger_<K>.json "
                                 "(where `train --dagger K` reads them)")
    add_scenes(p, "the folder of scene folders the dataset was collected from")
    p.add_argument("--checkpoint", required=True, help="the planner to run (a `train` checkpoint)")
    p.add_argument("--round", type=int, required=True, help="round number K >= 1: writes the dagger_<K> files")
    p.add_argument("--per-episode", type=int, default=8,
                   help="visited states labelled per episode (default %(default)s)")
    p.add_argument("--contact-share", type=float, default=0.5,
                   help="fraction in [0, 1] of them taken right after a collision, where the safety mechanism "
                        "left the agent (default %(default)s)")
    add_batch(p)
    add_device(p)
    add_episodes(p, "only the first N train episodes of each scene (default: all)")
    add_protocol(p)
    add_shard(p, "train scene")
    add_overwrite(p)
    add_seed(p, "the states kept per episode and the planner's sampling noise")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..evaluation.dagger import dagger_round

    r = dagger_round(args.data, args.scenes, args.checkpoint, args.round, args.per_episode, args.contact_share,
                     args.batch, args.seed, protocol_from_args(args), args.episodes_per_scene,
                     shard=args.shard, overwrite=args.overwrite, device=args.device)
    sr = "n/a" if r["success_rate"] is None else f"{r['success_rate']}%"
    print(f"round {r['round']}: {r['episodes']} train episodes, planner SR {sr}; "
          f"{r['visited']} states visited ({r['visited_contact']} after a collision), {r['kept']} labelled "
          f"({r['kept_contact']} after a collision); wrote {args.data}/dagger_{r['round']}.json")
    return 0
