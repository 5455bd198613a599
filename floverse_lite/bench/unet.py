"""Benchmark: one U-Net call of the bundled planner with plain PyTorch, `torch.compile` and ONNX Runtime.

The planner's cost is its noise network: one call per denoising step on B episodes x N samples rows of
(16, 2) waypoints, with each block's FiLM precomputed (`ConditionalUnet1D.forward_films`, as
`PlannerPolicy.sample_batch` calls it). For B in `--batches` (N = `--samples`) this prints the median
time of one call with each backend and the largest difference of its output from plain PyTorch's:
- eager: plain PyTorch (what the kit runs);
- compile: `torch.compile(..., dynamic=False)` (inductor; needs a C++ compiler), one compiled graph per
  batch shape, its first call's compile time printed;
- onnx: the call exported with `torch.onnx.export` and run by `onnxruntime` (a PyPI package the kit does
  not install; skipped with a reason when it or `onnx` is missing).
With `--threads 1` the figure is this process's CPU time per call (on a shared machine, the wall time it
would take with a core to itself); with more threads it is wall time. The load average is printed. A
backend is worth keeping where it is at least 1.3x faster at the evaluator's batch (8 episodes) with
outputs within 1e-5 of eager.

`--load` instead times, in fresh processes, importing the planner's module and loading the bundled
checkpoint, and names the slowest imports.

Run: python -m floverse_lite.bench unet [--batches 1,8,16] [--samples 30] [--backends eager,compile,onnx]
     [--threads 1] [--repeats 20] [--checkpoint CKPT] [--load]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BACKENDS = ("eager", "compile", "onnx")


def _trunk(unet):
    """The U-Net with one step's FiLM as positional inputs: (x (R, T, 2), *films) -> eps (R, T, 2), the form
    `torch.compile` and `torch.onnx.export` take."""
    import torch

    class Trunk(torch.nn.Module):
        def __init__(self, u):
            super().__init__()
            self.u = u

        def forward(self, x, *films):
            return self.u.forward_films(x, list(films))

    return Trunk(unet).eval()


def _inputs(unet, B: int, n: int, horizon: int):
    """One step's inputs for B episodes of n samples: (x (B n, T, 2) noise, *films of random conditions)."""
    import torch

    g = torch.Generator().manual_seed(B)
    cond = torch.randn(B, unet.global_cond_dim, generator=g)
    films = unet.film_table(torch.arange(10), cond)[3]
    return (torch.randn(B * n, horizon, 2, generator=g), *films)


def _median(fn, repeats: int, cpu: bool) -> float:
    clock = time.process_time if cpu else time.perf_counter
    fn(), fn()                                                   # warm-up (allocations, caches)
    ts = []
    for _ in range(repeats):
        t = clock()
        fn()
        ts.append(clock() - t)
    return float(np.median(ts))


def _onnx_session(trunk, args, threads: int, folder: Path):
    import onnxruntime as ort
    import torch

    names = ["x"] + [f"film{i}" for i in range(len(args) - 1)]
    path = folder / f"unet_{args[0].shape[0]}.onnx"
    with torch.no_grad():
        torch.onnx.export(trunk, tuple(args), str(path), input_names=names, output_names=["eps"], dynamo=False)
    so = ort.SessionOptions()
    so.intra_op_num_threads, so.inter_op_num_threads = threads, 1
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    feed = {k: a.numpy() for k, a in zip(names, args)}
    return lambda: sess.run(None, feed)[0]


def time_backends(unet, batches, n: int, backends, repeats: int, threads: int) -> list[dict]:
    """One row per (batch, backend): {"batch", "backend", "ms", "max_diff", "note"}."""
    import torch

    trunk, rows = _trunk(unet), []
    horizon = 16
    with torch.inference_mode(), tempfile.TemporaryDirectory() as tmp:
        for B in batches:
            args = _inputs(unet, B, n, horizon)
            ref = trunk(*args)
            for name in backends:
                note, fn = "", None
                if name == "eager":
                    fn = lambda: trunk(*args)                                    # noqa: E731
                elif name == "compile":
                    t0 = time.perf_counter()
                    compiled = torch.compile(trunk, dynamic=False)
                    compiled(*args)
                    note = f"first call {time.perf_counter() - t0:.0f} s (compiling)"
                    fn = lambda: compiled(*args)                                 # noqa: E731
                elif name == "onnx":
                    try:
                        run = _onnx_session(trunk, args, threads, Path(tmp))
                    except ImportError as e:
                        rows.append({"batch": B, "backend": name, "ms": None, "max_diff": None,
                                     "note": f"skipped: {e.name or e} is not installed (pip install onnx onnxruntime)"})
                        continue
                    fn = lambda: torch.from_numpy(run())                        # noqa: E731
                out = fn()
                rows.append({"batch": B, "backend": name, "ms": 1000 * _median(fn, repeats, threads == 1),
                             "max_diff": float((out - ref).abs().max()), "note": note})
    return rows


def time_load(checkpoint: str) -> str:
    """Import and load times of a fresh process (seconds) and its five slowest imports."""
    code = ("import time; t=time.perf_counter(); from floverse_lite.models.policy import PlannerPolicy; "
            "t1=time.perf_counter(); PlannerPolicy.load(%r, device='cpu'); t2=time.perf_counter(); "
            "print(f'{t1-t:.2f} {t2-t1:.2f}')" % checkpoint)
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True,
                          check=True)
    imp, load = done.stdout.split()
    rows = []
    for line in done.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            rows.append((int(parts[1]), parts[2].rstrip()))
    top = sorted(rows, reverse=True)[:5]
    return (f"import floverse_lite.models.policy {float(imp):.2f} s, PlannerPolicy.load {float(load):.2f} s; "
            "slowest imports (cumulative): " + ", ".join(f"{name.strip()} {us / 1e6:.2f} s" for us, name in top))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench unet", description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="planner checkpoint (default: the bundled ThreeDiff)")
    ap.add_argument("--batches", default="1,8,16", help="episodes per call (default %(default)s)")
    ap.add_argument("--samples", type=int, default=30, help="samples per episode (default %(default)s)")
    ap.add_argument("--backends", default=",".join(BACKENDS), help="default %(default)s")
    ap.add_argument("--threads", type=int, default=1, help="torch and ONNX Runtime threads (default %(default)s)")
    ap.add_argument("--repeats", type=int, default=20, help="timed calls; the median is printed")
    ap.add_argument("--load", action="store_true", help="time importing and loading the planner instead")
    args = ap.parse_args(argv)
    from ..samples import THREEDIFF_CHECKPOINT

    ckpt = str(args.checkpoint or THREEDIFF_CHECKPOINT)
    if args.load:
        print(time_load(ckpt), f"(load average {os.getloadavg()[0]:.2f})")
        return 0
    backends = args.backends.split(",")
    bad = sorted(set(backends) - set(BACKENDS))
    if bad:
        ap.error(f"unknown backend(s) {bad}; choose from {list(BACKENDS)}")
    import torch

    from ..models.policy import PlannerPolicy

    torch.set_num_threads(args.threads)
    unet = PlannerPolicy.load(ckpt, device="cpu").model.unet.eval()
    clock = "CPU" if args.threads == 1 else "wall"
    print(f"{ckpt}: U-Net calls of batch x {args.samples} samples, {args.threads} thread(s), median of "
          f"{args.repeats} ({clock} time); load average {os.getloadavg()[0]:.2f} at start")
    rows = time_backends(unet, [int(b) for b in args.batches.split(",")], args.samples, backends, args.repeats,
                         args.threads)
    eager = {r["batch"]: r["ms"] for r in rows if r["backend"] == "eager"}
    for r in rows:
        if r["ms"] is None:
            print(f"  batch {r['batch']:3d} {r['backend']:8s} {r['note']}")
            continue
        speed = f"{eager[r['batch']] / r['ms']:.2f}x eager" if r["batch"] in eager else ""
        print(f"  batch {r['batch']:3d} {r['backend']:8s} {r['ms']:8.2f} ms  {speed:12s} max |diff| "
              f"{r['max_diff']:.1e}  {r['note']}")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0
