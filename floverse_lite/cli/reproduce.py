"""`reproduce`: the whole pipeline to the paper-style tables, as one resumable graph of jobs.

`python -m floverse_lite reproduce --out DIR` runs the jobs of `experiments.reproduction.full_jobs` (scenes,
dataset, the DAgger chain, every variant, the evaluations, the sweeps; that module says what each makes
where), skipping every job a previous run finished (each job's command also resumes its own work: a
training run from its checkpoint, an evaluation episode by episode), then writes DIR/results.md (or
`--page FILE`: the paper's Tables 2, 3, 4 and 7 with 95% intervals beside the paper's numbers, plan views,
difficulty, outcomes, paired comparisons, the stage times) and DIR/sweeps.png (`experiments.results`).

Jobs run `--workers` at a time, one core each (one torch thread); the classical evaluations fill the second
core while the chain, which is one job after another, holds the first. Each job's console is in
DIR/jobs/<name>.log; DIR/stages.md has the wall and summed minutes of every stage.

`--quick` does the evaluation stages on the bundled sample apartments and planners (data_samples/) with few
episodes: a smoke run of every evaluation job in minutes, not a measurement.
"""
from __future__ import annotations

import time
from dataclasses import fields
from pathlib import Path

from ..experiments.reproduction import ReproduceConfig
from .common import add_device, add_episodes, add_output, add_workers

SIZE = ReproduceConfig()      # the full run's defaults


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="the whole pipeline to the paper-style tables (resumable)")
    add_output(p, "DIR, the run's scenes, dataset, checkpoints, eval, sweeps and results.md (rerun the "
                         "same command to resume)")
    p.add_argument("--quick", action="store_true", help="bundled samples and planners, few episodes (minutes)")
    p.add_argument("--train-scenes", type=int, default=SIZE.train_scenes,
                   help="apartments to train on (full run; default %(default)s)")
    add_episodes(p, "expert episodes per training apartment", default=SIZE.episodes_per_scene)
    p.add_argument("--eval-scenes", type=int, default=SIZE.eval_scenes,
                   help="unseen apartments to evaluate in (full run; default %(default)s)")
    p.add_argument("--episodes", type=int, default=SIZE.episodes,
                   help="ThreeDiff's episodes per goal type (full run; default %(default)s)")
    p.add_argument("--episodes-other", type=int, default=SIZE.episodes_other,
                   help="episodes per goal type of every other row (full run; default %(default)s)")
    p.add_argument("--train-steps", type=int, default=SIZE.train_steps,
                   help="planner steps per training run (full run; default %(default)s)")
    p.add_argument("--refiner-steps", type=int, default=SIZE.refiner_steps,
                   help="joint planner + refiner steps (§5.3, the paper's Table 7; default %(default)s)")
    p.add_argument("--samples", type=int, default=SIZE.samples,
                   help="trajectories sampled per inference by the learned rows and the DAgger rounds "
                        "(ProtocolConfig.n_samples of each job; full run; default %(default)s, the paper's)")
    p.add_argument("--plan-rooms", action="store_true",
                   help="the kit's rooms channel (PlannerConfig.plan_rooms) on every planner that reads the "
                        "egocentric plan crop (full run; default: off)")
    add_workers(p, "jobs at a time, one core each", default=SIZE.workers)
    add_device(p)
    p.add_argument("--tables-only", action="store_true",
                   help="only write DIR/results.md from the evaluations under DIR/eval/<goal>/<agent>/ (made by "
                        "this command or by `evaluate --out DIR/eval/<goal>/<agent>`); runs nothing")
    p.add_argument("--page", metavar="FILE", default=None,
                   help="write the results page to FILE instead (default: DIR/results.md); the bundled full run's "
                        "page is docs/results.md")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..experiments.jobs import run_jobs
    from ..experiments.reproduction import full_jobs, quick_jobs
    from ..experiments.results import write_results

    from .. import validate

    out = Path(args.out)
    if args.page is not None:
        validate.writable_dir(Path(args.page).parent, "the folder of --page")
    t0 = time.perf_counter()
    say = lambda msg: print(f"[{time.perf_counter() - t0:6.0f} s] {msg}", flush=True)  # noqa: E731
    if not args.tables_only:
        size = ReproduceConfig(**{f.name: getattr(args, f.name) for f in fields(ReproduceConfig)})
        jobs = quick_jobs(out, args.device) if args.quick else full_jobs(size, out)
        say(f"{len(jobs)} jobs, {args.workers} at a time; logs in {out / 'jobs'}")
        # one torch thread per job: `workers` jobs use `workers` cores
        run_jobs(jobs, out / "jobs", args.workers, say, env={"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    page = write_results(out, args.out, args.tables_only, args.quick, args.workers, page=args.page)
    say(f"wrote {page}" + ("" if args.tables_only else f", {out / 'stages.md'}"))
    return 0
