"""`reproduce`: the whole pipeline to the paper-style tables, as one resumable graph of jobs (`cli.jobs`).

`python -m floverse_lite reproduce --out DIR` runs, skipping every job a previous run finished (each job's
command also resumes its own work: a training run from its checkpoint, an evaluation episode by episode):

1. scenes:   DIR/scenes/train (varied apartments seeded 1000.., the bundled planner's) and DIR/scenes/eval
             (seeded 50000..: never trained on);
2. dataset:  `collect` on the train scenes into DIR/dataset (6 expert episodes per apartment);
3. chain:    the second recipe's DAgger chain (README, "The second recipe"): a point-only round-0 planner, DAgger
             round 1 on its states, the round-1 all-goal planner, DAgger round 2 on its states (each round in
             `--workers` processes over disjoint train scenes);
4. variants: every planner variant (`variants.VARIANTS`) trained on the expert's samples and both DAgger rounds,
             and ThreeDiff continued with 300 joint planner + refiner steps (§5.3, Table 6);
5. evaluate: the classical agents on PointNav and every variant on its goal types in the eval scenes
             (ThreeDiff at least `--episodes` per goal type, with the mean and with the seen check; the other
             rows at least `--episodes-other`, ThreeDiff's episodes in every N-th apartment), into
             DIR/eval/<goal>/<agent>/;
6. sweeps:   pose noise and wrong plans for the A* agents and ThreeDiff, DIR/sweeps/<agent>/<sweep>/<value>/;
7. tables:   DIR/results.md (Tables 2, 3, 4, 6 with 95% intervals beside the paper's numbers, plan views,
             difficulty, outcomes, paired comparisons, the stage times) and DIR/sweeps.png.

Jobs run `--workers` at a time, one core each (one torch thread); the classical evaluations fill the second
core while the chain, which is one job after another, holds the first. Each job's console is in
DIR/jobs/<name>.log; DIR/stages.md has the wall and summed minutes of every stage.

`--quick` does the evaluation stages on the bundled sample apartments and planners (data_samples/) with few
episodes: a smoke run of every evaluation job in minutes, not a measurement.
"""
from __future__ import annotations

import math
import os
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..evaluation.variants import BUNDLED, JOINT, RECIPE_ARGS, VARIANTS, goal_types
from .common import add_episodes, add_output, add_workers
from .jobs import Job, run_jobs, stage_table, stage_times

TRAIN_SEED, EVAL_SEED = 1000, 50000
LEARNED_BATCH = 8      # learned agents' episodes in lock-step (evaluate --batch's default; the same records)
SEEN = "-seen"                         # label suffix: evaluated with --aggregation seen
SWEEP_SCENES = 8                       # the sweeps run in the first 8 eval apartments, 5 PointNav episodes each
SWEEP_VALUES = {"classical": {"pose_xy": (0.1, 0.25, 0.5), "plan_shift": (0.25, 0.5, 1.0),
                              "plan_rotate": (2.0, 5.0, 10.0)},
                "learned": {"pose_xy": (0.25, 0.5), "plan_shift": (0.5, 1.0), "plan_rotate": (5.0, 10.0)}}


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="the whole pipeline to the paper-style tables (resumable)")
    add_output(p, "DIR, the run's scenes, dataset, checkpoints, eval, sweeps and results.md (rerun the "
                         "same command to resume)")
    p.add_argument("--quick", action="store_true", help="bundled samples and planners, few episodes (minutes)")
    p.add_argument("--train-scenes", type=int, default=200,
                   help="apartments to train on (full run; default %(default)s)")
    add_episodes(p, "expert episodes per training apartment", default=6)
    p.add_argument("--eval-scenes", type=int, default=40,
                   help="unseen apartments to evaluate in (full run; default %(default)s)")
    p.add_argument("--episodes", type=int, default=200,
                   help="ThreeDiff's episodes per goal type (full run; default %(default)s)")
    p.add_argument("--episodes-other", type=int, default=100,
                   help="episodes per goal type of every other row (full run; default %(default)s)")
    p.add_argument("--train-steps", type=int, default=2500,
                   help="planner steps per training run (full run; default %(default)s)")
    p.add_argument("--refiner-steps", type=int, default=300,
                   help="joint planner + refiner steps (§5.3, Table 6; default %(default)s)")
    add_workers(p, "jobs at a time, one core each", default=2)
    p.add_argument("--tables-only", action="store_true",
                   help="only write DIR/results.md from the evaluations under DIR/eval/<goal>/<agent>/ (made by "
                        "this command or by `evaluate --out DIR/eval/<goal>/<agent>`); runs nothing")
    p.set_defaults(func=run)


def run(args) -> int:
    out = Path(args.out)
    t0 = time.perf_counter()
    say = lambda msg: print(f"[{time.perf_counter() - t0:6.0f} s] {msg}", flush=True)  # noqa: E731
    if not args.tables_only:
        jobs = quick_jobs(out) if args.quick else full_jobs(args, out)
        say(f"{len(jobs)} jobs, {args.workers} at a time; logs in {out / 'jobs'}")
        # one torch thread per job: `workers` jobs use `workers` cores
        run_jobs(jobs, out / "jobs", args.workers, say, env={"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    write_results(out, args)
    say(f"wrote {out / 'results.md'}" + ("" if args.tables_only else f", {out / 'stages.md'}"))
    return 0


def _cli(*argv) -> list:
    return [sys.executable, "-m", "floverse_lite", *map(str, argv)]


def full_jobs(args, out: Path) -> list[Job]:
    """Every job of the full run, in the order they are preferred when several are ready."""
    sc, ds, ck = out / "scenes", out / "dataset", out / "checkpoints"
    jobs = [Job("scenes/train", _cli("scenes", "--n", args.train_scenes, "--seed", TRAIN_SEED, "--out",
                                     sc / "train", "--appearance", "varied"), "scenes"),
            Job("scenes/eval", _cli("scenes", "--n", args.eval_scenes, "--seed", EVAL_SEED, "--out", sc / "eval",
                                    "--appearance", "varied"), "scenes"),
            Job("dataset", _cli("collect", "--scenes", sc / "train", "--out", ds, "--episodes-per-scene",
                                args.episodes_per_scene, "--workers", args.workers), "dataset",
                after=("scenes/train",), cores=args.workers)]
    recipe = [*RECIPE_ARGS, "--steps", args.train_steps]

    def train(name, *extra, after=("dataset",), stage="variants"):
        return Job(f"train/{name}", _cli("train", "--data", ds, "--out", ck / name, *recipe, *extra), stage,
                   after=after)

    shards = max(1, args.workers)

    def dagger(k, planner):
        # one round in `shards` processes over disjoint train scenes: the files one process makes (`dagger --shard`)
        return [Job(f"dagger/{k}/{i}", _cli("dagger", "--data", ds, "--scenes", sc / "train", "--checkpoint",
                                            ck / planner / "checkpoint.pt", "--round", k, "--episodes-per-scene", 3,
                                            "--shard", f"{i}/{shards}"), "chain", after=(f"train/{planner}",))
                for i in range(shards)]

    def rounds(k):
        return tuple(f"dagger/{k}/{i}" for i in range(shards))

    # the DAgger chain (README, "The second recipe"; data_samples/README.md has the same commands)
    jobs += [train("round0", "--modalities", "point", stage="chain"), *dagger(1, "round0"),
             train("round1", "--plan-view", "ego_route", "--dagger", 1, "--dagger-path", "none",
                   after=rounds(1), stage="chain"), *dagger(2, "round1")]
    jobs += [train(n, *v.train_args, "--dagger", 2, after=rounds(2)) for n, v in VARIANTS.items()]
    # Table 6: ThreeDiff's finished planner continued with the joint stage (train resumes a copy of its run)
    jobs.append(replace(train(JOINT, *VARIANTS["threediff"].train_args, "--dagger", 2, "--refiner", "--refiner-steps",
                              args.refiner_steps, after=("train/threediff",)),
                        before=lambda: _copy_run(ck / "threediff", ck / JOINT)))
    per = math.ceil(args.episodes / args.eval_scenes)        # ThreeDiff's episodes per apartment
    # the other rows: the same episodes per apartment in every N-th apartment, so their episodes are ThreeDiff's
    # (paired tables) and at least --episodes-other of them
    every = max(1, args.eval_scenes * per // max(1, args.episodes_other))
    while every > 1 and math.ceil(args.eval_scenes / every) * per < args.episodes_other:
        every -= 1
    learned = [("threediff", "", per, 1), ("threediff", SEEN, per, 1)]
    learned += [(n, s, per, every) for n in [*VARIANTS, JOINT] if n != "threediff"
                for s in ((SEEN,) if n == "threediff_wo_f" else ()) + ("",)]
    jobs += _eval_jobs(learned, {n: ck / n / "checkpoint.pt" for n in [*VARIANTS, JOINT]}, sc / "eval", out, per)
    jobs += _sweep_jobs(ck / "threediff" / "checkpoint.pt", _subset(sc / "eval", sc / "sweep", SWEEP_SCENES),
                        out, 5, SWEEP_VALUES, after=("scenes/eval",), learned_after=("train/threediff",))
    # ThreeDiff's own evaluations right after its training, before the other variants': the headline rows come
    # first, and a run stopped part way has them
    head = [j for j in jobs if j.name.startswith("eval/") and j.name.split("/")[-1] in ("threediff", "threediff" + SEEN)]
    rest = [j for j in jobs if j not in head]
    k = [j.name for j in rest].index("train/threediff") + 1
    return rest[:k] + head + rest[k:]


def quick_jobs(out: Path) -> list[Job]:
    """The evaluation jobs on 3 bundled sample apartments with the bundled planners: one learned episode per
    apartment (every goal type for ThreeDiff, PointNav for the others) and one sweep point on 2 apartments."""
    from ..samples import SAMPLE_SCENES, SAMPLES_DIR

    scenes = _subset(SAMPLE_SCENES, out / "scenes" / "quick", 3)
    ckpts = {BUNDLED.get(p.stem, p.stem): p for p in sorted(SAMPLES_DIR.glob("*.pt"))}
    learned = [(n, s, 1, 1) for n in ckpts for s in (("", SEEN) if n == "threediff" else ("",))]
    jobs = _eval_jobs(learned, ckpts, scenes, out, 2, after=(), quick=True)
    return jobs + _sweep_jobs(ckpts["threediff"], _subset(SAMPLE_SCENES, out / "scenes" / "quick_sweep", 2), out,
                              1, {"classical": {"pose_xy": (0.25,)}, "learned": {"pose_xy": (0.25,)}}, (), ())


def _evaluate(agent, scenes, folder: Path, goal: str, per_scene: int, *extra) -> list:
    return _cli("evaluate", "--agent", agent, "--scenes", scenes, "--out", folder, "--goal-types", goal,
                "--episodes-per-scene", per_scene, "--workers", 1, "--batch", LEARNED_BATCH, *extra)


def _eval_jobs(learned, ckpts: dict, scenes: Path, out: Path, classical_per_scene: int, after=None,
               quick: bool = False) -> list[Job]:
    """Evaluation jobs: (variant, label suffix, episodes per apartment, every N-th apartment) for each learned row
    on its goal types, then the classical agents on PointNav. A learned job waits for its variant's training
    (unless `after`)."""
    from ..evaluation.tables import BASELINE_ROWS

    jobs = []
    for name, suffix, per_scene, every in learned:
        label = name + suffix
        extra = (("--aggregation", "seen") if suffix == SEEN else ()) + (("--shard", f"0/{every}") if every > 1
                                                                          else ())
        for goal in goal_types(label, quick=quick):
            jobs.append(Job(f"eval/{goal}/{label}", _evaluate(ckpts[name], scenes, out / "eval" / goal / label, goal,
                                                              per_scene, *extra), "evaluate",
                            after=(f"train/{name}",) if after is None else after))
    for agent, _ in BASELINE_ROWS:
        jobs.append(Job(f"eval/point/{agent}", _evaluate(agent, scenes, out / "eval" / "point" / agent, "point",
                                                         classical_per_scene), "evaluate",
                        after=("scenes/eval",) if after is None else after))
    return jobs


def _sweep_jobs(threediff: Path, scenes: Path, out: Path, per_scene: int, values: dict, after: tuple,
                learned_after: tuple) -> list[Job]:
    """Sweep jobs: the unperturbed run (zero/0) and each value of values["classical"] for the A* agents and of
    values["learned"] for ThreeDiff (mean and seen); the A* jobs wait for `after`, ThreeDiff's also for
    `learned_after`."""
    agents = [("astar-plan", "astar-plan", (), "classical"), ("astar-plan-depth", "astar-plan-depth", (), "classical"),
              ("threediff", threediff, (), "learned"), ("threediff" + SEEN, threediff, ("--aggregation", "seen"),
                                                        "learned")]
    jobs = []
    for label, agent, extra, kind in agents:
        wait = after if kind == "classical" else (*after, *learned_after)
        points = [("zero", 0, ())] + [(s, v, ("--sweep", s, v)) for s, vs in values[kind].items() for v in vs]
        for sweep, v, f in points:
            folder = out / "sweeps" / label / sweep / f"{v:g}"
            jobs.append(Job(f"sweep/{label}/{sweep}/{v:g}", _evaluate(agent, scenes, folder, "point", per_scene,
                                                                      *extra, *f), "sweeps", after=wait))
    return jobs


def _copy_run(src: Path, dst: Path) -> None:
    """Start run folder `dst` from `src`'s checkpoint and log (once; `train` then resumes it)."""
    if not (dst / "checkpoint.pt").is_file():
        dst.mkdir(parents=True, exist_ok=True)
        for f in ("log.csv", "checkpoint.pt"):
            if (src / f).is_file():
                shutil.copy(src / f, dst / f".{f}.tmp")
                os.replace(dst / f".{f}.tmp", dst / f)


def _subset(scenes: Path, where: Path, n: int) -> Path:
    """A folder of links to the first n scenes of `scenes`. Made when the jobs are built, before the full run's
    eval apartments exist: then the links are to the names they will have (apartment_50000, ...)."""
    where.mkdir(parents=True, exist_ok=True)
    names = [f"apartment_{EVAL_SEED + i:05d}" for i in range(n)] if not scenes.is_dir() else \
        [p.name for p in sorted(q for q in scenes.iterdir() if (q / "scene.json").is_file())[:n]]
    for name in names:
        link = where / name
        if not link.is_symlink():
            link.symlink_to((scenes / name).resolve(), target_is_directory=True)
    return where


def write_results(out: Path, args) -> None:
    """DIR/results.md (`tables.paper_tables` of DIR/eval, `tables.sweep_tables` of DIR/sweeps, the stage
    times) and DIR/sweeps.png."""
    import platform

    from ..errors import FloverseError
    from ..evaluation.sweeps import curves_from_folder
    from ..evaluation.tables import learned_names, paper_tables, row_title, rows_from_folder, sweep_tables
    from ..fileio import atomic_write

    rows = rows_from_folder(out / "eval")
    if not rows:
        raise FloverseError(f"no evaluation summaries under {out / 'eval'}/<goal>/<agent>/summary.json")
    times = stage_times(out / "jobs") if (out / "jobs").is_dir() else {}
    if getattr(args, "tables_only", False):
        parts = ["# floverse-lite results", "",
                 f"Tables written by `python -m floverse_lite reproduce --out {args.out} --tables-only` from the "
                 f"evaluations in {out / 'eval'}/<goal>/<agent>/ (each folder's run.json holds the settings "
                 "that made it).", ""]
    else:
        parts = [f"# floverse-lite reproduction ({'quick smoke run' if args.quick else 'full run'})", "",
                 f"Command: `python -m floverse_lite reproduce --out {args.out}{' --quick' if args.quick else ''}`"
                 f" on {platform.processor() or platform.machine()} ({os.cpu_count()} CPUs), Python "
                 f"{platform.python_version()}, {args.workers} jobs at a time.", ""]
    if times:
        parts += ["**Stage times** (wall: while at least one of the stage's jobs ran; job minutes summed over "
                  "its jobs, one core each)", "", stage_table(times)]
        atomic_write(out / "stages.md", stage_table(times).encode())
    parts += paper_tables(rows, learned_names(rows), out / "eval").values()
    parts += sweep_tables(out / "sweeps").values()
    atomic_write(out / "results.md", "\n".join(parts).encode())
    curves = {s: {row_title(a): c for a, c in by.items()} for s, by in curves_from_folder(out / "sweeps").items()}
    if curves:
        _save_sweeps_png(out / "sweeps.png", curves)


def _save_sweeps_png(path: Path, curves: dict) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..evaluation.sweeps import UNITS
    from ..fileio import atomic_write
    from ..plots import plot_sweeps

    fig = plot_sweeps(curves, UNITS)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
