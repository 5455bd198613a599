"""Speed of the depth-based refiner per inference step (§5.2, §6: the paper's 0.09 s per stage on an RTX 4090).

    python -m floverse_lite.bench refiner [--checkpoint PATH] [--samples 30] [--repeats 10] [--threads N]

One step: the current depth frame -> BEV occupancy -> SDF (scipy) -> f_SDF, and
the refinement of `samples` coarse trajectories (10 DDPM steps in one batch).
Prints the median milliseconds of the map part, of the refinement and of both.
`time_refiner` is also what `bench planner` calls to print the two stages together.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def time_refiner(refiner, depth: np.ndarray, coarse: torch.Tensor, repeats: int = 10, seed: int = 0) -> dict:
    """Median seconds of sdf_from_depth, of refine, and of both, over `repeats` runs (one warm-up)."""
    maps, refines, totals = [], [], []
    for k in range(repeats + 1):
        g = torch.Generator().manual_seed(seed + k)
        t0 = time.perf_counter()
        with torch.inference_mode():
            sdf = refiner.sdf_from_depth(depth)
            t1 = time.perf_counter()
            refiner.refine(coarse, sdf, g)
        t2 = time.perf_counter()
        if k:
            maps.append(t1 - t0)
            refines.append(t2 - t1)
            totals.append(t2 - t0)
    return {"map_s": float(np.median(maps)), "refine_s": float(np.median(refines)), "total_s": float(np.median(totals))}


def _bench_inputs(refiner, samples: int):
    """A real depth frame of the first eval episode of the bundled dataset and `samples` expert-like plans."""
    from ..data.dataset import FloVerseDataset
    from ..samples import SAMPLES_DIR

    ds = FloVerseDataset(SAMPLES_DIR / "dataset", split="eval", horizon=refiner.config.horizon + 1)
    item = ds[len(ds) // 2]
    depth = item["depth"][-1, 0].numpy()
    coarse = item["target"][1:][None].expand(samples, -1, -1).clone()
    return depth, coarse


def main(argv=None) -> int:
    from ..samples import SAMPLES_DIR
    from ..models.checkpoint import load_refiner

    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench refiner", description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", default=str(SAMPLES_DIR / "checkpoints" / "refiner.pt"),
                    help="the refiner checkpoint to time (default %(default)s)")
    ap.add_argument("--samples", type=int, default=30,
                    help="trajectories refined per inference (ProtocolConfig.n_samples; default %(default)s)")
    ap.add_argument("--repeats", type=int, default=10,
                    help="timed repetitions; the median is reported (default %(default)s)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: leave torch's default)")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    refiner, _ = load_refiner(args.checkpoint)
    depth, coarse = _bench_inputs(refiner, args.samples)
    r = time_refiner(refiner, depth, coarse, args.repeats)
    n_par = sum(p.numel() for p in refiner.parameters())
    print(f"refiner: {n_par / 1e6:.2f} M parameters, grid {refiner.grid.rows} x {refiner.grid.cols}, "
          f"U-Net {tuple(refiner.config.down_dims)}, {refiner.config.num_steps} DDPM steps, "
          f"{args.samples} samples, torch threads {torch.get_num_threads()}")
    print(f"  depth -> BEV -> SDF   {1000 * r['map_s']:8.1f} ms")
    print(f"  refine (f_SDF + DDPM) {1000 * r['refine_s']:8.1f} ms")
    print(f"  refiner per step      {1000 * r['total_s']:8.1f} ms")
    return 0
