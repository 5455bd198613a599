"""Benchmark: one inference step of the planner (paper §6: 30 samples per step; REFERENCE §3: 0.09 s per stage on a GPU).

One step = a new 96 x 96 RGB-D frame resized and encoded (its features join the cache),
the condition, and N = 30 trajectories drawn in one batch by K = 10 denoising steps,
through `PlannerPolicy.sample` exactly as the evaluator calls it. Random weights (the
time does not depend on them), a point goal with the route view on a bundled floor plan
for lite, the global view for paper. Goal for lite: at most 45 ms per step on a laptop CPU.
Prints the best and the median of `--repeats` steps per config, and the parameter counts.

With the bundled refiner (data_samples/checkpoints/refiner.pt, §5.2; `--no-refiner` to skip) each step
also refines the N samples (depth -> BEV -> SDF, 10 denoising steps of the refiner's U-Net) and the
refiner's time and the two stages together are printed (goal for lite: at most 90 ms per step).

Run: python -m floverse_lite.bench planner [--configs lite,paper] [--samples 30] [--repeats 10] [--threads N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="floverse_lite.bench planner", description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="lite,paper")
    ap.add_argument("--samples", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--no-refiner", action="store_true", help="time the planner alone")
    ap.add_argument("--refiner", default=None,
                    help="refiner to time: a refiner checkpoint, or a planner checkpoint that holds one "
                         "(default data_samples/checkpoints/refiner.pt)")
    args = ap.parse_args(argv)

    import torch

    from ..geometry.floorplan import FloorPlan
    from ..models.planner import PlannerConfig, ThreeDiffPlanner, count_parameters
    from ..models.policy import PlannerPolicy
    from ..sim.episode import Task
    from ..models.checkpoint import load_refiner
    from ..samples import SAMPLES_DIR

    if args.threads:
        torch.set_num_threads(args.threads)
    plan = FloorPlan.load(SAMPLES_DIR / "dataset" / "scenes" / "apartment_0000" / "floorplan_0.png")
    goal = plan.pixel_to_world(np.array(plan.image.shape) / 2)
    rng = np.random.default_rng(0)
    refiner = None
    src = args.refiner or SAMPLES_DIR / "checkpoints" / "refiner.pt"
    if not args.no_refiner and (args.refiner or (SAMPLES_DIR / "checkpoints" / "refiner.pt").is_file()):
        refiner, _ = load_refiner(src)      # a refiner checkpoint, or a planner checkpoint holding one
    print(f"torch threads {torch.get_num_threads()}; {args.samples} samples x 10 denoising steps, new 96x96 frame")
    for name in args.configs.split(","):
        torch.manual_seed(0)
        cfg = PlannerConfig.named(name)
        pol = PlannerPolicy(ThreeDiffPlanner(cfg))
        pol.reset(Task("point", plan, goal))
        g = torch.Generator().manual_seed(0)
        pose = np.array([goal[0] - 2.0, goal[1], 0.0])
        times, rtimes = [], []
        for i in range(args.repeats + 1):
            rgb = rng.integers(0, 255, (96, 96, 3), dtype=np.uint8)
            depth = rng.uniform(0.3, 5.0, (96, 96)).astype(np.float32)
            t = time.perf_counter()
            out = pol.sample(rgb, depth, pose, args.samples, g, refine=False)
            tp = time.perf_counter() - t
            if refiner is not None:   # the second stage on this step's samples, timed on its own
                t = time.perf_counter()
                refiner.refine_frame(out, depth, g)
                rtimes.append(time.perf_counter() - t)
            if i:    # the first call warms up
                times.append(tp)
        rtimes = rtimes[1:]
        assert out.shape == (args.samples, cfg.horizon, 2)
        print(f"{name:6s} ({cfg.encoder}, {cfg.image_size}px, history {cfg.history}, U-Net {list(cfg.down_dims)} x "
              f"{cfg.unet_blocks} block(s), "
              f"{count_parameters(pol.model) / 1e6:.2f} M params): best {1000 * min(times):.0f} ms, "
              f"median {1000 * float(np.median(times)):.0f} ms per step")
        if refiner is not None:
            rc = refiner.config
            both = np.array(times) + np.array(rtimes)
            print(f"       + refiner (grid {rc.rows} x {rc.cols}, U-Net {list(rc.down_dims)} x {rc.unet_blocks} block(s), "
                  f"{count_parameters(refiner) / 1e6:.2f} M params): best {1000 * min(rtimes):.0f} ms, "
                  f"median {1000 * float(np.median(rtimes)):.0f} ms per step; planner + refiner: "
                  f"best {1000 * both.min():.0f} ms, median {1000 * float(np.median(both)):.0f} ms per step")
