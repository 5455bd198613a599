"""Evaluation: memory over many episodes, and time per step of each stage of the protocol.

`python -m floverse_lite.bench evaluate --episodes 500` runs that many
PointNav episodes of one agent through `evaluation.runner.evaluate`
(generated apartments, 10 episodes each, jobs of 10 episodes, run in worker
processes replaced every few jobs) and prints, after each job, the resident
memory of this process and the peak of any worker so far: neither may grow
with the number of episodes. It also prints the mean time per inference and per executed
waypoint (simulator step: motion check and render) from the records.

`python -m floverse_lite.bench evaluate --agent CKPT` (a planner checkpoint) instead times learned
episodes: the same PointNav episodes (development apartments 70000+, `--episodes` in all, 10 per
apartment) evaluated twice with `--workers` processes (default 2, both cores), once one episode at
a time (`--batch 1`, no lock-step) and once `--batch B` episodes in
lock-step per job; prints episodes per minute of each, their ratio (goal: >= 5x) and whether the
records are the same (they must be). The load average is printed with the figures. A distilled student
(`distill`) runs in its own DDIM steps, and the paper's sampling on `--baseline` (the bundled ThreeDiff
by default).
"""
from __future__ import annotations

import argparse
import resource
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def rss_mb() -> float:
    """Resident memory of this process now, MB (Linux /proc; the peak from getrusage elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench evaluate")
    ap.add_argument("--episodes", type=int, default=100, help="episodes in all")
    ap.add_argument("--agent", default="straight", help="a baseline name, or a planner checkpoint (learned mode)")
    ap.add_argument("--resolution", type=int, default=96,
                    help="image width and height, pixels (default %(default)s)")
    ap.add_argument("--batch", type=int, default=8, help="learned mode: episodes in lock-step per job")
    ap.add_argument("--workers", type=int, default=2, help="learned mode: worker processes")
    ap.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                    help="learned mode: where the workers run the planner (auto: CUDA when torch sees a GPU, else "
                         "the CPU; the workers share one GPU, the simulator stays on the CPU; default %(default)s)")
    ap.add_argument("--baseline", default=None, metavar="FILE",
                    help="learned mode: the checkpoint the paper's sampling runs on (default: --agent itself; for a "
                         "distilled student, which samples only in its own steps, the bundled ThreeDiff)")
    args = ap.parse_args(argv)
    if Path(args.agent).is_file():
        return learned(args)

    from floverse_lite.evaluation import runner
    from floverse_lite.evaluation.runner import EvalConfig, read_records
    from floverse_lite.geometry.sceneio import save_scene
    from floverse_lite.geometry.scenes import generate_apartment

    per_scene = 10
    n_scenes = -(-args.episodes // per_scene)
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n_scenes):
            s = generate_apartment(70000 + i)
            save_scene(s, Path(tmp) / "scenes" / s.name)
        cfg = EvalConfig(episodes_per_scene=per_scene, resolution=args.resolution)
        samples, done = [], [0]

        def log(records):                        # after each job: this process and the largest worker so far
            done[0] += len(records)
            kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
            samples.append((done[0], rss_mb(), kids))

        t0 = time.perf_counter()
        s = runner.evaluate(args.agent, Path(tmp) / "scenes", Path(tmp) / "out", cfg, progress=False, on_job=log)
        dt = time.perf_counter() - t0
        recs = read_records(Path(tmp) / "out" / "episodes.jsonl")
    steps = sum(r["steps"] for r in recs)
    infer = sum(r["inferences"] for r in recs)
    print(f"{len(recs)} episodes of {args.agent} in {n_scenes} apartments, one worker at a time: {dt:.0f} s "
          f"({dt / len(recs):.2f} s per episode incl. maps), {steps} waypoint steps, {infer} inferences")
    print(f"episode time only: {sum(r['seconds'] for r in recs) / steps * 1e3:.1f} ms per waypoint step, "
          f"{sum(r['seconds'] for r in recs) / infer * 1e3:.1f} ms per inference (agent + its 10 steps)")
    print("memory (MB) after episodes, this process / peak worker: "
          + ", ".join(f"{n}: {m:.0f} / {k:.0f}" for n, m, k in samples[::5]))
    k = min(2, len(samples) - 1)
    peaks = [(n, p) for n, _, p in samples if p > 0]        # a worker's peak is known once one has ended
    worker = (f"peak worker {peaks[0][1]:.0f} MB after episode {peaks[0][0]}, {peaks[-1][1]:.0f} MB at the end"
              if peaks else "no worker process (a run of few jobs stays in this process)")
    print(f"from episode {samples[k][0]} to {samples[-1][0]}: this process {samples[-1][1] - samples[k][1]:+.1f} MB; "
          f"{worker} (workers are replaced every {runner.JOBS_PER_PROCESS} jobs); "
          f"SR {100 * s['by_goal_type']['point']['sr']:.1f}")
    return 0


def learned(args) -> int:
    """Learned episodes per minute, one at a time and in lock-step (see the module docstring)."""
    import os

    from floverse_lite.evaluation import runner
    from floverse_lite.evaluation.learned import learned_factory
    from floverse_lite.evaluation.runner import EvalConfig, read_records
    from floverse_lite.geometry.sceneio import save_scene
    from floverse_lite.geometry.scenes import generate_apartment

    per_scene = 10
    n_scenes = -(-args.episodes // per_scene)
    from floverse_lite.models.checkpoint import peek
    from floverse_lite.samples import THREEDIFF_CHECKPOINT

    factory = learned_factory(args.agent, device=args.device)
    student = int(peek(args.agent).config.get("distilled_steps", 0))
    base = (learned_factory(args.baseline or THREEDIFF_CHECKPOINT, device=args.device)
            if args.baseline or student else factory)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n_scenes):
            s = generate_apartment(70000 + i)
            save_scene(s, Path(tmp) / "scenes" / s.name)
        cfg = EvalConfig(episodes_per_scene=min(per_scene, args.episodes), resolution=args.resolution)
        paper = replace(cfg, protocol=cfg.protocol.paper_sampling())
        if student:                                        # a student samples in its own DDIM steps only
            cfg = replace(cfg, protocol=replace(cfg.protocol, sampler="ddim", denoise_steps=student))
        # the kit's sampling in lock-step, the same one episode at a time, the paper's one episode at a time
        mine = "student" if student else "kit"
        for name, c, batch in ((mine, cfg, args.batch), (mine, cfg, 1), ("paper", paper, 1)):
            load0 = os.getloadavg()[0]
            t0, c0 = time.perf_counter(), _cpu()
            runner.evaluate(base if name == "paper" else factory, Path(tmp) / "scenes", Path(tmp) / f"{name}{batch}",
                            c, workers=args.workers, progress=False, batch=batch)
            dt, cpu = time.perf_counter() - t0, _cpu() - c0
            recs = read_records(Path(tmp) / f"{name}{batch}" / "episodes.jsonl")
            out[name, batch] = (dt, cpu, recs)
            inf = sum(r["inferences"] for r in recs)
            p = c.protocol
            print(f"{name} sampling ({p.n_samples} x {p.sampler.upper()} {p.denoise_steps or 'all'} steps), batch "
                  f"{batch:2d}: {len(recs)} episodes in {dt:.0f} s = {60 * len(recs) / dt:.1f} episodes per "
                  f"minute ({args.workers} workers, {inf} inferences); CPU {cpu:.0f} s = {60 * len(recs) / cpu:.1f} "
                  f"episodes per CPU-minute, {cpu / max(inf, 1) * 1e3:.0f} ms per inference incl. simulation and "
                  f"job set-up; SR {100 * np.mean([r['success'] for r in recs]):.1f}; load average {load0:.1f} -> "
                  f"{os.getloadavg()[0]:.1f}")
    (tb, cb, rb), (t1, c1, r1), (tp, cp, _) = out[mine, args.batch], out[mine, 1], out["paper", 1]
    key = lambda r: r["episode_id"]  # noqa: E731
    same = [{k: v for k, v in r.items() if k != "seconds"} for r in sorted(rb, key=key)] == \
           [{k: v for k, v in r.items() if k != "seconds"} for r in sorted(r1, key=key)]
    print(f"lock-step batch {args.batch} vs one episode at a time: {t1 / tb:.2f}x the episodes per minute, "
          f"{c1 / cb:.2f}x per CPU-second (what the wall ratio would be on an idle machine); records identical: {same}")
    print(f"the {mine}'s sampling at batch {args.batch} vs the paper's one episode at a time: {tp / tb:.2f}x the "
          f"episodes per minute, {cp / cb:.2f}x per CPU-second (goal >= 3x)")
    return 0


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
