"""How N sampled trajectories become the one the agent executes (paper §6.1).

The paper's ThreeDiff "generate[s] 30 trajectories per inference step and
average[s] them". The mean is the right summary only when the samples form
one mode: at an obstacle some samples pass it on the left and some on the
right, and their mean runs straight into it. The authors' released code did
something else: it kept the sample that stays farthest from obstacles by the
refiner's signed distance field. The kit offers all three and reports them
side by side:

- "mean":   the waypoint-wise mean of the N samples (the paper's text);
- "sample": one sample, drawn with the episode's generator (what a single
            diffusion sample would do);
- "safest": the sample whose smallest SDF value over its executed waypoints
            is largest (the released code), ties broken by closeness to the mean.

Shapes: samples (N, T, 2) agent-frame waypoints, metres (x forward, y left);
the result is (T, 2). `sdf` is a function of (M, 2) agent-frame points giving
(M,) signed distances in metres (positive in free space, negative inside an
obstacle), e.g. the refiner's SDF of the last depth frame.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

AGGREGATIONS = ("mean", "sample", "safest")


def aggregate(samples: np.ndarray, how: str = "mean", rng: np.random.Generator | None = None,
              sdf: Callable[[np.ndarray], np.ndarray] | None = None, execute: int | None = None) -> np.ndarray:
    """One (T, 2) trajectory from N samples (N, T, 2); see the module docstring for `how`.

    rng: needed for "sample". sdf: needed for "safest". execute: how many leading
    waypoints "safest" scores (the ones the protocol will execute; default all T).
    """
    s = np.asarray(samples, float)
    if s.ndim != 3 or s.shape[-1] != 2 or len(s) == 0:
        raise ValueError(f"samples must be (N, T, 2) agent-frame waypoints with N >= 1, got shape {s.shape}")
    if how == "mean":
        return s.mean(axis=0)
    if how == "sample":
        if rng is None:
            raise ValueError("aggregation 'sample' needs a numpy Generator (rng=...)")
        return s[int(rng.integers(len(s)))].copy()
    if how == "safest":
        if sdf is None:
            raise ValueError("aggregation 'safest' needs an sdf function of (M, 2) agent-frame points")
        return s[safest_index(s, sdf, execute)].copy()
    raise ValueError(f"unknown aggregation {how!r}; choose from {AGGREGATIONS}")


def safest_index(samples: np.ndarray, sdf: Callable[[np.ndarray], np.ndarray], execute: int | None = None) -> int:
    """Index of the sample whose smallest SDF over its first `execute` waypoints is largest.

    Ties (equal clearance to 1 mm, e.g. all samples in open space where the SDF
    saturates) go to the sample closest to the mean, so in free space "safest"
    behaves like the mean rather than like a random sample.
    """
    n, t, _ = samples.shape
    k = t if execute is None else max(1, min(int(execute), t))
    pts = samples[:, :k].reshape(-1, 2)                                  # (N * k, 2)
    d = np.asarray(sdf(pts), float).reshape(n, k)
    clearance = d.min(axis=1)                                            # (N,) m
    best = clearance >= clearance.max() - 1e-3
    spread = np.linalg.norm(samples - samples.mean(axis=0), axis=-1).mean(axis=1)   # (N,) m from the mean
    spread[~best] = np.inf
    return int(np.argmin(spread))
