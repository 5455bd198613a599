"""`dagger`: one DAgger round: the planner's own closed-loop states in the train split, labelled by the A* expert."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("dagger", help="one DAgger round: run a planner in the train split under the §6.1 protocol, "
                                      "label the states it visits with the A* expert (rerun to resume)")
    p.add_argument("--data", required=True, help="dataset folder written by `collect`")
    p.add_argument("--scenes", required=True, help="the scene folders the dataset was collected from")
    p.add_argument("--checkpoint", required=True, help="the planner to run (a `train` checkpoint)")
    p.add_argument("--round", type=int, required=True, help="round number K >= 1: writes dagger_<K>/ files")
    p.add_argument("--per-episode", type=int, default=8, help="visited states labelled per episode (default 8)")
    p.add_argument("--contact-share", type=float, default=0.5,
                   help="share of them taken right after a collision, where the safety mechanism left the agent")
    p.add_argument("--batch", type=int, default=8, help="episodes run in lock-step (one batched inference)")
    p.add_argument("--episodes-per-scene", type=int, default=None, help="only the first N episodes of each scene")
    p.add_argument("--n-samples", type=int, default=30, help="trajectories sampled per inference (default 30)")
    p.add_argument("--max-steps", type=int, default=500, help="T_max in executed waypoints (default 500)")
    p.add_argument("--shard", default="0/1",
                   help="i/N: only every N-th train scene from the i-th (N processes make one round's files)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="clear this folder's earlier results first")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..evaluation.dagger import dagger_round
    from ..evaluation.protocol import ProtocolConfig

    try:
        shard = tuple(int(v) for v in args.shard.split("/"))
        assert len(shard) == 2
    except (ValueError, AssertionError):
        raise ValueError(f"--shard must look like i/N (e.g. 0/2), not {args.shard!r}") from None
    protocol = ProtocolConfig(n_samples=args.n_samples, max_steps=args.max_steps)
    r = dagger_round(args.data, args.scenes, args.checkpoint, args.round, args.per_episode, args.contact_share,
                     args.batch, args.seed, protocol, args.episodes_per_scene, shard=shard,
                     overwrite=args.overwrite)
    print(f"round {r['round']}: {r['episodes']} train episodes, planner SR {r['success_rate']}; "
          f"{r['visited']} states visited ({r['visited_contact']} after a collision), {r['kept']} labelled "
          f"({r['kept_contact']} after a collision); wrote {args.data}/dagger_{r['round']}.json")
    return 0
