"""Evaluation: memory over many episodes, and time per step of each stage of the protocol.

`python -m floverse_lite.bench evaluate --episodes 500` runs that many
PointNav episodes of one agent through `evaluation.runner.evaluate` in this
process (generated apartments, 10 episodes each, jobs of 10 episodes) and
prints the resident memory after each job: it must not grow with the number
of episodes. It also prints the mean time per inference and per executed
waypoint (simulator step: motion check and render) from the records.
"""
from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path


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
    ap.add_argument("--agent", default="straight", help="a baseline name")
    ap.add_argument("--resolution", type=int, default=96)
    args = ap.parse_args(argv)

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
        jobs_done, samples = [0], []
        original = runner.run_job

        def measured(job):                       # the runner's job, with memory read after each
            out = original(job)
            jobs_done[0] += 1
            samples.append((jobs_done[0] * per_scene, rss_mb()))
            return out

        runner.run_job = measured
        t0 = time.perf_counter()
        try:
            s = runner.evaluate(args.agent, Path(tmp) / "scenes", Path(tmp) / "out", cfg, progress=False)
        finally:
            runner.run_job = original
        dt = time.perf_counter() - t0
        recs = read_records(Path(tmp) / "out" / "episodes.jsonl")
    steps = sum(r["steps"] for r in recs)
    infer = sum(r["inferences"] for r in recs)
    print(f"{len(recs)} episodes of {args.agent} in {n_scenes} apartments, one process: {dt:.0f} s "
          f"({dt / len(recs):.2f} s per episode incl. maps), {steps} waypoint steps, {infer} inferences")
    print(f"episode time only: {sum(r['seconds'] for r in recs) / steps * 1e3:.1f} ms per waypoint step, "
          f"{sum(r['seconds'] for r in recs) / infer * 1e3:.1f} ms per inference (agent + its 10 steps)")
    first = samples[min(2, len(samples) - 1)][1]
    print("resident memory (MB) after episodes: " + ", ".join(f"{n}: {m:.0f}" for n, m in samples[::5]))
    print(f"growth from episode {samples[min(2, len(samples) - 1)][0]} to {samples[-1][0]}: "
          f"{samples[-1][1] - first:+.1f} MB; SR {100 * s['by_goal_type']['point']['sr']:.1f}")
    return 0
