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
            is largest (the released code), ties broken by closeness to the mean;
- "seen":   the kit's own, not the paper's: the mean, unless its executed
            waypoints come within the agent's radius (+ a margin) of an obstacle
            the agent has seen in depth so far in the episode (a memory like the
            one A* on plan + depth keeps, `occupancy.ObstacleGrid`); then the mean
            of the samples that keep clear of it when that mean does too, else the
            clear sample nearest that mean, else the sample with the most clearance.
            The mean of 30 samples is one trajectory, so after a collision the
            protocol's reset leaves the agent sampling the same one into the same
            obstacle; this reads the same samples against what the agent has seen.

Shapes: samples (N, T, 2) agent-frame waypoints, metres (x forward, y left);
the result is (T, 2). `sdf` is a function of (M, 2) agent-frame points giving
(M,) signed distances in metres (positive in free space, negative inside an
obstacle), e.g. the refiner's SDF of the last depth frame; "seen" takes the same
kind of function (metres from agent-frame points to the nearest seen obstacle).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .. import validate

AGGREGATIONS = ("mean", "sample", "safest", "seen")
SEEN_MARGIN = 0.05      # m kept beyond the agent radius by "seen"


def aggregate(samples: np.ndarray, how: str = "mean", rng: np.random.Generator | None = None,
              sdf: Callable[[np.ndarray], np.ndarray] | None = None, execute: int | None = None,
              radius: float = 0.18) -> np.ndarray:
    """One (T, 2) trajectory from N samples (N, T, 2); see the module docstring for `how`.

    rng: needed for "sample". sdf: needed for "safest" and "seen". execute: how many leading
    waypoints "safest" and "seen" score (the ones the protocol will execute; default all T).
    radius: the agent's radius (m), for "seen".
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
    if how == "seen":
        if sdf is None:
            raise ValueError("aggregation 'seen' needs a clearance function of (M, 2) agent-frame points")
        return seen_choice(s, sdf, radius + SEEN_MARGIN, execute)
    raise validate.unknown_name("aggregation", how, AGGREGATIONS)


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


def seen_choice(samples: np.ndarray, clearance: Callable[[np.ndarray], np.ndarray], keep: float,
                execute: int | None = None) -> np.ndarray:
    """(T, 2): the "seen" aggregation (module docstring). samples (N, T, 2) agent frame, metres; clearance:
    (M, 2) agent-frame points -> (M,) metres to the nearest obstacle seen; keep: the clearance (m) a
    trajectory's first `execute` waypoints must have (the agent's radius plus a margin)."""
    n, t, _ = samples.shape
    k = t if execute is None else max(1, min(int(execute), t))

    def least(trajs):                                              # (G, T, 2) -> (G,) smallest clearance, m
        return np.asarray(clearance(trajs[:, :k].reshape(-1, 2)), float).reshape(len(trajs), k).min(axis=1)

    mean = samples.mean(axis=0)
    if least(mean[None])[0] >= keep:
        return mean
    c = least(samples)                                             # (N,)
    ok = c >= keep
    if not ok.any():
        return samples[int(np.argmax(c))].copy()
    clear_mean = samples[ok].mean(axis=0)
    if least(clear_mean[None])[0] >= keep:
        return clear_mean
    idx = np.flatnonzero(ok)
    near = np.linalg.norm(samples[idx] - clear_mean, axis=-1).mean(axis=1)
    return samples[idx[int(np.argmin(near))]].copy()
