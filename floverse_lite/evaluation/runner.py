"""Evaluate an agent on episodes drawn fresh in a folder of scenes; write, resume, summarise.

`evaluate(agent, scenes_dir, out_dir, config)` (the `evaluate` command) does:

1. Episodes. For every scene folder in `scenes_dir` (sorted) and k = 0 ..
   `episodes_per_scene` - 1: level k mod levels, goal type
   `goal_types[k mod len]`, drawn by `data.episodes.sample_episode` with the
   generator `episode_rng(seed, scene, level, k)` in the "eval" split (so
   unseen categories can be goals). An episode is a pure function of (seed,
   scene, level, k): shards, workers and reruns draw the same ones.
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
   OUT/run.json: the agent, the config and its labels; OUT/summary.json
   (`metrics.summarize_by` over every episodes*.jsonl in OUT). A rerun of the
   same command skips episodes already recorded, and one with more
   `episodes_per_scene` adds only the new ones; a different config into the
   same OUT is refused (results of two settings are never mixed). A line cut
   by a kill is dropped and its episode rerun.

The agent is a baseline name (`baselines.BASELINES`) or a callable
`factory(maps, camera, config) -> Agent` (a learned checkpoint goes through
`floverse_lite.evaluation.learned`, which provides one).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..data.collect import find_scenes
from ..data.episodes import EpisodeConfig, LevelMaps, episode_rng, sample_episode
from ..errors import EpisodeError, FloverseError
from ..fileio import atomic_write, atomic_write_json
from ..geometry.sceneio import load_scene
from ..sim.episode import GOAL_TYPES
from ..sim.simulator import SimConfig
from .agent import Task
from .baselines import BASELINES, make_baseline
from .metrics import summarize_by
from .protocol import ProtocolConfig, ProtocolEnv, run_episode

RUN_FORMAT = "floverse-lite-evaluation/1"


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

    def __post_init__(self):
        bad = [g for g in self.goal_types if g not in GOAL_TYPES]
        if bad or not self.goal_types:
            raise ValueError(f"goal types must be some of {GOAL_TYPES}, got {self.goal_types}")
        if self.episodes_per_scene < 1 or self.chunk < 1 or self.resolution < 8:
            raise ValueError("episodes_per_scene and chunk must be >= 1 and resolution >= 8")
        if self.plan not in ("kit", "paper"):
            raise ValueError(f"plan must be 'kit' or 'paper', not {self.plan!r}")

    def to_json(self) -> dict:
        d = asdict(self)
        d["goal_types"] = list(self.goal_types)
        return d


def evaluate(agent, scenes_dir, out_dir, config: EvalConfig | None = None, workers: int = 1,
             shard: tuple[int, int] = (0, 1), progress: bool = True, label: str | None = None,
             on_job=None, batch: int = 1) -> dict:
    """Run (or finish) an evaluation; returns the summary written to OUT/summary.json.

    agent: a baseline name or a factory (see the module docstring); label: its name in
    the outputs (default: the baseline name, or the factory's `label` attribute).
    on_job: called with the records of each finished job (e.g. to log memory).
    batch: episodes a learned agent runs in lock-step per job (`lockstep`; the same records as one at
    a time on one machine, faster); written in run.json. Baselines always run one episode at a time.
    """
    cfg = config or EvalConfig()
    i, n = shard
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"shard must be i/N with 0 <= i < N, got {i}/{n}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if isinstance(agent, str) and agent not in BASELINES:
        raise ValueError(f"unknown agent {agent!r}: a baseline ({', '.join(BASELINES)}) or a checkpoint file")
    name = label or (agent if isinstance(agent, str) else getattr(agent, "label", "agent"))
    needs_goal = isinstance(agent, str) and cfg.goal_types != ("point",) and not cfg.protocol.goal_position_given
    if needs_goal:
        raise ValueError(f"the classical agent {agent} needs the goal position: run object and image goals "
                         "with --goal-position-given (the outputs are then labelled so)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = json.loads(json.dumps({"format": RUN_FORMAT, "agent": name, "config": cfg.to_json(),
                                 "labels": _labels(agent, cfg)}))
    _check_run(out / "run.json", run)
    if not isinstance(agent, str):
        run["batch"] = int(batch)            # how it ran (not compared on a rerun: it does not change records)
    atomic_write_json(out / "run.json", run)

    scenes = find_scenes(scenes_dir)[i::n]
    path = out / ("episodes.jsonl" if n == 1 else f"episodes.shard-{i}-of-{n}.jsonl")
    done = {r["episode_id"] for r in read_records(path, repair=True)}
    skipped = out / "not_made.jsonl"
    done |= {r["episode_id"] for r in read_records(skipped, repair=True)}
    parts = []
    for sp in scenes:
        todo = [k for k in range(cfg.episodes_per_scene) if _episode_id(sp.name, k, cfg) not in done]
        parts += [(str(sp), todo[j:j + cfg.chunk]) for j in range(0, len(todo), cfg.chunk)]
    jobs = [(group, agent, name, cfg, batch) for group in _group_parts(parts, batch if not isinstance(agent, str)
                                                                       else 1, workers)]
    total = sum(len(ix) for _, ix in parts)
    bar = _progress(total, progress, name)
    t0 = time.perf_counter()
    with open(path, "a") as fh, open(skipped, "a") as fs:
        for records, failures in _run_jobs(jobs, workers):
            for r in records:
                fh.write(json.dumps(r) + "\n")
            for r in failures:
                fs.write(json.dumps(r) + "\n")
            fh.flush()
            fs.flush()
            bar.update(len(records) + len(failures))
            if on_job is not None:
                on_job(records)
    bar.close()
    summary = write_summary(out)
    summary["seconds_this_run"] = round(time.perf_counter() - t0, 1)
    return summary


def write_summary(out_dir) -> dict:
    """Summarise every episodes*.jsonl in `out_dir` into summary.json (per goal type) and return it."""
    out = Path(out_dir)
    records = folder_records(out)
    run = json.loads((out / "run.json").read_text()) if (out / "run.json").is_file() else {}
    not_made = read_records(out / "not_made.jsonl")
    summary = {"agent": run.get("agent"), "labels": run.get("labels", {}), "episodes": len(records),
               "not_made": len(not_made), "by_goal_type": summarize_by(records)}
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


def draw_episodes(maps: dict, scene_name: str, indices, cfg: EvalConfig):
    """[(k, Episode | None, reason)]: the episodes of `indices` in a scene (see the module docstring)."""
    n_levels = len(maps)
    out = []
    for k in indices:
        level = k % n_levels
        gt = cfg.goal_types[k % len(cfg.goal_types)]
        eid = _episode_id(scene_name, k, cfg)
        try:
            ep, _ = sample_episode(maps[level], gt, episode_rng(cfg.seed, scene_name, level, k), eid, "eval")
            out.append((k, ep, ""))
        except EpisodeError as e:
            out.append((k, None, str(e)))
    return out


def make_task(ep, maps: LevelMaps, plan, goal_image, cfg: EvalConfig) -> Task:
    """What the agent is given for episode `ep` (see `agent`): own modality only, unless goal position given."""
    given = ep.goal_type == "point" or cfg.protocol.goal_position_given
    return Task(ep.goal_type, plan, ep.goal.copy() if given else None,
                ep.category if ep.goal_type == "object" else None,
                goal_image if ep.goal_type == "image" else None)


MAX_REDRAWS = 5   # draws after the first when the simulator refuses an episode (its start touches geometry)


def run_job(job) -> tuple[list[dict], list[dict]]:
    """Run one job: chunks of scenes' episodes; returns (records, episodes not made).

    job: (parts, agent, name, cfg, batch) with parts [(scene_path, indices), ...] (a lock-step job may
    span scenes, so that its batch stays full), or (scene_path, indices, agent, name, cfg[, batch]).
    A learned agent with batch > 1 runs `batch` episodes in lock-step (`lockstep.run_lockstep`: one
    batched inference for all of them, a slot refilled when its episode ends); baselines and batch 1
    run one episode at a time. An episode the simulator refuses (`ProtocolEnv.check_episode`: the
    agent at its start touches scene geometry, ...) is drawn again, up to MAX_REDRAWS times, from the
    same episode generator continued (so still a pure function of seed, scene, level and index); one
    never made goes to not_made.jsonl with the reason, and the job goes on. Records come back in
    (scene, index) order.
    """
    from .lockstep import run_lockstep

    if isinstance(job[0], (str, Path)):
        job = ([(job[0], job[1])], *job[2:5], job[5] if len(job) > 5 else 1)
    parts, agent, name, cfg, batch = job
    camera = SimConfig(width=cfg.resolution, height=cfg.resolution, segmentation=False)
    records, failures, closers, runs, maps_of = [], [], [], [], {}
    try:
        for p, (scene_path, indices) in enumerate(parts):
            scene_runs, scene_failures, maps, envs = _prepare_scene(scene_path, indices, cfg, camera)
            closers += [env for env, _ in envs.values()]
            failures += scene_failures
            runs += [((p, k), ep, env, task, rng) for k, ep, env, task, rng in scene_runs]
            for _, ep, _, _, _ in scene_runs:
                maps_of[ep.scene] = maps

        def make_agent(ep):
            m = maps_of[ep.scene][ep.level]
            return make_baseline(agent, camera, m, cfg.protocol.predict) if isinstance(agent, str) else agent(m, camera,
                                                                                                               cfg)
        lockstep = batch > 1 and not isinstance(agent, str)
        for (p, k), r in run_lockstep(runs, make_agent, cfg.protocol, batch if lockstep else 1):
            if "reason" in r:
                sc = Path(parts[p][0]).name
                failures.append({"episode_id": _episode_id(sc, k, cfg), "scene": sc, **r})
                continue
            r["agent"] = name
            records.append(((p, k), r))
    finally:
        for env in closers:
            env.close()
    return [r for _, r in sorted(records, key=lambda kr: kr[0])], failures


def _prepare_scene(scene_path, indices, cfg: EvalConfig, camera: SimConfig):
    """One scene's part of a job: (runs [(k, episode, env, task, rng)], not made, level maps, envs by level)."""
    from .perturb import agent_plan

    scene = load_scene(scene_path)
    n_levels = max(1, len(scene.levels))
    maps = {lv: LevelMaps.build(scene, lv, EpisodeConfig(), seed=cfg.seed) for lv in range(n_levels)}
    runs, failures, envs = [], [], {}
    try:
        for k, ep, reason in draw_episodes(maps, scene.name, indices, cfg):
            if ep is not None:
                if ep.level not in envs:
                    m = maps[ep.level]
                    envs[ep.level] = (ProtocolEnv(scene, ep.level, cfg.protocol, sim_config=camera,
                                                  floor_plan=m.floorplan, navmap=m.navmap), agent_plan(scene, m, cfg))
                ep, reason = _usable(envs[ep.level][0], maps, scene.name, k, ep, cfg)
            if ep is None:
                failures.append({"episode_id": _episode_id(scene.name, k, cfg), "scene": scene.name, "reason": reason})
                continue
            env, plan = envs[ep.level]
            goal_image = env.sim.render(*ep.goal_view, segmentation=False).rgb if ep.goal_type == "image" else None
            runs.append((k, ep, env, make_task(ep, maps[ep.level], plan, goal_image, cfg),
                         episode_rng(cfg.seed + 1, scene.name, ep.level, k)))
    except BaseException:
        for env, _ in envs.values():
            env.close()
        raise
    return runs, failures, maps, envs


def _usable(env: ProtocolEnv, maps: dict, scene_name: str, k: int, ep, cfg: EvalConfig):
    """(episode, "") the simulator accepts: `ep`, or one drawn again (see `run_job`); else (None, reason)."""
    try:
        env.check_episode(ep)
        return ep, ""
    except EpisodeError as e:
        first = str(e)
    rng = episode_rng(cfg.seed, scene_name, ep.level, k)
    eid = _episode_id(scene_name, k, cfg)
    try:
        sample_episode(maps[ep.level], ep.goal_type, rng, eid, "eval")       # the first draw, refused
        for _ in range(MAX_REDRAWS):
            again, _ = sample_episode(maps[ep.level], ep.goal_type, rng, eid, "eval")
            try:
                env.check_episode(again)
                return again, ""
            except EpisodeError:
                continue
    except EpisodeError as e:
        return None, f"{first}; drawing it again failed: {e}"
    return None, f"{first}; {MAX_REDRAWS} more draws were refused too"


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


def _episode_id(scene_name: str, k: int, cfg: EvalConfig) -> str:
    return f"{scene_name}_{k:04d}_{cfg.goal_types[k % len(cfg.goal_types)]}"


def _labels(agent, cfg: EvalConfig) -> dict:
    privileged = isinstance(agent, str) and agent == "astar-oracle"
    return {**cfg.protocol.labels(), "privileged_map": privileged, "plan": cfg.plan, "plan_shift": cfg.plan_shift,
            "plan_rotate": cfg.plan_rotate, "plan_scale": cfg.plan_scale}


def _check_run(path: Path, run: dict) -> None:
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    # more episodes per scene only adds episodes (episode k is the same whatever the count), so a rerun may
    # extend an evaluation; fewer would leave records the config no longer names
    a, b = dict(old.get("config") or {}), dict(run["config"])
    more = a.pop("episodes_per_scene", 0) <= b.pop("episodes_per_scene")
    if old.get("agent") != run["agent"] or a != b or not more:
        raise FloverseError(f"{path.parent} holds an evaluation of {old.get('agent')!r} with other settings; "
                            "give another --out (or the same settings with more episodes per scene), or "
                            "delete that folder to start over")


def _progress(total: int, enabled: bool, name: str):
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled or total == 0, unit="episode", desc=f"evaluate {name}")


def replay_episode(agent, scenes_dir, episode_id: str, config: EvalConfig | None = None):
    """Run one episode of an evaluation again, recording every inference.

    Returns (record, trace, plan): the episode's record (as in episodes.jsonl; the
    same episode and generator, so the same result for a deterministic agent), the
    per-inference trace of `protocol.run_episode` and the floor plan the agent had.
    """
    from .perturb import agent_plan

    cfg = config or EvalConfig()
    try:
        k = int(episode_id.rsplit("_", 2)[-2])
        scene_name = episode_id.rsplit("_", 2)[0]
    except (ValueError, IndexError):
        raise ValueError(f"{episode_id!r} is not an episode id of this evaluation (SCENE_KKKK_GOALTYPE)")
    scene_dir = Path(scenes_dir) / scene_name
    if not (scene_dir / "scene.json").is_file():
        raise EpisodeError(f"episode {episode_id}: no scene folder {scene_dir}")
    scene = load_scene(scene_dir)
    n_levels = max(1, len(scene.levels))
    maps = {lv: LevelMaps.build(scene, lv, EpisodeConfig(), seed=cfg.seed) for lv in range(n_levels)}
    [(_, ep, reason)] = draw_episodes(maps, scene.name, [k], cfg)
    if ep is None:
        raise EpisodeError(f"episode {episode_id} could not be drawn: {reason}")
    m = maps[ep.level]
    camera = SimConfig(width=cfg.resolution, height=cfg.resolution, segmentation=False)
    env = ProtocolEnv(scene, ep.level, cfg.protocol, sim_config=camera, floor_plan=m.floorplan, navmap=m.navmap)
    try:
        plan = agent_plan(scene, m, cfg)
        a = make_baseline(agent, camera, m, cfg.protocol.predict) if isinstance(agent, str) else agent(m, camera, cfg)
        goal_image = env.sim.render(*ep.goal_view, segmentation=False).rgb if ep.goal_type == "image" else None
        trace: list = []
        r = run_episode(env, a, ep, make_task(ep, m, plan, goal_image, cfg), cfg.protocol,
                        episode_rng(cfg.seed + 1, scene.name, ep.level, k), trace=trace)
    finally:
        env.close()
    return r, trace, plan
