"""On-policy data (DAgger): the planner's own closed-loop states, labelled by the expert.

One round (`dagger_round`, the `dagger` command):

1. the planner of `checkpoint` runs every train-split episode of the dataset DS (the dataset's own
   start, goal and goal type; an object or image episode of a planner not trained for that goal type
   is run as a point goal to the same goal position; `episodes_per_scene` limits it to the first
   episodes of each scene)
   under the §6.1 protocol (`protocol.episode_steps`, several episodes in lock-step with `batch` > 1,
   `lockstep.run_lockstep`), in the simulator at the dataset's resolution;
2. the states it visits are the true poses at its inferences; a *contact* state is one right after a
   collision: where the safety mechanism put the agent back (the pose before the colliding waypoint,
   a waypoint from the obstacle, turned toward its goal);
3. up to `per_episode` of them are kept, `contact_share` of them contact states (as many as there
   are; the other states fill the rest, and contact states fill what the others cannot), drawn in
   random order;
4. each kept state is labelled like a recovery sample (`data.recovery.expert_sample`: the same A*
   expert with its clearance margin, re-planned from there to the episode's goal; the view rendered
   there); a state the expert cannot plan from is passed over.

It writes `DS/scenes/<scene>/dagger_<K>/<episode_id>.npz` in the recovery format (rgb, depth, poses,
targets, source: here the index of the state among the visited ones), plus
    contact          (K,) bool      the kept state is a contact state
    visited          (V, 3) float32 world [x, y, yaw] of every visited state
    visited_contact  (V,) bool
    success, collisions, steps      the closed-loop episode's outcome (scalars)
(an episode the simulator refuses gets a file with V = K = 0), and `DS/dagger_<K>.json`: the
round's settings and counts (states visited, kept, at contacts; the planner's SR in these episodes).
Eval-split scenes get none. Resumable like `collect`: an episode with a file is not run again, and
every draw comes from generators seeded by (seed, round, episode id), so a rerun, or a run stopped
and resumed, writes the same bytes (torch at one thread, as the evaluator samples).
`train --dagger K` adds rounds 1..K to the training samples (current frame only, as recovery).
"""
from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..data.recovery import (dataset_level_maps, expert_sample, load_recovery, pack_samples, recovery_path,
                             save_samples, scene_episodes, train_split)
from ..errors import EpisodeError, FloverseError
from ..fileio import atomic_write_json
from ..provenance import check_manifest, clear_folder, kit_version, read_manifest
from ..geometry.sceneio import load_scene
from ..models.checkpoint import peek
from ..sim.episode import GOAL_TYPES
from .episodes import SceneSetup
from .learned import learned_factory
from .lockstep import run_lockstep
from .protocol import ADDED_DEFAULTS, ProtocolConfig
from .runner import EvalConfig


def dagger_folder(round_: int) -> str:
    return f"dagger_{int(round_)}"


def dagger_rngs(seed: int, round_: int, episode_id: str) -> tuple[np.random.Generator, np.random.Generator]:
    """(the protocol's generator, the selection's) of one episode of a round: (seed, round, episode id) only."""
    h = hashlib.sha256(f"dagger/{seed}/{round_}/{episode_id}".encode()).digest()
    a, b = np.random.SeedSequence(int.from_bytes(h[:8], "little")).spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


def visited_states(trace: list) -> tuple[np.ndarray, np.ndarray]:
    """(poses (V, 3) world [x, y, yaw], contact (V,) bool) from a protocol trace: the true pose at each
    inference, contact where a collision happened since the previous inference."""
    if not trace:
        return np.zeros((0, 3)), np.zeros(0, bool)
    poses = np.array([t["pose"] for t in trace], float)
    hits = np.array([t["collisions"] for t in trace])
    return poses, np.diff(hits, prepend=0) > 0


def choose_states(contact: np.ndarray, per_episode: int, contact_share: float, rng: np.random.Generator):
    """Indices of the visited states to label, in the order they are tried, and the contact quota.

    Returns (contact indices (shuffled), other indices (shuffled), quota of contact states)."""
    c = rng.permutation(np.flatnonzero(contact))
    o = rng.permutation(np.flatnonzero(~contact))
    return c, o, int(round(per_episode * contact_share))


def label_states(maps, sim, goal_xy, poses, contact, per_episode: int, contact_share: float,
                 rng: np.random.Generator) -> tuple[list, list]:
    """(expert samples, their state indices): up to per_episode states, contact_share of them at contacts."""
    c, o, quota = choose_states(contact, per_episode, contact_share, rng)
    items, source = [], []

    def take(order, limit):
        rest = []
        for j, i in enumerate(order):
            if len(items) >= limit:
                rest = list(order[j:])
                break
            got = expert_sample(maps, sim, goal_xy, poses[i, :2], float(poses[i, 2]))
            if got is not None:
                items.append(got)
                source.append(int(i))
        return rest

    c_rest = take(c, min(quota, per_episode))
    take(o, per_episode)
    take(c_rest, per_episode)                 # contact states fill what the others could not
    return items, source


def dagger_round(root, scenes_dir, checkpoint, round_: int, per_episode: int = 8, contact_share: float = 0.5,
                 batch: int = 8, seed: int = 0, protocol: ProtocolConfig | None = None,
                 episodes_per_scene: int | None = None, max_episodes: int | None = None,
                 progress: bool = True, shard: tuple[int, int] = (0, 1), overwrite: bool = False,
                 device: str = "cpu") -> dict:
    """Run one DAgger round (module docstring); returns the round's summary (also DS/dagger_<K>.json).

    max_episodes: stop after running this many episodes in this call (the rest on a rerun).
    device: where the planner runs ("cpu", "cuda", "auto": `learned.learned_factory`; not a setting of the round).
    shard (i, N): only every N-th train scene from the i-th. N processes with i = 0..N-1 make the files one
    process makes (each episode's generators depend on its id alone, and lock-step batch mates do not change
    an episode); each rewrites DS/dagger_<K>.json counting every file so far, so the last to end counts all.
    DS/dagger_<K>.json is also the round's manifest (`provenance`): its settings and the checkpoint's
    fingerprint (sha256, size); a rerun with other settings or another checkpoint content is refused,
    naming the change, unless `overwrite` first clears the round (its json and every scene's dagger_<K>/).
    """
    from tqdm import tqdm

    if round_ < 1:
        raise ValueError(f"round must be >= 1, got {round_}")
    if per_episode < 1:
        raise ValueError(f"per_episode must be >= 1, got {per_episode}")
    if not 0.0 <= contact_share <= 1.0:
        raise ValueError(f"contact_share must lie in [0, 1], got {contact_share}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    i, n = shard
    if not 0 <= i < n:
        raise ValueError(f"shard must be i/N with 0 <= i < N, got {i}/{n}")
    if not Path(checkpoint).is_file():
        raise EpisodeError(f"checkpoint {checkpoint} not found")
    if overwrite and n > 1:
        raise ValueError("overwrite would clear the files of the other shards: clear the round once before "
                         "starting the shards")
    root, scenes_dir = Path(root), Path(scenes_dir)
    meta, res, ecfg, names = train_split(root)
    cfg = EvalConfig(resolution=res, protocol=protocol or ProtocolConfig(), seed=int(meta["config"].get("seed", 0)))
    folder = dagger_folder(round_)
    factory = learned_factory(checkpoint, device=device)
    settings = {"checkpoint": str(Path(checkpoint).resolve()), "seed": seed, "per_episode": per_episode,
                "contact_share": contact_share, "protocol": cfg.protocol.to_json(),
                "fingerprint": factory.fingerprint(), "kit": kit_version()}
    if overwrite:
        clear_folder(root, (f"{folder}.json", f"scenes/*/{folder}"))
    _check_round(root / f"{folder}.json", settings)
    write_round_summary(root, round_, names, episodes_per_scene, settings)     # its settings, before any file
    served = tuple(peek(checkpoint).config.get("modalities", GOAL_TYPES))
    left = max_episodes
    for name in tqdm(names[i::n], desc=f"dagger {round_}", unit="scene", disable=not progress):
        eps = scene_episodes(root, name)[:episodes_per_scene]
        todo = [e for e in eps if not recovery_path(root, e, folder).is_file()]
        if left is not None:
            todo = todo[:max(left, 0)]
        if not todo:
            continue
        if not (scenes_dir / name / "scene.json").is_file():
            raise EpisodeError(f"scene folder {scenes_dir / name} not found: give --scenes the folder the dataset "
                               "was collected from")
        _run_scene(root, load_scene(scenes_dir / name), todo, factory, cfg, ecfg, folder, round_, seed,
                   per_episode, contact_share, batch, served)
        if left is not None:
            left -= len(todo)
    return write_round_summary(root, round_, names, episodes_per_scene, settings)


# fields of DS/dagger_<K>.json that are counts or say how the round ran: never compared on a rerun
ROUND_FREE = ("checkpoint", "kit", "fingerprint.path", "episodes", "visited", "visited_contact", "kept",
              "kept_contact", "successes", "success_rate")


def _check_round(path: Path, settings: dict) -> None:
    """Refuse to continue a round made with other settings (its files would mix two planners or protocols).

    The checkpoint is compared by content (a moved file is the same planner, a retrained one is not);
    a round without files yet is fresh.
    """
    has_files = any(path.parent.glob(f"scenes/*/{path.stem}/*.npz"))
    old = read_manifest(path)
    free = ROUND_FREE if "fingerprint" in old else ROUND_FREE[1:]     # an older round: its checkpoint's path
    check_manifest(path, settings, has_files, ignore=free, what=f"DAgger round {path.stem}", error=FloverseError,
                   defaults={f"protocol.{k}": v for k, v in ADDED_DEFAULTS.items()})


def _run_scene(root, scene, todo, factory, cfg: EvalConfig, ecfg, folder: str, round_: int, seed: int,
               per_episode: int, contact_share: float, batch: int, served=GOAL_TYPES) -> None:
    """Run and label the episodes `todo` of one scene, writing each episode's file as it ends.

    The episodes are the dataset's own, on its stored level maps (`data.recovery.dataset_level_maps`),
    made ready by the evaluator's set-up (`episodes.SceneSetup.ready`) with the round's generators.
    served: the planner's goal types; an episode of another type runs as a point goal to its goal position.
    """
    level_maps = {L: dataset_level_maps(root, scene, L, ecfg, cfg.seed) for L in sorted({ep.level for ep in todo})}
    runs, picks, traces = [], {}, {}
    with SceneSetup(scene, level_maps, cfg) as setup:
        for k, ep in enumerate(todo):
            if ep.goal_type not in served:
                ep = replace(ep, goal_type="point")                     # the same start and goal position
            run_rng, picks[k] = dagger_rngs(seed, round_, ep.episode_id)
            traces[k] = []
            runs.append(setup.ready(k, ep, run_rng))
        make_agent = lambda ep: factory(level_maps[ep.level], setup.camera, cfg)  # noqa: E731
        for k, r in run_lockstep(runs, make_agent, cfg.protocol, batch, traces):
            ep = todo[k]
            poses, contact = visited_states(traces.pop(k))
            items, source = label_states(level_maps[ep.level], setup.env(ep.level).sim, ep.goal[:2], poses, contact,
                                         per_episode, contact_share, picks[k])
            arrays = pack_samples(items, source, (cfg.resolution, cfg.resolution))
            arrays.update(contact=contact[arrays["source"]], visited=poses.astype(np.float32),
                          visited_contact=contact, success=np.bool_(r.get("success", False)),
                          collisions=np.int64(r.get("collisions", 0)), steps=np.int64(r.get("steps", 0)))
            save_samples(recovery_path(root, ep, folder), arrays)


def write_round_summary(root, round_: int, names, episodes_per_scene, settings: dict) -> dict:
    """Count a round's files (all of them, from this run and earlier ones) into DS/dagger_<K>.json."""
    folder = dagger_folder(round_)
    n = {"episodes": 0, "visited": 0, "visited_contact": 0, "kept": 0, "kept_contact": 0, "successes": 0}
    for name in names:
        for ep in scene_episodes(root, name)[:episodes_per_scene]:
            a = load_recovery(root, ep, folder)
            if a is None:
                continue
            n["episodes"] += 1
            n["visited"] += len(a["visited"])
            n["visited_contact"] += int(a["visited_contact"].sum())
            n["kept"] += len(a["poses"])
            n["kept_contact"] += int(a["contact"].sum())
            n["successes"] += int(a["success"])
    summary = {"round": int(round_), **settings, **n,
               "success_rate": round(100.0 * n["successes"] / n["episodes"], 1) if n["episodes"] else None}
    atomic_write_json(Path(root) / f"{folder}.json", summary)
    return summary
