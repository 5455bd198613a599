"""`reproduce`: the whole pipeline to the paper-style tables, resumable stage by stage.

`python -m floverse_lite reproduce --out DIR` runs, skipping what a previous
run finished (every stage writes its outputs before the next starts, and each
evaluation resumes episode by episode):

1. scenes:   DIR/scenes/train (apartments seeded 0..) and DIR/scenes/eval (seeded 50000..: never trained on);
2. dataset:  `collect` on the train scenes into DIR/dataset;
3. train:    every variant with the `train` command into DIR/checkpoints/<variant>/ (`--workers` of
             them at a time, one torch thread each; the log is DIR/checkpoints/<variant>/train.log);
4. evaluate: the classical agents on PointNav and every checkpoint on its goal types (a single-modality
             planner on its own, the others on all three; ThreeDiff also without its refiner), in
             the eval scenes, into DIR/eval/<goal>/<agent>/;
5. sweeps:   pose noise and wrong plans for the A* agents and the checkpoints, DIR/sweeps/;
6. tables:   DIR/results.md (Tables 2, 3, 4, 6 with 95% intervals beside the paper's numbers, the
             difficulty split, outcomes) and DIR/sweeps.png.

`--quick` does the same on the bundled sample apartments and checkpoints
(data_samples/) with few episodes (learned agents: one per apartment and goal
type, every goal type for ThreeDiff and PointNav for the other rows): a smoke
run of every stage in minutes, not a measurement.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from ..evaluation.variants import VARIANTS, checkpoint_name

EVAL_SEED = 50000
LEARNED_BATCH = 8     # learned agents' episodes in lock-step (evaluate --batch's default; the same records)


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="the whole pipeline to the paper-style tables (resumable)")
    p.add_argument("--out", required=True, help="output folder (rerun the same command to resume)")
    p.add_argument("--quick", action="store_true", help="bundled samples and checkpoints, few episodes (minutes)")
    p.add_argument("--train-scenes", type=int, default=200, help="apartments to train on (full run)")
    p.add_argument("--episodes-per-scene", type=int, default=5, help="expert episodes per training apartment")
    p.add_argument("--eval-scenes", type=int, default=40, help="unseen apartments to evaluate in (full run)")
    p.add_argument("--episodes", type=int, default=200, help="episodes per goal type and agent (full run)")
    p.add_argument("--train-steps", type=int, default=1500, help="planner steps per variant (full run)")
    p.add_argument("--refiner-steps", type=int, default=300, help="joint planner + refiner steps per variant (§5.3)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes")
    p.add_argument("--tables-only", action="store_true",
                   help="only write DIR/results.md from the evaluations under DIR/eval/<goal>/<agent>/ (made by "
                        "this command or by `evaluate --out DIR/eval/<goal>/<agent>`); runs nothing")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..evaluation.runner import EvalConfig
    from ..samples import SAMPLE_SCENES, SAMPLES_DIR

    out = Path(args.out)
    t0 = time.perf_counter()
    say = lambda msg: print(f"[{time.perf_counter() - t0:6.0f} s] {msg}", flush=True)  # noqa: E731
    if args.tables_only:
        from ..evaluation.tables import learned_names, rows_from_folder

        rows = rows_from_folder(out / "eval")
        if not rows:
            from ..errors import FloverseError

            raise FloverseError(f"no evaluation summaries under {out / 'eval'}/<goal>/<agent>/summary.json")
        _write_results(out, rows, {}, learned_names(rows), time.perf_counter() - t0, args)
        say(f"wrote {out / 'results.md'} from {len(rows)} agents under {out / 'eval'}")
        return 0
    if args.quick:
        eval_scenes, ckpt_dir = _subset(SAMPLE_SCENES, out / "scenes" / "quick", 3), None
        per_scene, sweep_points = 2, {"pose_xy": (0.0, 0.25)}
        sweep_scenes = _subset(SAMPLE_SCENES, out / "scenes" / "quick_sweep", 2)
    else:
        eval_scenes, ckpt_dir = _scenes_and_training(args, out, say)
        per_scene = max(1, -(-args.episodes // args.eval_scenes))
        sweep_points, sweep_scenes = None, _subset(eval_scenes, out / "scenes" / "sweep", 8)
    # --quick: the bundled planners at the top of data_samples/ (data_samples/checkpoints/ holds the
    # refiner, which is not an agent by itself)
    checkpoints = sorted(SAMPLES_DIR.glob("*.pt")) if args.quick else find_checkpoints(ckpt_dir)
    say(f"evaluating in {eval_scenes} ({per_scene} episodes per scene); checkpoints: "
        f"{', '.join(c.name for c in checkpoints) or 'none'}")
    rows = _evaluate_all(checkpoints, eval_scenes, out / "eval", per_scene, args.workers, say,
                         learned_per_scene=1 if args.quick else per_scene, quick=args.quick)
    curves = _sweeps(checkpoints, sweep_scenes, out / "sweeps", EvalConfig(episodes_per_scene=min(per_scene, 5)),
                     sweep_points, args.workers, say, quick=args.quick)
    _write_results(out, rows, curves, [checkpoint_name(c) for c in checkpoints], time.perf_counter() - t0, args)
    say(f"wrote {out / 'results.md'} and {out / 'sweeps.png'}")
    return 0


def _scenes_and_training(args, out: Path, say):
    """Stages 1-3 of the full run; returns (eval scene folder, checkpoint folder)."""
    import sys

    from ..data.collect import CollectConfig, collect
    from ..data.recovery import add_recovery
    from ..geometry.sceneio import save_scene
    from ..geometry.scenes import ApartmentConfig, generate_apartment

    varied = ApartmentConfig(appearance="varied")   # the datasets use varied appearance (README, "Scenes")
    for split, n, seed in (("train", args.train_scenes, 0), ("eval", args.eval_scenes, EVAL_SEED)):
        d = out / "scenes" / split
        for i in range(n):
            s = generate_apartment(seed + i, varied)
            if not (d / s.name / "scene.json").is_file():
                save_scene(s, d / s.name)
        say(f"scenes/{split}: {n} apartments")
    summary = collect(out / "scenes" / "train", out / "dataset",
                      CollectConfig(episodes_per_scene=args.episodes_per_scene), workers=args.workers)
    say(f"dataset: {summary['episodes']} episodes, {summary['frames']} frames")
    # recovery samples, half of them where the safety mechanism leaves an agent (README, "The planner")
    r = add_recovery(out / "dataset", out / "scenes" / "train", per_episode=6, contact_fraction=0.5, progress=False)
    say(f"recovery: {r['samples']} samples")
    ckpts = out / "checkpoints"
    todo = [n for n in VARIANTS if not ((ckpts / n / "checkpoint.pt").is_file() and (ckpts / n / "done").is_file())]
    # the recipe of the bundled planner (README, "The planner"): lr 1e-3 for a short run, one torch thread,
    # recovery samples, then the joint planner + refiner stage
    run_parallel({n: [sys.executable, "-m", "floverse_lite", "train", "--data", str(out / "dataset"),
                      "--out", str(ckpts / n), "--steps", str(args.train_steps), "--batch-size", "64", "--lr", "1e-3",
                      "--threads", "1", "--recovery", "--refiner", "--refiner-steps", str(args.refiner_steps),
                      *VARIANTS[n].train_args] for n in todo}, ckpts, args.workers, say)
    return out / "scenes" / "eval", ckpts


def run_parallel(commands: dict, folder: Path, workers: int, say) -> None:
    """Run commands {name: argv} `workers` at a time (one torch thread each, so a core each).

    Each writes its output to folder/<name>/train.log; folder/<name>/done (its seconds) marks it finished, so a
    rerun skips it. A failed command stops the others and raises, naming its log.
    """
    import subprocess

    from ..fileio import atomic_write

    todo, running = list(commands.items()), []
    while todo or running:
        while todo and len(running) < max(1, workers):
            name, cmd = todo.pop(0)
            say(f"start {name}")
            (folder / name).mkdir(parents=True, exist_ok=True)
            log = open(folder / name / "train.log", "a")  # noqa: SIM115 (closed when the process ends)
            running.append((name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), time.perf_counter(),
                            log))
        time.sleep(0.2)
        for item in list(running):
            name, proc, t, log = item
            if proc.poll() is None:
                continue
            running.remove(item)
            log.close()
            if proc.returncode != 0:
                for _, other, _, other_log in running:
                    other.terminate()
                    other.wait()
                    other_log.close()
                raise subprocess.CalledProcessError(proc.returncode, f"{name} (log: {folder / name / 'train.log'})")
            atomic_write(folder / name / "done", f"{time.perf_counter() - t:.0f} s\n".encode())
            say(f"finished {name} in {time.perf_counter() - t:.0f} s")


def find_checkpoints(folder: Path) -> list[Path]:
    """Checkpoints in `folder`: NAME.pt files and NAME/checkpoint.pt run folders, sorted by name."""
    if not folder.is_dir():
        return []
    return sorted(list(folder.glob("*.pt")) + list(folder.glob("*/checkpoint.pt")), key=checkpoint_name)


def _subset(scenes: Path, where: Path, n: int) -> Path:
    """A folder of links to the first n scenes of `scenes` (the sweeps run on fewer apartments)."""
    where.mkdir(parents=True, exist_ok=True)
    for p in sorted(q for q in scenes.iterdir() if (q / "scene.json").is_file())[:n]:
        link = where / p.name
        if not link.exists():
            link.symlink_to(p.resolve(), target_is_directory=True)
    return where


def _evaluate_all(checkpoints, scenes, out: Path, per_scene: int, workers: int, say,
                  learned_per_scene: int | None = None, quick: bool = False) -> dict:
    from dataclasses import replace

    from ..evaluation.learned import learned_factory
    from ..evaluation.protocol import ProtocolConfig
    from ..evaluation.runner import EvalConfig, evaluate
    from ..evaluation.tables import BASELINE_ROWS
    from ..evaluation.variants import goal_types

    rows = {}
    base = EvalConfig(episodes_per_scene=per_scene)
    for agent, _ in BASELINE_ROWS:
        rows[agent] = evaluate(agent, scenes, out / "point" / agent, base, workers=workers, progress=False)
        say(f"{agent}: PointNav SR {100 * rows[agent]['by_goal_type']['point']['sr']:.1f}")
    for ck in checkpoints:
        from ..models.checkpoint import peek

        # w/o refiner only for ThreeDiff (Table 6's row), where it has one
        name = checkpoint_name(ck)
        has_refiner = name == "threediff" and peek(ck).has_refiner
        for refine in (True, False) if has_refiner else (True,):
            f = learned_factory(ck, refine=refine, label=name + ("" if refine else "-no-refiner"))
            for goal in goal_types(name, refine, quick):
                cfg = replace(base, goal_types=(goal,), protocol=ProtocolConfig(),
                              episodes_per_scene=learned_per_scene or per_scene)
                s = evaluate(f, scenes, out / goal / f.label, cfg, workers=workers, progress=False,
                             batch=LEARNED_BATCH)
                rows.setdefault(f.label, {"by_goal_type": {}, "labels": s["labels"]})["by_goal_type"].update(
                    s["by_goal_type"])
            say(f"{f.label}: " + ", ".join(f"{g} SR {100 * t['sr']:.1f}" for g, t in
                                           rows[f.label]["by_goal_type"].items()))
    return rows


def _sweeps(checkpoints, scenes, out: Path, base, points, workers: int, say, quick: bool = False) -> dict:
    from ..evaluation.learned import learned_factory
    from ..evaluation.sweeps import SWEEPS, run_sweep

    agents = [("astar-plan", "A* plan")] * (not quick) + [("astar-plan-depth", "A* plan + depth")]
    agents += [(learned_factory(c, label=checkpoint_name(c)), checkpoint_name(c)) for c in checkpoints
               if checkpoint_name(c) == "threediff"]
    curves = {}
    for sweep, values in (points or SWEEPS).items():
        for agent, name in agents:
            curves.setdefault(sweep, {})[name] = run_sweep(agent, scenes, out / name.replace(" ", "_"), sweep,
                                                           base, values, workers, batch=LEARNED_BATCH)
        say(f"sweep {sweep}: " + "; ".join(f"{n} " + " ".join(f"{r['value']:g}:{100 * r['sr']:.0f}"
                                                             for r in rs) for n, rs in curves[sweep].items()))
    return curves


def _write_results(out: Path, rows: dict, curves: dict, names: list[str], seconds: float, args) -> None:
    """DIR/results.md (`tables.paper_tables` of `rows`, learned variants `names` in order) and DIR/sweeps.png."""
    import platform

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..evaluation.sweeps import UNITS
    from ..evaluation.tables import paper_tables
    from ..fileio import atomic_write
    from ..plots import plot_sweeps

    if getattr(args, "tables_only", False):
        parts = ["# floverse-lite results", "",
                 f"Tables written by `python -m floverse_lite reproduce --out {args.out} --tables-only` from the "
                 f"evaluations in {Path(args.out) / 'eval'}/<goal>/<agent>/ (each folder's run.json holds the "
                 "settings that made it).", ""]
    else:
        parts = [f"# floverse-lite reproduction ({'quick smoke run' if args.quick else 'full run'})", "",
                 f"Command: `python -m floverse_lite reproduce --out {args.out}{' --quick' if args.quick else ''}`; "
                 f"{seconds / 60:.1f} min on {platform.processor() or platform.machine()} "
                 f"({os.cpu_count()} CPUs), Python {platform.python_version()}.", ""]
    if not names:
        parts += ["No checkpoint was found, so the learned rows are empty (`-`).", ""]
    parts += paper_tables(rows, names, out / "eval").values()
    atomic_write(out / "results.md", "\n".join(parts).encode())
    if not curves:
        return
    fig = plot_sweeps({sweep: {n: [r for r in rs if r["goal_type"] == "point"] for n, rs in by_agent.items()}
                       for sweep, by_agent in curves.items()}, UNITS)
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    atomic_write(out / "sweeps.png", buf.getvalue())
