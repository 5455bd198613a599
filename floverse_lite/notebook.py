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


def starts_facing_goal(navmap, goal_xy, n: int, min_distance: float, rng):
    """(n, 3) world start poses drawn at random on navmap's free cells, each more than `min_distance` metres
    (straight line) from goal_xy (2,) world m and facing it (yaw radians, CCW from +x); rng: numpy Generator."""
    import numpy as np

    goal, free, starts = np.asarray(goal_xy, float), np.argwhere(navmap.free), []
    while len(starts) < n:
        xy = navmap.frame.pixel_to_world(free[rng.integers(len(free))][None])[0]
        if np.linalg.norm(xy - goal) > min_distance:
            starts.append([xy[0], xy[1], float(np.arctan2(goal[1] - xy[1], goal[0] - xy[0]))])
    return np.array(starts)


def describe_space(space) -> str:
    """A gymnasium space in one line, bounds rounded: per component for a Box of at most 3 values,
    else the range of its values."""
    import numpy as np

    name = type(space).__name__
    if name == "Box" and space.low.size <= 3:
        lo, hi = np.round(space.low.astype(float), 2).tolist(), np.round(space.high.astype(float), 2).tolist()
        return f"Box {space.shape} {space.dtype}, from {lo} to {hi}"
    if name == "Box":
        lo, hi = round(float(space.low.min()), 2), round(float(space.high.max()), 2)
        return f"Box {space.shape} {space.dtype}, values in [{lo:g}, {hi:g}]"
    if name == "Text":
        return f"Text, {space.min_length}-{space.max_length} characters"
    return f"{name} {space.shape}"


def front_view_pose(obj, sim, gaps=(1.4, 1.1, 0.8)):
    """A collision-free world pose (x, y, yaw) m, rad, in front of a scene object (its local +y side),
    looking at it, from the first of `gaps` (metres between the box's front and the camera) that is free
    in `sim` (a Simulator); None when none is."""
    import numpy as np

    fwd = np.array([-np.sin(obj.yaw), np.cos(obj.yaw)])         # the object's front, world frame
    for gap in gaps:
        x, y = obj.center[:2] + fwd * (obj.size[1] / 2 + gap)
        if not sim.collides(x, y):
            return float(x), float(y), float(np.arctan2(-fwd[1], -fwd[0]))
    return None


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
