"""The sampler grid in closed loop: SR, SPL, collisions and time of fewer denoising steps and samples.

`python -m floverse_lite.bench samplers --out DIR` evaluates one learned agent (default: the bundled
ThreeDiff) on the same development episodes (apartments 70000 and up, made in DIR/dev_scenes when no
`--scenes` is given) under every setting of `experiments.samplers` (DDPM 10 and DDIM 5, 3, 2 steps, each
with 30, 16 and 8 samples), with the paper's mean and with the kit's seen check, and writes
DIR/samplers.md: one table per aggregation, each setting paired with the paper's 30 x 10 DDPM preset on
the same episodes. Each run is an `evaluate` process in DIR/AGGREGATION/SETTING (rerunning resumes);
`--table-only` rewrites the table from the records. The evaluation apartments are refused.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from ..evaluation.development import check_not_evaluation, develop_scenes
from ..evaluation.runner import EvalConfig
from ..experiments.commands import evaluate_argv
from ..experiments.samplers import AGGREGATIONS, GRID_SAMPLES, GRID_STEPS, bundle_records, grid_markdown, grid_rows, \
    grid_runs, grid_settings
from ..fileio import atomic_write
from ..samples import THREEDIFF_CHECKPOINT


def _steps(text: str) -> tuple:
    """"ddpm:10,ddim:5" -> (("ddpm", 10), ("ddim", 5))."""
    try:
        return tuple((s.split(":")[0], int(s.split(":")[1])) for s in text.split(","))
    except (IndexError, ValueError):
        raise argparse.ArgumentTypeError(f"expected SAMPLER:K,... (e.g. ddpm:10,ddim:5), got {text!r}") from None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench samplers", description=__doc__.split("\n")[0])
    ap.add_argument("--agent", default=str(THREEDIFF_CHECKPOINT), help="a planner checkpoint (default: the bundled "
                    "ThreeDiff)")
    ap.add_argument("--out", required=True, help="output folder (runs, dev_scenes, samplers.md)")
    ap.add_argument("--scenes", help="development scene folder (default: OUT/dev_scenes, made when missing)")
    ap.add_argument("--dev-n", type=int, default=10, help="development apartments to make (default %(default)s)")
    ap.add_argument("--goal-types", default="point,object,image", help="default %(default)s")
    ap.add_argument("--episodes-per-scene", type=int, default=9,
                    help="episodes per scene, the goal types in turn (default %(default)s: 3 of each of three)")
    ap.add_argument("--steps", type=_steps, default=GRID_STEPS,
                    help="sampler:K pairs (default: " + ",".join(f"{s}:{k}" for s, k in GRID_STEPS) + ")")
    ap.add_argument("--sizes", default=",".join(map(str, GRID_SAMPLES)),
                    help="samples per inference, comma-separated (default %(default)s)")
    ap.add_argument("--aggregations", default=",".join(AGGREGATIONS), help="default %(default)s")
    ap.add_argument("--workers", type=int, default=2, help="processes per run (default %(default)s)")
    ap.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"), help="default %(default)s")
    ap.add_argument("--table-only", action="store_true", help="only rewrite OUT/samplers.md from the records")
    ap.add_argument("--bundle", metavar="DIR", help="also copy the records, without walked positions, to DIR (as "
                    "data_samples/results/samplers is made)")
    args = ap.parse_args(argv)

    out = Path(args.out)
    scenes = Path(args.scenes) if args.scenes else out / "dev_scenes"
    if not args.table_only and not any(scenes.glob("*/scene.json")):
        develop_scenes(scenes, args.dev_n, progress=True)
    check_not_evaluation(scenes)
    base = EvalConfig(goal_types=tuple(args.goal_types.split(",")), episodes_per_scene=args.episodes_per_scene)
    settings = grid_settings(args.steps, tuple(int(n) for n in args.sizes.split(",")))
    runs = grid_runs(args.agent, str(scenes), out, base, settings, tuple(args.aggregations.split(",")),
                     workers=args.workers, device=args.device)
    for i, (agg, s, run) in enumerate(runs, 1):
        if args.table_only:
            break
        t0 = time.time()
        print(f"[{i}/{len(runs)}] {agg} {s.label}", flush=True)
        done = subprocess.run(evaluate_argv(run), stdout=subprocess.DEVNULL)
        if done.returncode:
            print(f"  evaluate failed (exit {done.returncode}); its folder {run.out} keeps what it wrote",
                  file=sys.stderr)
        print(f"  {time.time() - t0:.0f} s, load {os.getloadavg()[0]:.1f}", flush=True)
    if args.bundle:
        print(f"bundled {len(bundle_records(runs, args.bundle))} runs' records in {args.bundle}")
    table = grid_markdown(grid_rows(runs))
    atomic_write(out / "samplers.md", table.encode())
    print(table)
    return 0
