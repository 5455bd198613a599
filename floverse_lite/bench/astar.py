"""Benchmark: A* queries across the real house at the kit's planning resolution (paper §3.3).

Target: one start-to-goal query across the house (the two free cells farthest
apart along x) in under 50 ms on a laptop CPU. Prints the planning grid, the
query time (best and median of repeats) and, for context, the time of random
queries at least 5 m apart (the paper's minimum start-goal distance). The
navigable map comes from `floverse_lite.geometry.navmap.navigable_map` (1 cm/px, eroded
by the agent radius) and is downsampled to the planning cell (5 cm).

Then the `astar-plan` baseline's cost where it goes: a GoalField (one Dijkstra from the goal
per episode, then O(path) per inference) against A* per query on the house's grid tiled 3 x 3 (a
hospital-size grid), and `--episodes` astar-plan episodes on the house, with the goal field and with
A* from the pose at every inference (`goal_field=False`), the same episodes.

Run: python -m floverse_lite.bench astar [--cell 0.05] [--repeats 5] [--queries 100] [--episodes 5]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..geometry.astar import PLANNING_CELL, downsample_free, plan_path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="floverse_lite.bench astar", description=__doc__.splitlines()[0])
    ap.add_argument("--cell", type=float, default=PLANNING_CELL, help=f"planning cell, m (default {PLANNING_CELL})")
    ap.add_argument("--repeats", type=int, default=5,
                    help="timed repetitions; the median is reported (default %(default)s)")
    ap.add_argument("--queries", type=int, default=100, help="random queries >= 5 m apart")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the episodes drawn (default %(default)s)")
    ap.add_argument("--episodes", type=int, default=5, help="astar-plan episodes on the house (0: none)")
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
    field_scaling(free, frame, seed=args.seed)
    if args.episodes:
        episodes(args.episodes, args.seed)


if __name__ == "__main__":
    main()


def episodes(n: int, seed: int = 0) -> None:
    """`astar-plan` PointNav episodes on the real house under the §6.1 protocol, with the per-episode goal
    field (the default) and with A* from the pose at every inference (goal_field=False), the same episodes."""
    import os

    from ..data.episodes import EpisodeConfig, LevelMaps
    from ..evaluation.baselines import AStarAgent
    from ..evaluation.episodes import SceneSetup, prepare_episodes
    from ..evaluation.protocol import run_episode
    from ..evaluation.runner import EvalConfig
    from ..samples import load_real_house

    house = load_real_house()
    cfg = EvalConfig(seed=seed)                                        # 96 px frames, the §6.1 protocol
    with SceneSetup(house, {0: LevelMaps.build(house, 0, EpisodeConfig(), seed=seed)}, cfg) as setup:
        runs, _ = prepare_episodes(setup, range(n))                    # the evaluator's set-up, on level 0
        for field in (True, False):
            secs, sr, inf = [], [], 0
            for k, ep, env, task, rng in (setup.ready(r.key, r.episode) for r in runs):   # fresh generators
                agent = AStarAgent("plan", setup.camera, setup.level_maps[0], cfg.protocol.predict, goal_field=field)
                t0 = time.perf_counter()
                r = run_episode(env, agent, ep, task, cfg.protocol, rng)
                secs.append(time.perf_counter() - t0)
                sr.append(r["success"])
                inf += r["inferences"]
            print(f"astar-plan, {'goal field per episode' if field else 'A* at every inference'}: {len(runs)} "
                  f"episodes on the real house, mean {np.mean(secs):.2f} s, max {max(secs):.2f} s per episode "
                  f"({inf} inferences, SR {100 * np.mean(sr):.0f} %); load average {os.getloadavg()[0]:.1f}")


def field_scaling(free: np.ndarray, frame, tiles: int = 3, queries: int = 5, seed: int = 0) -> None:
    """GoalField vs A* on the house's planning grid tiled tiles x tiles (a hospital-size grid; a corridor
    cut through the tiles' walls joins them), queries from random far starts to one goal."""
    from ..geometry.astar import GoalField, astar_grid

    from scipy.ndimage import distance_transform_edt

    big = np.tile(free, (tiles, tiles))
    H, W = big.shape
    h, w = free.shape
    for i in range(tiles):                                           # corridors through every tile's walls
        big[i * h + h // 2 - 8:i * h + h // 2 + 8, 8:W - 8] = True
        big[8:H - 8, i * w + w // 2 - 8:i * w + w // 2 + 8] = True
    clear = distance_transform_edt(big) * frame.resolution            # the agents' clearance cost (m)
    cost = 4.0 * np.clip((0.10 - clear) / 0.10 + 1.0, 0.0, 1.0) * (clear < 0.10)
    from scipy import ndimage

    labels, _ = ndimage.label(big)
    cells = np.argwhere(labels == np.bincount(labels.ravel())[1:].argmax() + 1)   # the largest region
    rng = np.random.default_rng(seed)
    goal = cells[rng.integers(len(cells))]
    t0 = time.perf_counter()
    field = GoalField(big, goal, cost)
    build = time.perf_counter() - t0
    far = cells[np.abs(cells - goal).sum(1) > 0.5 * (H + W) / 2]
    qa, qf = [], []
    for s in far[rng.integers(len(far), size=queries)]:
        t0 = time.perf_counter()
        a = astar_grid(big, s, goal, cost)
        qa.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        p = field.path_rc(s)
        qf.append(time.perf_counter() - t0)
        assert (p is None) == (not a.found) and a.found
    area = big.sum() * frame.resolution ** 2
    print(f"{tiles}x{tiles} tiling of that grid ({H}x{W} cells, {area:.0f} m^2 free): goal field built in "
          f"{build * 1e3:.0f} ms, then {np.median(qf) * 1e3:.2f} ms per query; A* from far starts (with a clearance "
          f"cost): median {np.median(qa) * 1e3:.0f} ms per query ({queries} queries)")
