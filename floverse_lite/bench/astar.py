"""Benchmark: A* queries across the real house at the kit's planning resolution (paper §3.3).

Target: one start-to-goal query across the house (the two free cells farthest
apart along x) in under 50 ms on a laptop CPU. Prints the planning grid, the
query time (best and median of repeats) and, for context, the time of random
queries at least 5 m apart (the paper's minimum start-goal distance). The
navigable map comes from `floverse_lite.geometry.navmap.navigable_map` (1 cm/px, eroded
by the agent radius) and is downsampled to the planning cell (5 cm).

Run: python -m floverse_lite.bench astar [--cell 0.05] [--repeats 5] [--queries 100]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..geometry.astar import PLANNING_CELL, downsample_free, plan_path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="floverse_lite.bench astar", description=__doc__.splitlines()[0])
    ap.add_argument("--cell", type=float, default=PLANNING_CELL, help=f"planning cell, m (default {PLANNING_CELL})")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--queries", type=int, default=100, help="random queries >= 5 m apart")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from ..geometry.navmap import navigable_map
    from ..samples import load_real_house

    house = load_real_house()
    nav = navigable_map(house, level=0)
    free, frame = downsample_free(nav.free, nav.frame, args.cell)
    print(f"navigable map (floverse_lite.geometry.navmap, eroded by {nav.agent_radius:g} m): "
          f"{nav.free.shape[0]}x{nav.free.shape[1]} px at {nav.frame.resolution:g} m")
    print(f"planning grid: {free.shape[0]}x{free.shape[1]} cells at {frame.resolution:g} m, "
          f"{int(free.sum())} free ({free.sum() * frame.resolution ** 2:.1f} m^2)")

    # The longest query: the westmost and eastmost free cells.
    cells = np.argwhere(free)
    a, b = cells[cells[:, 1].argmin()], cells[cells[:, 1].argmax()]
    start, goal = frame.index_to_world(a), frame.index_to_world(b)
    times, res = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        res = plan_path(free, start, goal, frame=frame)
        times.append(time.perf_counter() - t0)
    print(f"across-house query ({start[0]:.2f}, {start[1]:.2f}) -> ({goal[0]:.2f}, {goal[1]:.2f}): "
          f"found={res.found}, length {res.length:.2f} m, {res.expansions} expansions, "
          f"{len(res.waypoints())} waypoints at 0.10 m")
    best, med = min(times) * 1e3, float(np.median(times)) * 1e3
    print(f"  time: best {best:.1f} ms, median {med:.1f} ms (target < 50 ms: {'PASS' if med < 50 else 'FAIL'})")

    rng = np.random.default_rng(args.seed)
    qt, n = [], 0
    while n < args.queries:
        s, g = frame.index_to_world(cells[rng.integers(len(cells), size=2)])
        if np.linalg.norm(s - g) < 5.0:
            continue
        t0 = time.perf_counter()
        plan_path(free, s, g, frame=frame)
        qt.append(time.perf_counter() - t0)
        n += 1
    qt = np.array(qt) * 1e3
    print(f"{args.queries} random queries >= 5 m apart: median {np.median(qt):.1f} ms, "
          f"95th percentile {np.percentile(qt, 95):.1f} ms, max {qt.max():.1f} ms")


if __name__ == "__main__":
    main()
