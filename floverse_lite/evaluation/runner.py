"""Evaluate an agent on episodes drawn fresh in a folder of scenes; write, resume, summarise.

`evaluate(agent, scenes_dir, out_dir, config)` (the `evaluate` command) does:

1. Episodes. For every scene folder in `scenes_dir` (sorted) and k = 0 ..
   `episodes_per_scene` - 1: level k mod levels, goal type
   `goal_types[k mod len]`, drawn by `data.episodes.sample_episode` with the
   generator `episode_rng(seed, scene, level, k)` in the "eval" split (so
   unseen categories can be goals), and drawn again when the simulator refuses
   its start (`episodes.prepare_episodes`, the set-up `replay_episode` uses too).
   An episode is a pure function of (seed, scene, level, k): shards, workers,
   reruns and replays draw the same ones.
2. Jobs. The episodes of a scene are cut into chunks of `chunk` episodes; a
   job loads its scene, builds the level maps and one simulator, runs its
   episodes with a fresh agent per episode and closes everything, so memory
   does not grow with the number of episodes (a learned agent in lock-step, `batch` > 1, gets
   jobs of several consecutive chunks, up to LOCKSTEP_JOB batches: `_group_parts`, `lockstep`);
   jobs run in spawned worker
   processes, each replaced after a few jobs (`_run_jobs` says why), `workers`
   of them at once; `shard=(i, n)` takes every n-th scene from the i-th.
3. Output, written by this process only. OUT/episodes.jsonl (with shards,
   OUT/episodes.shard-i-of-n.jsonl): one record per finished episode
   (`protocol.record`), appended and flushed as each job returns;
   OUT/not_made.jsonl: episodes that could not be drawn and why;
   OUT/run.json: what made the run (`floverse_lite.provenance`): the agent's name and
   fingerprint (a checkpoint's sha256, a baseline's sources, a user's factory's source file),
   the config and its labels; OUT/summary.json (`metrics.summarize_by` over every
   episodes*.jsonl in OUT). A rerun of the same command skips episodes already recorded,
   and one with more `episodes_per_scene` adds only the new ones; another agent (or the
   same checkpoint file with other bytes, or changed agent code) or another config into the
   same OUT is refused, naming what changed (results of two runs are never mixed), unless
   `overwrite` clears OUT first. The batch size and the chunk do not change records and may
   differ. A folder without records is fresh (a run that failed before its first record
   never blocks the next). A line cut by a kill is dropped and its episode rerun.

With `EvalConfig.sequence` = K (`evaluate --sequence K`) the k-th run of a scene is a sequence of K goals
instead (`sequences`: drawn, run with the agent's memory kept, one record per goal), resumed sequence by sequence.

`run_episodes(agent, scene_dir, indices, config)` runs some episodes of one scene in this process and
returns their records without writing a folder (for a quick look, and the library's recipes).

The agent is a baseline name (`baselines.BASELINES`) or a callable
`factory(maps, camera, config) -> Agent` (a learned checkpoint goes through
`floverse_lite.evaluation.learned`, which provides one).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .. import validate
from ..data.collect import find_scenes
from ..errors import EpisodeError
from ..fileio import atomic_write, atomic_write_json
from ..provenance import (GENERIC_STEMS, check_manifest, clear_folder, code_fingerprint, kit_fingerprint,
                          kit_version, read_manifest, write_manifest)
from ..geometry.sceneio import load_scene
from ..sim.episode import GOAL_TYPES
from .baselines import BASELINES, make_baseline
from .explorer import SEARCHERS
from .episodes import (SceneSetup, build_level_maps, draw_episodes, make_task, parse_episode_id,  # noqa: F401
                       prepare_episodes)
from .episodes import episode_id as _episode_id
from .metrics import summarize_by
from .protocol import ADDED_DEFAULTS, SAMPLING_LABELS, ProtocolConfig, episode_steps, run_episode
from .sequences import prepare_sequences, sequence_id, sequence_steps, sequence_summary

RUN_FORMAT = "floverse-lite-evaluation/1"
PLANS = ("kit", "paper")   # the floor plan an agent gets: the kit's Algorithm A1 settings or the paper's (supp. A)


@dataclass(frozen=True)
class EvalConfig:
    """Which episodes, and under which protocol (see the module docstring)."""

    goal_types: tuple[str, ...] = ("point",)
    episodes_per_scene: int = 10
    seed: int = 0
    resolution: int = 96                                   # rendered images are resolution x resolution px
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    plan: str = "kit"                                      # the plan the agent gets: "kit" | "paper" (see perturb)
    plan_shift: float = 0.0                                # m, plan moved along +x against the scene
    plan_rotate: float = 0.0                               # rad, plan rotated about its centre
    plan_scale: float = 1.0                                # plan scaled about its centre
    chunk: int = 10                                        # episodes per job
    sequence: int = 0                                      # goals per sequence (`sequences`); 0: single goals

    def __post_init__(self):
        object.__setattr__(self, "goal_types", validate.choices("goal_types", self.goal_types, GOAL_TYPES))
        validate.positive_int("episodes_per_scene", self.episodes_per_scene)
        validate.seed("seed", self.seed)
        validate.positive_int("resolution", self.resolution, minimum=8, maximum=validate.MAX_IMAGE_SIZE)
        if not isinstance(self.protocol, ProtocolConfig):
            raise ValueError(f"protocol must be a ProtocolConfig, not {type(self.protocol).__name__}")
        validate.check_choice("plan", self.plan, PLANS)
        validate.finite("plan_shift", self.plan_shift)
        validate.finite("plan_rotate", self.plan_rotate)
        validate.finite("plan_scale", self.plan_scale, above=0.0)
        validate.positive_int("chunk", self.chunk)
        validate.positive_int("sequence", self.sequence, minimum=0)
        if self.sequence == 1:
            raise ValueError("sequence must be 0 (single goals) or at least 2 goals per sequence, not 1")

    def to_json(self) -> dict:
        """The config as run.json writes it (`sequence` only for a run of sequences, so that the manifests of
        single-goal runs are the same with or without the field)."""
        d = asdict(self)
        d["goal_types"] = list(self.goal_types)
        if not self.sequence:
            del d["sequence"]
        return d


def evaluate(agent, scenes_dir, out_dir, eval_config: EvalConfig | None = None, workers: int = 1,
             shard: tuple[int, int] = (0, 1), progress: bool = True, label: str | None = None,
             on_job=None, batch: int = 1, overwrite: bool = False) -> dict:
    """Run (or finish) an evaluation; returns the summary written to OUT/summary.json.

    agent: a baseline name or a factory (see the module docstring); label: its name in
    the outputs (default: the baseline name, or the factory's `label` attribute). A factory with a
    `check(eval_config)` method is asked first, before OUT is written (`learned.learned_factory` reads its
    checkpoint there and refuses a sampling the planner cannot run).
    on_job: called with the records of each finished job (e.g. to log memory).
    batch: episodes a learned agent runs in lock-step per job (`lockstep`; the same records as one at
    a time on one machine, faster); written in run.json. Baselines always run one episode at a time.
    overwrite: clear OUT's earlier results (records, not made, summary, run.json) first, and say so on
    stderr; without it a rerun whose settings or agent differ from OUT/run.json is refused
    (`provenance.RunMismatch`, naming each difference). Not with a shard of several: shards share OUT.
    """
    cfg = eval_config or EvalConfig()
    i, n = shard
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"shard must be i/N with 0 <= i < N, got {i}/{n}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if overwrite and n > 1:
        raise ValueError(f"overwrite would clear the results of the other shards in {out_dir}: clear it once "
                         "(or give a new folder) before starting the shards")
    if isinstance(agent, str) and agent not in BASELINES:
        raise validate.unknown_name("agent", agent, BASELINES, "(the baselines) or give a checkpoint file")
    name = label or (agent if isinstance(agent, str) else getattr(agent, "label", "agent"))
    needs_goal = (isinstance(agent, str) and agent not in SEARCHERS and cfg.goal_types != ("point",)
                  and not cfg.protocol.goal_position_given)
    if needs_goal:
        raise ValueError(f"the classical agent {agent} needs the goal position: run object and image goals "
                         f"with --goal-position-given (the outputs are then labelled so), or run a search agent "
                         f"({', '.join(SEARCHERS)})")
    if callable(getattr(agent, "check", None)):
        agent.check(cfg)              # a factory refuses settings its agent cannot run, before OUT is touched
    out = Path(out_dir)
    scenes = find_scenes(scenes_dir)[i::n]
    _start_run(out, _manifest(agent, name, cfg, batch), overwrite)

    path = out / ("episodes.jsonl" if n == 1 else f"episodes.shard-{i}-of-{n}.jsonl")
    done = {r.get("sequence_id", r["episode_id"]) for r in read_records(path, repair=True)}
    skipped = out / "not_made.jsonl"
    done |= {r["episode_id"] for r in read_records(skipped, repair=True)}
    parts = []
    for sp in scenes:
        todo = [k for k in range(cfg.episodes_per_scene) if unit_id(sp.name, k, cfg) not in done]
        parts += [(str(sp), todo[j:j + cfg.chunk]) for j in range(0, len(todo), cfg.chunk)]
    jobs = [(group, agent, name, cfg, batch) for group in _group_parts(parts, batch if not isinstance(agent, str)
                                                                       else 1, workers)]
    total = sum(len(ix) for _, ix in parts)
    bar = _progress(total, progress, name, "sequence" if cfg.sequence else "episode")
    t0 = time.perf_counter()
    with open(path, "a") as fh, open(skipped, "a") as fs:
        for records, failures in _run_jobs(jobs, workers):
            for r in records:
                fh.write(json.dumps(r) + "\n")
            for r in failures:
                fs.write(json.dumps(r) + "\n")
            fh.flush()
            fs.flush()
            bar.update(len({r.get("sequence_id", r["episode_id"]) for r in records}) + len(failures))
            if on_job is not None:
                on_job(records)
    bar.close()
    summary = write_summary(out)
    summary["seconds_this_run"] = round(time.perf_counter() - t0, 1)
    return summary


def unit_id(scene_name: str, k: int, cfg: EvalConfig) -> str:
    """The id of the k-th run of a scene: its episode id, or its sequence id in a run of sequences."""
    return sequence_id(scene_name, k) if cfg.sequence else _episode_id(scene_name, k, cfg)


def write_summary(out_dir) -> dict:
    """Summarise every episodes*.jsonl in `out_dir` into summary.json (per goal type; a run of sequences also
    "sequences", `sequences.sequence_summary`) and return it."""
    out = Path(out_dir)
    records = folder_records(out)
    run = read_manifest(out / "run.json")              # any format of run.json: the agent and labels
    not_made = read_records(out / "not_made.jsonl")
    summary = {"agent": run.get("agent"), "labels": run.get("labels", {}), "episodes": len(records),
               "not_made": len(not_made), "by_goal_type": summarize_by(records)}
    if any("sequence_id" in r for r in records):
        summary["sequences"] = sequence_summary(records)
    atomic_write_json(out / "summary.json", summary)
    return summary


def folder_records(out_dir) -> list[dict]:
    """Every episode record of an evaluation folder (all its episodes*.jsonl, shards included, and any
    episodes*.jsonl.gz, as bundled results are stored; [] when none)."""
    d = Path(out_dir)
    return [r for p in sorted([*d.glob("episodes*.jsonl"), *d.glob("episodes*.jsonl.gz")]) for r in read_records(p)]


def read_records(path, repair: bool = False) -> list[dict]:
    """The JSON lines of `path` ([] when absent; NAME.jsonl.gz is read through gzip). A last line cut by a
    kill is dropped (and, with `repair`, removed from the file so appending continues cleanly); a bad line
    elsewhere is an error."""
    p = Path(path)
    if not p.is_file():
        return []
    if p.suffix == ".gz":
        import gzip

        lines = gzip.decompress(p.read_bytes()).decode().splitlines()
        repair = False                  # a compressed file is a finished one: never rewritten here
    else:
        lines = p.read_text().splitlines()
    out = []
    for k, line in enumerate(lines):
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            if k != len(lines) - 1:
                raise EpisodeError(f"{p} line {k + 1} is not JSON; the file is damaged: delete it to rerun")
            if repair:
                atomic_write(p, "".join(s + "\n" for s in lines[:-1]).encode())
    return out


def run_job(job) -> tuple[list[dict], list[dict]]:
    """Run one job: chunks of scenes' episodes; returns (records, episodes not made).

    job: (parts, agent, name, cfg, batch) with parts [(scene_path, indices), ...] (a lock-step job may
    span scenes, so that its batch stays full), or (scene_path, indices, agent, name, cfg[, batch]).
    Each scene's episodes are set up by `episodes.prepare_episodes` (drawn, checked by the simulator,
    drawn again where it refuses one, up to `episodes.MAX_REDRAWS` times; one never made goes to
    not_made.jsonl with the reason, and the job goes on). A learned agent with batch > 1 runs `batch`
    episodes in lock-step (`lockstep.run_lockstep`: one batched inference for all of them, a slot
    refilled when its episode ends); baselines and batch 1 run one episode at a time. Records come back
    in (scene, index) order.
    """
    from .lockstep import run_lockstep

    if isinstance(job[0], (str, Path)):
        job = ([(job[0], job[1])], *job[2:5], job[5] if len(job) > 5 else 1)
    parts, agent, name, cfg, batch = job
    records, failures, setups, runs, maps_of = [], [], [], [], {}
    try:
        for p, (scene_path, indices) in enumerate(parts):
            scene = load_scene(scene_path)
            setups.append(SceneSetup(scene, build_level_maps(scene, seed=cfg.seed), cfg))
            scene_runs, scene_failures = (prepare_sequences(setups[-1], indices, cfg.sequence) if cfg.sequence
                                          else prepare_episodes(setups[-1], indices))
            failures += scene_failures
            runs += [r._replace(key=(p, r.key)) for r in scene_runs]
            maps_of[scene.name] = setups[-1].level_maps
        camera = setups[0].camera if setups else None
        make_agent = lambda ep: make_agent_for(agent, maps_of[ep.scene][ep.level], camera, cfg)  # noqa: E731
        lockstep = batch > 1 and not isinstance(agent, str)
        steps = sequence_steps if cfg.sequence else episode_steps
        for (p, k), r in run_lockstep(runs, make_agent, cfg.protocol, batch if lockstep else 1, steps=steps):
            if isinstance(r, dict) and "reason" in r:
                sc = Path(parts[p][0]).name
                failures.append({"episode_id": unit_id(sc, k, cfg), "scene": sc, **r})
                continue
            for i, goal in enumerate(r if isinstance(r, list) else [r]):   # a sequence: one record per goal
                goal["agent"] = name
                records.append(((p, k, i), goal))
    finally:
        for setup in setups:
            setup.close()
    return [r for _, r in sorted(records, key=lambda kr: kr[0])], failures


def run_episodes(agent, scene_dir, indices, eval_config: EvalConfig | None = None, batch: int = 1,
                 label: str | None = None) -> list[dict]:
    """Episodes `indices` of one scene folder run in this process; their records, in memory (nothing written).

    The episodes `evaluate` would run for that scene (episode k: level k mod levels, goal type
    `goal_types[k mod len]`, drawn and checked as `episodes.prepare_episodes` does), with the same agent
    argument: a baseline name or a `factory(maps, camera, config)` such as `learned.learned_factory(path)`.
    batch: episodes a learned agent runs in lock-step (the same records as one at a time on one machine).
    Returns the records `protocol.record` writes (fractions, metres; `steps` counts executed waypoints), for
    `metrics.summarize` and `metrics.paired`; an episode that could not be drawn is left out.
    """
    if isinstance(agent, str) and agent not in BASELINES:
        raise validate.unknown_name("agent", agent, BASELINES, "(the baselines) or give a checkpoint file")
    cfg = eval_config or EvalConfig()
    name = label or (agent if isinstance(agent, str) else getattr(agent, "label", "agent"))
    records, _ = run_job(([(str(scene_dir), list(indices))], agent, name, cfg, max(1, int(batch))))
    return records


def make_agent_for(agent, maps, camera, cfg):
    """A fresh agent for one episode: a baseline by name or a factory, called alike (maps, camera, config)."""
    factory = (lambda m, c, g: make_baseline(agent, m, c, g)) if isinstance(agent, str) else agent
    return factory(maps, camera, cfg)


JOBS_PER_PROCESS = 4   # a worker process is replaced after this many jobs (see _run_jobs)


LOCKSTEP_JOB = 4   # a lock-step job holds about this many batches of episodes (see _group_parts)


def _group_parts(parts: list, batch: int, workers: int) -> list:
    """Jobs from scene chunks [(scene_path, indices)]: one chunk per job, or with batch > 1 consecutive
    chunks together up to LOCKSTEP_JOB x batch episodes (but no fewer jobs than workers), so that
    a lock-step batch stays full instead of draining at the end of every scene's few episodes."""
    if batch <= 1:
        return [[p] for p in parts]
    total = sum(len(ix) for _, ix in parts)
    size = max(1, min(LOCKSTEP_JOB * batch, -(-total // max(1, workers))))
    jobs, current, n = [], [], 0
    for p in parts:
        if current and n + len(p[1]) > size:
            jobs.append(current)
            current, n = [], 0
        current.append(p)
        n += len(p[1])
    return jobs + ([current] if current else [])


def _run_jobs(jobs, workers: int):
    """Results of `run_job` over `jobs`, in worker processes that are replaced every JOBS_PER_PROCESS jobs.

    Why processes even for one worker: every job opens a pybullet connection, and pybullet keeps
    about 1.5 MB per closed connection (measured), so one long-lived process would grow by ~75 MB
    over 500 episodes; a replaced worker returns that memory. A run of JOBS_PER_PROCESS jobs or fewer
    runs in this process (no start-up cost, nothing to grow).
    """
    if len(jobs) > JOBS_PER_PROCESS or (workers > 1 and len(jobs) > 1):
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(max(1, min(workers, len(jobs))), maxtasksperchild=JOBS_PER_PROCESS) as pool:
            yield from pool.imap_unordered(run_job, jobs)
    else:
        for job in jobs:
            yield run_job(job)


def _labels(agent, cfg: EvalConfig) -> dict:
    """The run's labels: the protocol's (without its sampling for a classical agent, which draws no samples), a
    privileged map, the plan's perturbation, and (only when true) a privileged detector (a search agent given
    the simulator's segmentation on object goals)."""
    privileged = isinstance(agent, str) and agent == "astar-oracle"
    classical = isinstance(agent, str)
    protocol = {k: v for k, v in cfg.protocol.labels().items() if not (classical and k in SAMPLING_LABELS)}
    out = {**protocol, "privileged_map": privileged, "plan": cfg.plan, "plan_shift": cfg.plan_shift,
           "plan_rotate": cfg.plan_rotate, "plan_scale": cfg.plan_scale}
    if (isinstance(agent, str) and agent in SEARCHERS and "object" in cfg.goal_types
            and not cfg.protocol.goal_position_given):
        out["privileged_detector"] = True
    return out


# what `overwrite` clears: an evaluation folder's results (a strip is drawn from its records)
RUN_FILES = ("episodes*.jsonl", "episodes*.jsonl.gz", "not_made.jsonl", "summary.json", "run.json", "strip_*.png")
# run.json fields that say how a run went, not what its records are: never compared on a rerun
RUN_FREE = ("format", "batch", "kit", "config.chunk", "fingerprint.path", "fingerprint.file")


def agent_fingerprint(agent) -> dict:
    """What identifies the agent of an evaluation (`provenance`): a baseline by the kit's version and the
    sources of its modules; a factory with a `fingerprint()` method (`learned.learned_factory`: the
    checkpoint's sha256) by what that returns; any other factory or class by its qualified name and
    the hash of its source file."""
    if isinstance(agent, str):
        from . import baselines, explorer, imagematch, occupancy, planrooms
        from ..geometry import astar, grid

        searcher = (explorer, imagematch, planrooms) if agent in SEARCHERS else ()
        return kit_fingerprint(agent, (baselines, occupancy, astar, grid, *searcher))
    own = getattr(agent, "fingerprint", None)
    if callable(own):
        return own()
    return code_fingerprint(agent)


def _manifest(agent, name: str, cfg: EvalConfig, batch: int) -> dict:
    """OUT/run.json of an evaluation: the agent's name and fingerprint, the config, its labels, the kit's
    version and (a learned agent) the batch size it ran with."""
    run = {"format": RUN_FORMAT, "agent": name, "config": cfg.to_json(), "labels": _labels(agent, cfg),
           "fingerprint": agent_fingerprint(agent), "kit": kit_version()}
    if not isinstance(agent, str):
        run["batch"] = int(batch)            # how it ran (not compared on a rerun: it does not change records)
    return run


def _start_run(out: Path, run: dict, overwrite: bool) -> None:
    """Clear OUT first with `overwrite` (RUN_FILES, said on stderr), refuse a changed rerun (`_check_run`),
    then write OUT/run.json: before the first record, so that every record has its manifest."""
    if overwrite:
        clear_folder(out, RUN_FILES)
    out.mkdir(parents=True, exist_ok=True)
    _check_run(out / "run.json", run)
    write_manifest(out / "run.json", run)


def _check_run(path: Path, run: dict) -> None:
    """Refuse a rerun into an evaluation folder whose records another agent or other settings made.

    More episodes per scene only adds episodes (episode k is the same whatever the count), so a rerun
    may extend an evaluation; fewer would leave records the config no longer names. The batch size,
    the chunk and paths only say how it ran (RUN_FREE). A folder without records is fresh. A run.json
    without a fingerprint (the first format, as the bundled results have) may label a trained run by its
    file's generic stem ("checkpoint"): such a run goes on under the run's name (`provenance.run_name`),
    its records so far keeping their label.
    """
    out = path.parent
    has_records = any(p.stat().st_size > 0 for p in (*out.glob("episodes*.jsonl"), *out.glob("episodes*.jsonl.gz"),
                                                     out / "not_made.jsonl") if p.is_file())
    old = read_manifest(path)
    free = RUN_FREE
    if "fingerprint" not in old and str(old.get("agent")).removesuffix("-no-refiner") in GENERIC_STEMS:
        free += ("agent",)        # an older run of a trained checkpoint, labelled by its file's generic stem
    check_manifest(path, run, has_records, ignore=free, grows=("config.episodes_per_scene",),
                   what=f"an evaluation of {old.get('agent')!r}",
                   defaults={f"config.protocol.{k}": v for k, v in ADDED_DEFAULTS.items()})


def _progress(total: int, enabled: bool, name: str, unit: str = "episode"):
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled or total == 0, unit=unit, desc=f"evaluate {name}")


def replay_episode(agent, scenes_dir, episode_id: str, eval_config: EvalConfig | None = None, label: str | None = None):
    """Run one episode of an evaluation again, recording every inference.

    label: the agent's name in the record (as `evaluate`'s). Returns (record, trace, plan): the episode's
    record (as in episodes.jsonl: the same set-up as
    `evaluate`'s, `episodes.prepare_episodes`, so the same episode, redrawn where the simulator refused
    its first draw, and the same generator: the same result for a deterministic agent), the
    per-inference trace of `protocol.run_episode` and the floor plan the agent had.
    """
    cfg = eval_config or EvalConfig()
    if cfg.sequence:
        raise ValueError("replay_episode runs single-goal episodes; a run of sequences (sequence > 0) has none "
                         "to replay: run the sequence again with run_episodes")
    scene_name, k, _ = parse_episode_id(episode_id)
    scene_dir = Path(scenes_dir) / scene_name
    if not (scene_dir / "scene.json").is_file():
        raise EpisodeError(f"episode {episode_id}: no scene folder {scene_dir}")
    scene = load_scene(scene_dir)
    with SceneSetup(scene, build_level_maps(scene, seed=cfg.seed), cfg) as setup:
        runs, not_made = prepare_episodes(setup, [k])
        if not_made:
            raise EpisodeError(f"episode {episode_id} could not be made: {not_made[0]['reason']}")
        [(_, ep, env, task, rng)] = runs
        a = make_agent_for(agent, setup.level_maps[ep.level], setup.camera, cfg)
        trace: list = []
        r = run_episode(env, a, ep, task, cfg.protocol, rng, trace=trace)
    r["agent"] = label or (agent if isinstance(agent, str) else getattr(agent, "label", "agent"))
    return r, trace, task.floor_plan
