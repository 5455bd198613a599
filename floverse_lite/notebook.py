"""One call at the top of every notebook: seeds, thread counts and plotting defaults."""
from __future__ import annotations

import os
import random


def setup_notebook(seed: int = 0, threads: int = 1) -> None:
    """Seed Python, NumPy and torch with `seed`, fix thread counts, set plot defaults.

    One thread by default: results then do not depend on how many cores the
    machine has, so the notebooks' stored outputs reproduce anywhere.
    """
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    random.seed(seed)
    import numpy as np

    np.random.seed(seed)
    try:
        import torch

        torch.manual_seed(seed)
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(True, warn_only=True)
    except ImportError:  # torch is pinned in environment.txt; tolerate its absence for geometry-only use
        pass
    try:
        import cv2

        cv2.setNumThreads(threads)
    except ImportError:
        pass
    import matplotlib

    _inline_plots()
    matplotlib.rcParams.update({
        "figure.figsize": (7.0, 4.5), "figure.dpi": 90, "image.interpolation": "nearest",
        "axes.grid": False, "font.size": 9, "axes.titlesize": 10,
    })
    import numpy

    numpy.set_printoptions(precision=3, suppress=True)
    import warnings

    # diffusers imports tqdm.auto, which warns in a kernel without ipywidgets; the kit shows no progress bars.
    warnings.filterwarnings("ignore", message="IProgress not found")


def _inline_plots() -> None:
    """In a Jupyter kernel, draw figures inline even when MPLBACKEND names a non-interactive backend:
    the stored outputs (and nbval) expect every figure as an inline image."""
    try:
        from IPython import get_ipython
    except ImportError:
        return
    ip = get_ipython()
    if ip is not None and getattr(ip, "kernel", None) is not None:
        ip.run_line_magic("matplotlib", "inline")


def median_call_seconds(fn, n: int):
    """(median wall seconds of n calls of fn(), the last call's return value): for the timing cells of
    notebook 11, whose figures depend on the machine and its load (print them rounded, or as ratios)."""
    import time

    import numpy as np

    times, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def rounded_ms(seconds: float) -> str:
    """A time as '≈ N ms' with two significant figures (one below 1 ms): how notebook 11 prints timings."""
    ms = 1e3 * float(seconds)
    if ms < 1:
        return f"≈ {ms:.1f} ms"
    return f"≈ {float(f'{ms:.2g}'):g} ms"
