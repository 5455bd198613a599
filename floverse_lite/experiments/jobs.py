"""A pipeline as a graph of commands: each runs when the jobs it needs have finished, `workers` cores at a time.

`reproduction.full_jobs` builds the whole run of `reproduce` as `Job`s (training, DAgger rounds, evaluations,
sweeps), and `run_jobs` runs them. Each job is one subprocess; its console goes to FOLDER/<name>.log and, when it
exits with status 0, FOLDER/<name>.done records {"stage", "start", "end", "seconds"} (epoch seconds). A rerun
skips every job with a .done file, so an interrupted run resumes where it stopped; every command the kit runs here
resumes its own work too (a training run from its last checkpoint, an evaluation episode by episode).

A job stopped with its run (a kill, the end of a session) leaves FOLDER/<name>.running, its start and the last
time the runner saw it alive (refreshed every 10 s); the next run keeps that interval as an earlier attempt,
and the .done file lists every attempt, so a job resumed over several runs is timed over all of them.

`stage_times(FOLDER)` reads the .done files back: per stage, the jobs, their summed minutes (core-minutes: a
job holds `cores` cores) and the stage's wall time, the time during which at least one of its jobs ran. Stages
overlap (the classical evaluations run beside the training chain), so the walls add up to more than the run's
own wall time, which is the union over every job and leaves out the pauses between a stop and its resume.
"""
from __future__ import annotations

import json
import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable


@dataclass
class Job:
    name: str                        # unique; may hold "/" (its log is FOLDER/<name>.log)
    argv: list                       # the command
    stage: str                       # the stage it is timed under
    after: tuple = ()                # names of the jobs it needs
    cores: int = 1                   # cores it holds while it runs (never more than `workers`)
    before: Callable | None = None   # called in this process right before the command starts


BEAT = 10.0      # seconds between a running job's .running updates


def _done(folder: Path, name: str) -> Path:
    return folder / f"{name}.done"


def _earlier_attempts(folder: Path, name: str) -> list[list[float]]:
    """[start, last seen] of each earlier run's attempt at job `name` (from its .running file)."""
    p = folder / f"{name}.running"
    if not p.is_file():
        return []
    return json.loads(p.read_text()).get("attempts", [])


def _beat(folder: Path, name: str, stage: str, attempts: list, start: float) -> None:
    from ..fileio import atomic_write_json

    atomic_write_json(folder / f"{name}.running", {"stage": stage, "attempts": [*attempts, [start, time.time()]]})


def run_jobs(jobs: list[Job], folder, workers: int, say, env: dict | None = None) -> None:
    """Run `jobs` on `workers` cores, skipping those already done. Among the jobs whose `after` are done, the
    first in list order starts first, and one that waits for cores (a `cores=2` job while one core is busy)
    holds back those after it, so a wide job is never starved by a stream of narrow ones.

    A job whose `after` names a job that is not in `jobs` and not done is an error. A failed command stops the
    others and raises CalledProcessError naming its log; the finished jobs keep their .done files.
    """
    from ..fileio import atomic_write_json

    folder = Path(folder)
    names = {j.name for j in jobs}
    if len(names) != len(jobs):
        raise ValueError("two jobs share a name")
    finished = {j.name for j in jobs if _done(folder, j.name).is_file()}
    for j in jobs:
        missing = [a for a in j.after if a not in names and not _done(folder, a).is_file()]
        if missing:
            raise ValueError(f"job {j.name!r} needs {missing}, which are neither jobs of this run nor done")
    todo = [j for j in jobs if j.name not in finished]
    workers = max(1, workers)
    running: list[tuple[Job, subprocess.Popen, float, object]] = []
    earlier: dict[str, list] = {}            # each started job's attempts in earlier runs
    last_beat = time.time()
    while todo or running:
        free = workers - sum(min(j.cores, workers) for j, *_ in running)
        for j in list(todo):
            if not all(a in finished or a not in names for a in j.after):
                continue
            if min(j.cores, workers) > free:
                break                   # a ready job waits for its cores; later jobs do not overtake it
            todo.remove(j)
            free -= min(j.cores, workers)
            if j.before is not None:
                j.before()
            log = folder / f"{j.name}.log"
            log.parent.mkdir(parents=True, exist_ok=True)
            fh = open(log, "a")  # noqa: SIM115 (closed when the process ends)
            say(f"start {j.name}")
            proc = subprocess.Popen([str(a) for a in j.argv], stdout=fh, stderr=subprocess.STDOUT,
                                    env={**os.environ, **(env or {})})
            start = time.time()
            earlier[j.name] = _earlier_attempts(folder, j.name)
            _beat(folder, j.name, j.stage, earlier[j.name], start)
            running.append((j, proc, start, fh))
        if not running:
            stuck = ", ".join(j.name for j in todo)
            raise RuntimeError(f"jobs {stuck} wait on each other")
        time.sleep(0.5)
        beat = time.time() - last_beat > BEAT
        last_beat = time.time() if beat else last_beat
        for item in list(running):
            j, proc, start, fh = item
            if proc.poll() is None:
                if beat:
                    _beat(folder, j.name, j.stage, earlier[j.name], start)
                continue
            running.remove(item)
            fh.close()
            if proc.returncode != 0:
                for _, other, _, other_fh in running:
                    other.terminate()
                    other.wait()
                    other_fh.close()
                raise subprocess.CalledProcessError(proc.returncode, f"{j.name} (log: {folder / j.name}.log)")
            end = time.time()
            attempts = [*earlier[j.name], [start, end]]
            atomic_write_json(_done(folder, j.name), {"stage": j.stage, "start": start, "end": end, "attempts": attempts,
                                                       "seconds": round(sum(b - a for a, b in attempts), 1)})
            (folder / f"{j.name}.running").unlink(missing_ok=True)
            finished.add(j.name)
            say(f"finished {j.name} in {end - start:.0f} s")


def _union(intervals: list[tuple[float, float]]) -> float:
    """Seconds covered by at least one of the (start, end) intervals."""
    total, reach = 0.0, -float("inf")
    for a, b in sorted(intervals):
        if b > reach:
            total += b - max(a, reach)
            reach = b
    return total


def stage_times(folder) -> dict:
    """{stage: {"jobs", "core_min", "wall_min"}} from FOLDER's .done files, in the order stages first started,
    plus "all": the run's wall minutes (the union over every job)."""
    done = [json.loads(p.read_text()) for p in sorted(Path(folder).rglob("*.done"))]
    by: dict[str, list] = {}
    for d in sorted(done, key=lambda d: d.get("attempts", [[d["start"]]])[0][0]):     # by first start
        by.setdefault(d["stage"], []).append(d)
    spans = lambda ds: [tuple(a) for d in ds for a in d.get("attempts", [(d["start"], d["end"])])]  # noqa: E731
    out = {s: {"jobs": len(ds), "core_min": sum(d["seconds"] for d in ds) / 60, "wall_min": _union(spans(ds)) / 60}
           for s, ds in by.items()}
    out["all"] = {"jobs": len(done), "core_min": sum(d["seconds"] for d in done) / 60,
                  "wall_min": _union(spans(done)) / 60}
    return out


def stage_table(times: dict) -> str:
    """`stage_times` as a Markdown table."""
    rows = ["| stage | jobs | wall min | job min (summed) |", "|---|---|---|---|"]
    rows += [f"| {'whole run' if s == 'all' else s} | {t['jobs']} | {t['wall_min']:.1f} | {t['core_min']:.1f} |"
             for s, t in times.items()]
    return "\n".join(rows) + "\n"
