"""A* (paper §3.3): optimal against Dijkstra, unreachable goals, bad starts/goals, 10 cm waypoints."""
import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from floverse_lite.errors import PlanningError
from floverse_lite.geometry.astar import (
    MOVES,
    PlanResult,
    allowed_moves,
    astar_grid,
    downsample_free,
    plan_path,
    resample_path,
)
from floverse_lite.geometry.grid import GridFrame


def random_map(seed: int, shape=(40, 50), density=0.3) -> np.ndarray:
    """(H, W) bool free mask: random blocks and single cells, so corners and narrow gaps abound."""
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > density * 0.5
    for _ in range(25):
        r, c = rng.integers(0, shape[0]), rng.integers(0, shape[1])
        free[r:r + rng.integers(1, 8), c:c + rng.integers(1, 3)] = False
    return free


def dijkstra_distances(free: np.ndarray, source: int, cost=None) -> np.ndarray:
    """Distances (cells) from flat index `source` on the 8-connected graph without corner cutting,
    built independently of astar.py's move table."""
    H, W = free.shape
    rows, cols, w = [], [], []
    for r in range(H):
        for c in range(W):
            if not free[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr, dc) == (0, 0) or not (0 <= rr < H and 0 <= cc < W) or not free[rr, cc]:
                        continue
                    if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                        continue  # squeezing past a corner
                    length = math.hypot(dr, dc)
                    rows.append(r * W + c)
                    cols.append(rr * W + cc)
                    w.append(length * (1.0 + (0.0 if cost is None else cost[rr, cc])))
    g = coo_matrix((w, (rows, cols)), shape=(H * W, H * W)).tocsr()
    return dijkstra(g, directed=True, indices=source)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_astar_length_equals_dijkstra(seed):
    free = random_map(seed)
    H, W = free.shape
    rng = np.random.default_rng(100 + seed)
    cells = np.argwhere(free)
    s = cells[rng.integers(len(cells))]
    dist = dijkstra_distances(free, s[0] * W + s[1])
    checked = 0
    for g in cells[rng.permutation(len(cells))[:30]]:
        res = astar_grid(free, s, g)
        d = dist[g[0] * W + g[1]]
        if np.isinf(d):
            assert not res.found and "different free regions" in res.reason
            continue
        assert res.found
        assert res.length == pytest.approx(d, abs=1e-9)
        assert res.cost == pytest.approx(d, abs=1e-9)
        # The path is a chain of allowed moves between free cells, start to goal.
        assert tuple(res.path_rc[0]) == tuple(s) and tuple(res.path_rc[-1]) == tuple(g)
        bits = allowed_moves(free)
        for a, b in zip(res.path_rc[:-1], res.path_rc[1:]):
            k = MOVES.index((int(b[0] - a[0]), int(b[1] - a[1])))
            assert bits[a[0], a[1]] >> k & 1
        checked += 1
    assert checked >= 10


def test_cost_map_matches_dijkstra_and_keeps_away_from_walls():
    free = random_map(7)
    H, W = free.shape
    cost = np.random.default_rng(7).random(free.shape) * 3.0
    cells = np.argwhere(free)
    s, g = cells[0], cells[-1]
    dist = dijkstra_distances(free, s[0] * W + s[1], cost)
    res = astar_grid(free, s, g, cost=cost)
    assert res.found and res.cost == pytest.approx(dist[g[0] * W + g[1]], abs=1e-9)
    plain = astar_grid(free, s, g)
    assert res.length >= plain.length - 1e-9   # geometric length can only grow


def test_diagonal_does_not_cut_corners():
    # Two free cells touching only at a corner: no path.
    free = np.array([[True, False], [False, True]])
    res = astar_grid(free, (0, 0), (1, 1))
    assert not res.found and res.expansions == 0


def test_unreachable_goal_is_reported_without_search():
    free = np.ones((30, 30), bool)
    free[:, 15] = False                      # a wall splitting the map in two
    res = plan_path(free, (2.0, -2.0), (27.0, -2.0), frame=GridFrame(1.0, (0.0, 0.0), (30, 30)))
    assert isinstance(res, PlanResult)
    assert not res.found and res.expansions == 0 and "not reachable" in res.reason
    assert res.path_xy.shape == (0, 2) and math.isinf(res.length)


def test_max_expansions_bounds_the_search():
    free = np.ones((50, 50), bool)
    res = astar_grid(free, (0, 0), (49, 49), max_expansions=10)
    assert not res.found and res.expansions == 10 and "max_expansions" in res.reason


def test_start_or_goal_in_obstacle_or_off_map_raises_naming_which():
    free = np.ones((20, 20), bool)
    free[5, 5] = False
    frame = GridFrame(0.1, (0.0, 2.0), (20, 20))   # covers x 0..2, y 0..2
    inside = frame.index_to_world((5, 5))
    with pytest.raises(PlanningError, match="start .* obstacle"):
        plan_path(free, inside, (1.0, 1.0), frame=frame)
    with pytest.raises(PlanningError, match="goal .* obstacle"):
        plan_path(free, (1.0, 1.0), inside, frame=frame)
    with pytest.raises(PlanningError, match="start .* off the map"):
        plan_path(free, (-0.5, 1.0), (1.0, 1.0), frame=frame)
    with pytest.raises(PlanningError, match="goal .* off the map"):
        plan_path(free, (1.0, 1.0), (1.0, 2.5), frame=frame)


def test_plan_path_world_coordinates_and_navmap_like_input():
    class Nav:  # what floverse_lite.geometry.navmap returns: .frame and .free
        frame = GridFrame(0.05, (-1.0, 1.0), (40, 40))   # x -1..1, y -1..1
        free = np.ones((40, 40), bool)

    Nav.free[10:30, 20] = False                        # a wall segment at x = 0
    start, goal = np.array([-0.5, 0.02]), np.array([0.5, 0.03])
    res = plan_path(Nav(), start, goal)
    assert res.found
    np.testing.assert_allclose(res.path_xy[0], start)
    np.testing.assert_allclose(res.path_xy[-1], goal)
    # The wall forces a detour longer than the straight line, around its end at y = +-0.5.
    assert res.length > 1.3
    rc = Nav.frame.world_to_index(res.path_xy[1:-1])
    assert Nav.free[rc[:, 0], rc[:, 1]].all()
    # Same point: a one-cell path.
    same = plan_path(Nav(), start, start)
    assert same.found and same.length == 0.0 and len(same.waypoints()) == 1


def test_trace_records_expansion_order():
    free = np.ones((10, 10), bool)
    res = astar_grid(free, (0, 0), (9, 9), record_trace=True)
    assert res.trace.shape == (res.expansions, 2)
    assert tuple(res.trace[0]) == (0, 0) and tuple(res.trace[-1]) == (9, 9)
    assert len({tuple(t) for t in res.trace}) == res.expansions   # each cell closed once
    # On an empty grid the octile heuristic is exact: only the diagonal is expanded.
    assert res.expansions == 10 and res.length == pytest.approx(9 * math.sqrt(2))


def test_resample_path_spacing_keeps_start_and_goal():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.55], [1.0, 0.55]])   # 1.55 m, a duplicate point
    wp = resample_path(path, 0.10)
    np.testing.assert_allclose(wp[0], path[0])
    np.testing.assert_allclose(wp[-1], path[-1])
    assert len(wp) == 17                                 # 0, 0.1, ..., 1.5 and the goal at 1.55
    arc = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    np.testing.assert_allclose(arc[:-1][[0, 1, 2, 3, 4, 5, 6, 7, 8]], 0.10, atol=1e-9)  # on the first leg
    assert arc[-1] == pytest.approx(0.05)
    # A corner sample lies on the polyline: (1.0, 0.1) is 1.1 m along it.
    np.testing.assert_allclose(wp[11], [1.0, 0.1], atol=1e-9)
    # An exact multiple does not duplicate the goal.
    wp2 = resample_path(np.array([[0.0, 0.0], [0.3, 0.0]]), 0.10)
    assert len(wp2) == 4 and np.all(np.diff(wp2[:, 0]) > 0.09)
    with pytest.raises(PlanningError):
        resample_path(path, 0.0)


def test_downsample_free_is_conservative():
    frame = GridFrame(0.01, (0.0, 0.1), (10, 12))
    fine = np.ones((10, 12), bool)
    fine[3, 7] = False                                   # one blocked fine pixel
    coarse, cframe = downsample_free(fine, frame, 0.05)
    assert coarse.shape == (2, 3) and cframe.resolution == pytest.approx(0.05)
    assert cframe.origin == frame.origin
    assert not coarse[0, 1]                              # the block holding the blocked pixel
    assert coarse[0, 0] and coarse[1, 1]
    assert not coarse[:, 2].any()                        # partly off the fine map: padded as obstacle
    # Same world point, same place: the coarse cell holding a fine pixel's centre.
    xy = frame.index_to_world((8, 3))
    assert tuple(cframe.world_to_index(xy)) == (1, 0)
    with pytest.raises(PlanningError, match="multiple"):
        downsample_free(fine, frame, 0.055)
