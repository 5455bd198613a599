"""`dagger`: one DAgger round: the planner's own closed-loop states in the train split, labelled by the A* expert."""
from __future__ import annotations

from .common import (add_batch, add_config_file, add_dataset, add_device, add_episodes, add_overwrite, add_protocol,
                     add_scenes, add_seed, add_shard, protocol_from_args)


def register(sub) -> None:
    p = sub.add_parser("dagger", help="one DAgger round: run a planner in the train split under the §6.1 protocol, "
                                      "label the states it visits with the A* expert (rerun to resume)")
    add_dataset(p, writes="DATA/scenes/<scene>/dagger_<K>/<episode_id>.npz and DATA/dagger_<K>.json "
                                 "(where `train --dagger K` reads them)", required=False,
                tail="; with --config FILE, default: the folder that file is in")
    add_scenes(p, "the folder of scene folders the dataset was collected from")
    p.add_argument("--checkpoint", default=None,
                   help="the planner to run (a `train` checkpoint; needed unless --config FILE names it; default: "
                        "none)")
    p.add_argument("--round", type=int, default=None,
                   help="round number K >= 1: writes the dagger_<K> files (needed unless --config FILE gives it; "
                        "default: none)")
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
    add_config_file(p, "a round's saved DATA/dagger_<K>.json: run a round with its settings (checkpoint, round, "
                       "--per-episode, --contact-share, protocol, seed) into the dataset that file is in", SETTINGS)
    p.set_defaults(func=run)


# dagger's options that are settings of the round (those a --config FILE holds)
SETTINGS = ("per_episode", "contact_share", "samples", "max_steps", "seed")


def dagger_run(args):
    """The round asked for (`experiments.commands.DaggerRun`): the settings of --config FILE, or the defaults,
    with every option given on the command line applied over them."""
    from dataclasses import replace

    from ..experiments.commands import DaggerRun

    if args.config:
        from ..experiments.configs import load_dagger_run

        # ValueError naming the file (`error:`), also when its checkpoint changed and no other is given
        saved = load_dagger_run(args.config, check_checkpoint=args.checkpoint is None)
    else:
        for flag, v in (("--data", args.data), ("--checkpoint", args.checkpoint), ("--round", args.round)):
            if v is None:
                raise ValueError(f"dagger needs {flag} (or --config FILE, a round's dagger_<K>.json)")
        saved = DaggerRun(data=args.data, checkpoint=args.checkpoint, round=args.round)
    given = {k: getattr(args, k) for k in ("data", "checkpoint", "round", "per_episode", "contact_share", "seed")}
    return replace(saved, protocol=protocol_from_args(args, saved.protocol),
                   **{k: v for k, v in given.items() if v is not None})


def run(args) -> int:
    from ..evaluation.dagger import dagger_round

    spec = dagger_run(args)
    r = dagger_round(spec.data, args.scenes, spec.checkpoint, spec.round, spec.per_episode, spec.contact_share,
                     args.batch, spec.seed, spec.protocol, args.episodes_per_scene,
                     shard=args.shard, overwrite=args.overwrite, device=args.device)
    sr = "n/a" if r["success_rate"] is None else f"{r['success_rate']}%"
    print(f"round {r['round']}: {r['episodes']} train episodes, planner SR {sr}; "
          f"{r['visited']} states visited ({r['visited_contact']} after a collision), {r['kept']} labelled "
          f"({r['kept_contact']} after a collision); wrote {spec.data}/dagger_{r['round']}.json")
    return 0
