"""Benchmark: one inference step of the planner per episode, one episode at a time and B episodes in one call.

One step of B episodes = each episode's new 96 x 96 RGB-D frame resized and encoded (its features
join that episode's cache), B conditions, and B x N trajectories (N = 30 per episode, paper §6)
drawn by K = 10 denoising steps in one U-Net pass per step (`PlannerPolicy.sample_batch`, as the
lock-step evaluator calls it); with the refiner also each episode's depth -> BEV -> SDF and the
B x N refinements (10 steps of the refiner's U-Net, one pass each). Prints, per batch size, the
median time of one call divided by B: the cost of one inference step per episode, as this process's
CPU time (one thread: the wall time it would take with a core to itself, what a shared 2-core machine
cannot give) and as wall time.

Default: the bundled ThreeDiff data_samples/threediff.pt (`samples.THREEDIFF_CHECKPOINT`) with the bundled
refiner data_samples/checkpoints/refiner.pt attached (two U-Net blocks per level; `--refiner` names another, `none`
times the planner alone), then the same planner with a refiner of the default `RefinerConfig()` (one block per
level, what `train --refiner` trains; random weights, which cost what trained ones do); a point goal on a bundled
floor plan. Targets: at batch 8,
at most 25 ms planner and 50 ms planner + refiner per episode-step on one thread.
`--sizes lite,paper` times random-weight planners of those model sizes instead (no refiner).

By default the kit's sampling (`ProtocolConfig()`: 16 samples by DDPM in all 10 steps) is timed beside the
paper's preset (30 samples x 10 DDPM steps) in the same run; `--sampler ddim --denoise-steps 3` (and `--samples N`) times another
setting beside it, planner and refiner both sampling with it. A distilled student (`distill`), which samples only
in its own K DDIM steps, is timed in them beside the preset and the kit's default sampling ("kit") on `--baseline`
(by default the bundled ThreeDiff).

Run: python -m floverse_lite.bench planner [--checkpoint FILE] [--refiner FILE|none] [--batches 1,8,16]
     [--samples N] [--sampler ddpm] [--denoise-steps K] [--baseline FILE]
     [--repeats 5] [--threads 1] [--device auto]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _frames(rng, B):
    return [(rng.integers(0, 255, (96, 96, 3), dtype=np.uint8), rng.uniform(0.3, 5.0, (96, 96)).astype(np.float32))
            for _ in range(B)]


PRESET = ("ddpm", None, 30)   # the paper's sampling: DDPM, all 10 trained steps, 30 samples


def time_batch(policy, task, pose, B: int, n: int, repeats: int, refine: bool, rng, sampler: str = "ddpm",
               denoise_steps: int | None = None) -> tuple[float, float]:
    """(CPU seconds, wall seconds): the medians of one `sample_batch` call of B episodes (after one warm-up
    call), divided by B. CPU time is this process's: on a shared machine it is what the wall time would
    be with a core to itself (one thread)."""
    import torch

    states = [policy.reset(task) for _ in range(B)]
    gens = [torch.Generator().manual_seed(b) for b in range(B)]
    cpu, wall = [], []
    for i in range(repeats + 1):
        frames = [(rgb, depth, pose) for rgb, depth in _frames(rng, B)]
        t, c = time.perf_counter(), time.process_time()
        out = policy.sample_batch(states, frames, n, gens, refine=refine, sampler=sampler,
                                  denoise_steps=denoise_steps)
        if i:
            cpu.append(time.process_time() - c)
            wall.append(time.perf_counter() - t)
    assert len(out) == B and out[0].shape == (n, policy.config.horizon, 2)
    return float(np.median(cpu)) / B, float(np.median(wall)) / B


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="floverse_lite.bench planner", description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=None,
                    help="planner checkpoint (default: the bundled ThreeDiff, data_samples/threediff.pt)")
    ap.add_argument("--refiner", default=None, metavar="FILE",
                    help="refiner checkpoint attached to the planner, or none: the planner alone (default: the "
                         "checkpoint's own refiner, else the bundled data_samples/checkpoints/refiner.pt)")
    ap.add_argument("--sizes", default=None,
                    help="time random-weight planners of these model sizes instead, e.g. lite,paper (default: the "
                         "bundled planner)")
    ap.add_argument("--batches", default="1,8,16", help="episodes per call")
    ap.add_argument("--samples", type=int, default=None,
                    help="trajectories sampled per inference (default: ProtocolConfig().n_samples, the kit's 16)")
    ap.add_argument("--sampler", default="ddpm", choices=("ddpm", "ddim", "dpm"),
                    help="the denoising sampler timed beside the paper's preset (default %(default)s)")
    ap.add_argument("--denoise-steps", type=int, default=None, metavar="K",
                    help="its reverse steps, 1 to the trained steps (default: the sampler's, 5 for ddim and dpm, every "
                         "trained step for ddpm)")
    ap.add_argument("--baseline", default=None, metavar="FILE",
                    help="the checkpoint the paper's preset is timed on (default: --checkpoint itself; for a "
                         "distilled student, which samples only in its own steps, the bundled ThreeDiff)")
    ap.add_argument("--repeats", type=int, default=5,
                    help="timed repetitions; the median is reported (default %(default)s)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as the evaluator)")
    ap.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                    help="where the networks run: auto (CUDA when torch sees a GPU, else the CPU), cpu or cuda; "
                         "on CUDA the wall time is the figure to read (default %(default)s)")
    args = ap.parse_args(argv)

    import torch

    from ..geometry.floorplan import FloorPlan
    from ..models.planner import PlannerConfig, ThreeDiffPlanner, count_parameters
    from ..models.policy import PlannerPolicy
    from ..models.device import resolve_device
    from ..models.refiner import RefinerConfig, TrajectoryRefiner
    from ..sim.episode import Task
    from ..samples import REFINER_CHECKPOINT, SAMPLES_DIR, THREEDIFF_CHECKPOINT

    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    plan = FloorPlan.load(SAMPLES_DIR / "dataset" / "scenes" / "apartment_0000" / "floorplan_0.png")
    goal = plan.pixel_to_world(np.array(plan.image.shape) / 2)
    pose = np.array([goal[0] - 2.0, goal[1], 0.0])
    if args.sizes:
        torch.manual_seed(0)
        policies = [(n, PlannerPolicy(ThreeDiffPlanner(PlannerConfig.named(n)), device))
                    for n in args.sizes.split(",")]
    else:
        ckpt = args.checkpoint or THREEDIFF_CHECKPOINT
        policy = PlannerPolicy.load(ckpt, device=device)
        if args.refiner == "none":
            policy.refiner = None
        elif args.refiner or policy.refiner is None:
            policy = PlannerPolicy.load(ckpt, device=device, refiner=args.refiner or REFINER_CHECKPOINT)
        policies = [(str(ckpt), policy)]
        if policies[0][1].refiner is not None and policies[0][1].refiner.config != RefinerConfig():
            # the same planner with the refiner `train --refiner` makes (RefinerConfig(): one block per
            # level); random weights cost what trained ones do
            torch.manual_seed(0)
            other = PlannerPolicy.load(ckpt, device=device)
            other.refiner = TrajectoryRefiner(RefinerConfig()).to(device).eval()
            policies.append((f"{ckpt} with a RefinerConfig() refiner (random weights)", other))
    batches = [int(b) for b in args.batches.split(",")]
    from ..models.diffusion import sampler_steps

    trained = policies[0][1].model.diffusion.num_steps
    from ..evaluation.protocol import SAMPLER_STEPS, ProtocolConfig

    student = policies[0][1].config.distilled_steps
    baseline = None
    if args.baseline or student:
        baseline = PlannerPolicy.load(args.baseline or THREEDIFF_CHECKPOINT, device=device, refiner=None)
        baseline.refiner = None
    if student and (args.sampler, args.denoise_steps) == ("ddpm", None):
        args.sampler, args.denoise_steps = "ddim", student         # a student samples in its own steps only
    if args.denoise_steps is None:                   # the sampler's own steps, as `evaluate --sampler S` takes
        args.denoise_steps = SAMPLER_STEPS[args.sampler]
    if args.samples is None:
        args.samples = ProtocolConfig().n_samples
    chosen = (args.sampler, args.denoise_steps, args.samples)
    steps = sampler_steps(args.sampler, args.denoise_steps, trained)
    settings = [("preset", PRESET)] + ([("chosen", chosen)] if (args.sampler, steps, args.samples) !=
                                        ("ddpm", trained, PRESET[2]) else [])
    if student:                                      # the teacher at the kit's default sampling too
        kit = ProtocolConfig()
        settings.insert(1, ("kit", (kit.sampler, kit.denoise_steps, kit.n_samples)))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    on = f" of {args.baseline or THREEDIFF_CHECKPOINT}" if baseline is not None else ""
    print(f"device {device}; torch threads {torch.get_num_threads()}; preset{on}: {PRESET[2]} samples per episode x "
          f"{trained} DDPM steps"
          + (f"; kit: {ProtocolConfig().n_samples} samples x {trained} DDPM steps of the same" if student else "")
          + (f"; chosen: {args.samples} samples x {steps} {args.sampler.upper()} steps" if len(settings) > 1 else "")
          + f"; new 96x96 frame per episode; median of {args.repeats} calls; load average {load:.2f} at start")
    for name, pol in policies:
        c = pol.config
        ref = pol.refiner
        print(f"{name}: {c.name} ({c.encoder}, {c.image_size}px, history {c.history}, U-Net {list(c.down_dims)} x "
              f"{c.unet_blocks} block(s), {count_parameters(pol.model) / 1e6:.2f} M params)"
              + (f"; refiner U-Net {list(ref.config.down_dims)} x {ref.config.unet_blocks} block(s), "
                 f"{count_parameters(ref) / 1e6:.2f} M params" if ref is not None else "; no refiner"))
        rng = np.random.default_rng(0)
        task = Task("point", plan, goal)
        for B in batches:
            for what, (sampler, k, n) in settings:
                timed = baseline if what in ("preset", "kit") and baseline is not None else pol
                tp, wp = time_batch(timed, task, pose, B, n, args.repeats, False, rng, sampler, k)
                line = f"  batch {B:3d} {what:6s}: planner {1000 * tp:6.1f} ms"
                if timed.refiner is not None:
                    tr, wr = time_batch(timed, task, pose, B, n, args.repeats, True, rng, sampler, k)
                    line += f", planner + refiner {1000 * tr:6.1f} ms"
                walls = f"{1000 * wp:.1f}" + (f" / {1000 * wr:.1f}" if timed.refiner is not None else "")
                print(line + f" CPU per episode-step (wall {walls} ms)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.2f} at the end (2 cores: above ~1 the figures include waiting for a core)")
