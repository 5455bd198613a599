"""Shortest-path lengths on the planning grid: geodesic distance fields and the l of SPL (§3.3, §6).

Two graphs over the cells of a boolean (h, w) grid (True = free; flat cell
index i = row * w + col), each a scipy sparse matrix with edge lengths in
cells, and Dijkstra on them:

- `grid_graph`: the graph A* searches (`astar`): 8 moves, no corner cutting,
  lengths 1 and sqrt 2; shortest distances on it equal A*'s path lengths. The
  episodes' geodesic distance (start at least 5 m from the goal) is measured
  on it.
- `reference_graph`: the graph SPL's l is measured on: cells up to 3 rows and
  3 columns away along a primitive direction (`MOVES32`), a move allowed when
  the whole block of cells it spans is free (for the 8 moves, the rule of
  `grid_graph`). The 8 moves overestimate a straight line by up to 8.2% (at
  22.5 degrees off an axis), so an agent walking straight would score SPL 1.0
  by construction; the 32 leave at most 1.3%.

`spl` is SPL's formula, S * l / max(p, l), and `spl_reference` its l
(`evaluation.metrics` says why this one): the shortest path on
`reference_graph` from the start's cell to the *success region*
(`success_region`), every free cell whose centre is within the success
distance d of a success position, where success is declared. The
simulator's env (`sim.env`), the episode (`sim.episode`) and the evaluator
(`evaluation.metrics`, `evaluation.protocol`) all use these two.

Frames: grids on a `GridFrame` (columns along +x, rows along -y); world
positions (x, y) in metres; distances in metres unless said in cells.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .astar import MOVE_LENGTHS, MOVES, allowed_moves

# The 32 moves of `reference_graph` as (d_row, d_col): every primitive direction up to 3 cells away. Half the
# widest gap between them (18.4 degrees) is 9.2 degrees, so a straight line is overestimated by at most
# 1 / cos(9.2 deg) - 1 = 1.3%, about what the 10 cm waypoints overshoot the region by.
MOVES32 = tuple((dr, dc) for dr in range(-3, 4) for dc in range(-3, 4) if math.gcd(dr, dc) == 1)

_GRAPHS: dict = {}   # the reference graph of the last grid, by content: an evaluation scores many episodes on one


def grid_graph(free: np.ndarray, cost: np.ndarray | None = None, scale: float = 1.0) -> csr_matrix:
    """The graph A* searches, as a sparse matrix over flat cells (i = row * w + col).

    8-connected, no corner cutting, edge lengths 1 and sqrt 2 in cells; so
    shortest distances on it equal A*'s path lengths between cell centres.
    cost: (h, w) per-cell cost per unit length (the floor-plan route's keep-off-walls cost,
    `models.planviews.RouteField`): an edge then weighs the mean of its two cells' costs x
    `scale` x its length; None: plain lengths in cells.
    """
    H, W = free.shape
    bits = allowed_moves(free)
    rows, cols, lens = [], [], []
    flat = np.arange(H * W).reshape(H, W)
    for k, ((dr, dc), length) in enumerate(zip(MOVES, MOVE_LENGTHS)):
        r, c = np.nonzero((bits >> k) & 1)
        rows.append(flat[r, c])
        cols.append(flat[r + dr, c + dc])
        lens.append(np.full(len(r), length) if cost is None
                    else 0.5 * (cost[r, c] + cost[r + dr, c + dc]) * scale * length)
    return csr_matrix((np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))), shape=(H * W, H * W))


def geodesic_field(graph: csr_matrix, shape: tuple[int, int], sources_rc, cell: float) -> np.ndarray:
    """(h, w) geodesic distance in metres from the nearest of `sources_rc` ((row, col) cells); inf if unreachable.

    graph: `grid_graph` or `reference_graph` of a grid of `shape`; cell: the grid's cell size, metres.
    """
    src = [int(r) * shape[1] + int(c) for r, c in sources_rc]
    return dijkstra(graph, directed=True, indices=src, min_only=True).reshape(shape) * cell


def reference_graph(free: np.ndarray) -> csr_matrix:
    """scipy csr_matrix over flat cells (i = row * w + col) of (h, w) bool `free`, edge lengths in cells (see
    MOVES32); shortest distances on it are the l of SPL in cells."""
    H, W = free.shape
    S = np.pad(free.astype(np.int32).cumsum(0).cumsum(1), ((1, 0), (1, 0)))   # integral image
    flat = np.arange(H * W).reshape(H, W)
    rows, cols, lens = [], [], []
    for dr, dc in MOVES32:
        h, w = abs(dr) + 1, abs(dc) + 1
        if h > H or w > W:
            continue
        ok = (S[h:, w:] - S[:-h, w:] - S[h:, :-w] + S[:-h, :-w]) == h * w   # block at its top-left is all free
        R, C = np.nonzero(ok)
        r, c = R + max(0, -dr), C + max(0, -dc)                               # the move's source cell
        rows.append(flat[r, c])
        cols.append(flat[r + dr, c + dc])
        lens.append(np.full(len(r), math.hypot(dr, dc)))
    return csr_matrix((np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))), shape=(H * W, H * W))


def cached_reference_graph(free: np.ndarray) -> csr_matrix:
    """`reference_graph(free)`, kept for the last grid seen (by content), since building it costs more than
    one Dijkstra on it and every episode of a level is scored on the same grid."""
    key = (free.shape, hashlib.blake2b(np.packbits(free).tobytes(), digest_size=16).digest())
    if key not in _GRAPHS:
        _GRAPHS.clear()
        _GRAPHS[key] = reference_graph(free)
    return _GRAPHS[key]


def spl(success: bool, reference: float, path_length: float) -> float:
    """S * l / max(p, l) (Anderson et al. 2018). reference l (`spl_reference`) and path_length p in metres."""
    if not success:
        return 0.0
    m = max(float(path_length), float(reference))
    return 1.0 if m <= 0 else float(reference) / m


def success_region(free: np.ndarray, frame, success_xy, success_distance: float) -> np.ndarray:
    """(h, w) bool: the free cells of the grid whose centre is within `success_distance` (m) of any of
    `success_xy` ((K, 2) world, metres): where success is declared, on the planning grid."""
    region = np.zeros(free.shape, bool)
    d = float(success_distance)
    for xy in np.asarray(success_xy, float).reshape(-1, 2):
        # only the window around each position is looked at (K viewpoints x a 2d-wide square)
        lo = frame.world_to_index(xy + [-d, d])          # (row, col) of the top-left corner
        hi = frame.world_to_index(xy + [d, -d]) + 1      # exclusive bottom-right
        r0, c0 = np.maximum(lo, 0)
        r1, c1 = np.minimum(hi, free.shape)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        centres = frame.index_to_world(np.stack([rr, cc], -1))                    # (h', w', 2) world
        region[r0:r1, c0:c1] |= np.linalg.norm(centres - xy, axis=-1) <= d + 1e-9
    return region & free


def spl_reference(free: np.ndarray, frame, start_xy, success_xy, success_distance: float,
                  graph=None) -> float:
    """The l of SPL: metres from the start to the success region on `reference_graph`; inf when no success
    cell can be reached.

    free: (h, w) bool planning grid on `frame` (GridFrame), the one the geodesic is measured on;
    start_xy: world (x, y) (started from the nearest free cell when its own cell is not free);
    success_xy: (K, 2) world success positions; success_distance: d, metres;
    graph: `reference_graph(free)` when built already (else the cached one).
    """
    region = success_region(free, frame, success_xy, success_distance)
    if not region.any():
        return math.inf
    start = np.asarray(start_xy, float)[:2]
    rc = frame.world_to_index(start)
    if not (frame.contains(rc) and free[rc[0], rc[1]]):
        cells = np.argwhere(free)
        rc = cells[int(np.argmin(np.linalg.norm(frame.index_to_world(cells) - start, axis=1)))]
    g = graph if graph is not None else cached_reference_graph(free)
    field = geodesic_field(g, free.shape, [tuple(rc)], frame.resolution)
    return float(field[region].min())
