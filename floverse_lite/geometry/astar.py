"""A* shortest paths on an occupancy grid, for the expert trajectories (paper §3.3).

The paper's expert takes "the shortest path between each start-goal pair
computed using the A* algorithm, discretized into waypoints at 10 cm
intervals". This module does exactly that, in four steps a student can follow:

1. `downsample_free`: the navigable map (1 cm/px) is too fine for a fast
   search, so plan on a coarser grid (the kit uses 5 cm) where a coarse cell
   is free only if *all* its fine pixels are free (never plans through a wall).
2. `astar_grid`: A* on the grid, 8-connected (moves to the 4 side and 4
   diagonal neighbours, lengths 1 and sqrt(2) cells), octile-distance
   heuristic, and no cutting of corners: a diagonal move needs both cells it
   squeezes past to be free. Start and goal in different connected regions
   are detected before searching, so an unreachable goal costs one labelling
   pass, not a search of the whole map.
3. `plan_path`: the same in world coordinates (metres): checks start and goal,
   runs A*, and returns the path through cell centres as a `PlanResult`.
4. `resample_path`: re-spaces any polyline into waypoints every 10 cm of arc
   length, keeping the start and the goal.

Frames: grids are boolean (rows, cols) arrays, True = free, placed in the world
by a `floverse_lite.geometry.grid.GridFrame` (columns along +x, rows along -y). Grid
positions are integer (row, col); world positions are (x, y) in metres.

Optional extras: a per-cell cost map (extra cost >= 0 for entering a cell,
e.g. from a distance transform, to keep paths away from walls; the default is
the plain shortest path) and a trace of the expansion order for the teaching
notebook.
"""
from __future__ import annotations

import heapq
import math
from array import array
from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError
from .grid import GridFrame

SQRT2 = math.sqrt(2.0)
DIAGONAL_SAVING = SQRT2 - 2.0  # octile distance = dr + dc + (sqrt 2 - 2) * min(dr, dc), in cells

# The 8 moves as (d_row, d_col): 4 side moves first, then the 4 diagonals.
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
MOVE_LENGTHS = (1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2)  # cells

# The kit's planning cell, metres: at 5 cm a query across the real 19 x 11 m house takes
# ~15-20 ms on a laptop core (python -m floverse_lite.bench astar); at 1 cm it takes ~0.5 s.
PLANNING_CELL = 0.05


@dataclass(frozen=True)
class PlanResult:
    """What `plan_path` / `astar_grid` found.

    found: True when a path exists; otherwise `reason` says why not.
    path_rc: (N, 2) int64 grid (row, col) of the cells visited, start to goal.
    path_xy: (N, 2) float64 world (x, y), metres: the cell centres, with the
        first and last replaced by the exact start and goal (empty for grid-only plans).
    length: path length; cells for `astar_grid`, metres (of `path_xy`) for `plan_path`.
    cost: the total of the edge costs A* minimised (equals `length` in cells when
        no cost map is given).
    expansions: how many cells A* expanded (closed).
    trace: (E, 2) int64 grid (row, col) in expansion order, when asked for.
    """

    found: bool
    reason: str
    path_rc: np.ndarray
    path_xy: np.ndarray
    length: float
    cost: float
    expansions: int
    trace: np.ndarray | None = None

    def waypoints(self, spacing: float = 0.10) -> np.ndarray:
        """(M, 2) world (x, y) waypoints every `spacing` metres along `path_xy` (§3.3)."""
        return resample_path(self.path_xy, spacing)


# ----------------------------------------------------------------------------- 1. planning grid


def downsample_free(free_mask: np.ndarray, frame: GridFrame, cell: float) -> tuple[np.ndarray, GridFrame]:
    """Coarse planning grid from a fine free mask: a coarse cell is free only if all its pixels are.

    free_mask: (H, W) bool, True = navigable, placed by `frame`.
    cell: coarse cell size in metres; must be a whole multiple of `frame.resolution`.
    Returns (free (h, w) bool, coarse GridFrame with the same origin). The fine
    mask is padded with obstacle at the bottom/right edge up to a whole number of
    coarse cells, so the coarse grid covers at least the same area.
    """
    free_mask = np.asarray(free_mask, bool)
    if free_mask.shape != tuple(frame.shape):
        raise PlanningError(f"free mask of shape {free_mask.shape} does not match its frame {frame.shape}")
    k = int(round(cell / frame.resolution))
    if k < 1 or abs(k * frame.resolution - cell) > 1e-6 * cell:
        raise PlanningError(f"planning cell {cell} m is not a whole multiple of the map's "
                            f"{frame.resolution} m pixels; pick a multiple such as {max(k, 1) * frame.resolution:g}")
    rows, cols = -(-free_mask.shape[0] // k), -(-free_mask.shape[1] // k)  # ceiling division
    padded = np.zeros((rows * k, cols * k), bool)
    padded[:free_mask.shape[0], :free_mask.shape[1]] = free_mask
    coarse = padded.reshape(rows, k, cols, k).all(axis=(1, 3))
    return coarse, GridFrame(k * frame.resolution, frame.origin, (rows, cols))


def allowed_moves(free: np.ndarray) -> np.ndarray:
    """(H, W) uint8 bit mask: bit k set when move MOVES[k] from that cell is allowed.

    A move is allowed when the cell and its target are free and inside the grid,
    and, for a diagonal move, both side cells it passes between are free too
    (no cutting of corners). Computed once per grid with array shifts, so the
    search loop never tests corners itself.
    """
    free = np.asarray(free, bool)
    pad = np.zeros((free.shape[0] + 2, free.shape[1] + 2), bool)
    pad[1:-1, 1:-1] = free
    H, W = free.shape

    def shifted(dr: int, dc: int) -> np.ndarray:  # (H, W): is the cell at (r+dr, c+dc) free?
        return pad[1 + dr:1 + dr + H, 1 + dc:1 + dc + W]

    bits = np.zeros(free.shape, np.uint8)
    for k, (dr, dc) in enumerate(MOVES):
        ok = free & shifted(dr, dc)
        if dr != 0 and dc != 0:
            ok &= shifted(dr, 0) & shifted(0, dc)
        bits |= ok.astype(np.uint8) << k
    return bits


# ----------------------------------------------------------------------------- 2. A* on the grid


def astar_grid(free: np.ndarray, start_rc, goal_rc, cost: np.ndarray | None = None,
               max_expansions: int | None = None, record_trace: bool = False) -> PlanResult:
    """A* from `start_rc` to `goal_rc` (integer (row, col)) on the (H, W) bool grid `free`.

    Moving into cell n costs (move length in cells) * (1 + cost[n]); `cost` is
    an optional (H, W) array of extra costs >= 0 (None: plain shortest path).
    The octile distance is then a lower bound of the remaining cost, so the
    path found is optimal. `max_expansions` bounds the search (default: the
    number of free cells, which A* never exceeds). Start and goal must be free
    cells (`plan_path` checks that and raises); here a violation also raises.
    Returns a PlanResult with `path_rc`, `length` in cells, and empty `path_xy`.
    """
    free = np.asarray(free, bool)
    H, W = free.shape
    (sr, sc), (gr, gc) = (int(v) for v in start_rc), (int(v) for v in goal_rc)
    for name, (r, c) in (("start", (sr, sc)), ("goal", (gr, gc))):
        if not (0 <= r < H and 0 <= c < W) or not free[r, c]:
            raise PlanningError(f"{name} cell ({r}, {c}) is off the {H}x{W} grid or not free")
    if cost is not None:
        cost = np.asarray(cost, float)
        if cost.shape != free.shape or not np.isfinite(cost).all() or (cost < 0).any():
            raise PlanningError(f"cost map must be a finite (H, W) = {free.shape} array >= 0")
    if max_expansions is None:
        max_expansions = int(free.sum())

    # Cheap reachability test first: with no corner cutting, two cells are
    # connected by 8-moves exactly when they are 4-connected.
    if not _same_component(free, (sr, sc), (gr, gc)):
        return _not_found("goal is not reachable: start and goal lie in different free regions", 0, [], W,
                          record_trace)

    # Flat indices (i = r*W + c) and plain Python containers (faster than numpy for one element
    # at a time) keep the inner loop fast.
    start, goal = sr * W + sc, gr * W + gc
    offsets = [dr * W + dc for dr, dc in MOVES]
    moves_from = _move_lists()                    # bit mask -> tuple of allowed move numbers
    move_bits = allowed_moves(free).ravel().tobytes()  # bytes: move_bits[i] is cell i's mask
    extra = None if cost is None else (1.0 + cost).ravel().tolist()
    g_score = array("d", [math.inf]) * (H * W)   # best cost found so far to each cell
    parent = array("q", [-1]) * (H * W)
    closed = bytearray(H * W)                     # 1 once a cell is expanded
    trace: list[int] = []

    def heuristic(i: int) -> float:  # octile distance to the goal, cells
        dr, dc = abs(i // W - gr), abs(i % W - gc)
        return dr + dc + DIAGONAL_SAVING * min(dr, dc)

    g_score[start] = 0.0
    # Heap entries (f = g + h, h, cell): among equal f, the cell nearer the goal comes
    # first, so on open floor A* runs straight at the goal instead of fanning out.
    h0 = heuristic(start)
    heap = [(h0, h0, start)]
    expansions = 0
    while heap:
        _, h, i = heapq.heappop(heap)
        if closed[i]:
            continue                             # a stale entry: i was reached cheaper before
        closed[i] = 1
        expansions += 1
        if record_trace:
            trace.append(i)
        if i == goal:
            break
        if expansions >= max_expansions:
            return _not_found(f"search stopped after max_expansions={max_expansions} cells", expansions,
                              trace, W, record_trace)
        g = g_score[i]
        for k in moves_from[move_bits[i]]:
            j = i + offsets[k]
            if closed[j]:
                continue
            new_g = g + (MOVE_LENGTHS[k] if extra is None else MOVE_LENGTHS[k] * extra[j])
            if new_g < g_score[j]:
                g_score[j] = new_g
                parent[j] = i
                dr, dc = abs(j // W - gr), abs(j % W - gc)     # heuristic(j), inlined for speed
                h = dr + dc + DIAGONAL_SAVING * (dr if dr < dc else dc)
                heapq.heappush(heap, (new_g + h, h, j))
    else:  # the heap ran dry; cannot happen after the component test, kept as a guard
        return _not_found("goal is not reachable from the start", expansions, trace, W, record_trace)

    # Walk the parents back from the goal.
    cells = [goal]
    while cells[-1] != start:
        cells.append(parent[cells[-1]])
    flat = np.array(cells[::-1], np.int64)
    path_rc = np.stack([flat // W, flat % W], axis=1)  # (N, 2) row, col
    steps = np.abs(np.diff(path_rc, axis=0)).sum(axis=1)
    length = float(np.where(steps == 2, SQRT2, 1.0).sum()) if len(steps) else 0.0
    return PlanResult(True, "", path_rc, np.zeros((0, 2)), length, float(g_score[goal]), expansions,
                      _trace_rc(trace, W) if record_trace else None)


# ----------------------------------------------------------------------------- 3. world coordinates


def plan_path(grid, start_xy, goal_xy, frame: GridFrame | None = None, cost: np.ndarray | None = None,
              max_expansions: int | None = None, record_trace: bool = False) -> PlanResult:
    """Shortest path between world points (x, y) in metres on a free grid.

    grid: a NavMap-like object with `.frame` (GridFrame) and `.free` ((H, W)
        bool) -- or an (H, W) bool array with `frame` given. To plan fast on a
        1 cm map, downsample it once (`downsample_free(nav.free, nav.frame,
        PLANNING_CELL)`) and pick starts and goals among the coarse free cells:
        a point free at 1 cm may fall in a coarse cell that is not all free.
    start_xy, goal_xy: (2,) world (x, y), metres.
    cost: (H, W) float >= 0; moving into cell n costs (move length in cells) * (1 + cost[n])
        (e.g. `data.episodes.clearance_cost`, the expert's margin); None: plain shortest path.
    max_expansions: give up (found=False) after this many expanded cells; None: the free cells' count.
    record_trace: keep the expansion order in `trace` (for pictures of the search).
    Raises PlanningError naming the start or the goal when it is off the map
    or inside an obstacle. An unreachable goal is not an error: the result has
    found=False and a reason. Returns a PlanResult whose `path_xy` (N, 2) runs
    through cell centres, starting and ending at the exact start and goal
    points, and whose `length` is the length of `path_xy` in metres.
    """
    free, frame = _free_and_frame(grid, frame)
    start_rc = _checked_cell("start", start_xy, free, frame)
    goal_rc = _checked_cell("goal", goal_xy, free, frame)
    res = astar_grid(free, start_rc, goal_rc, cost, max_expansions, record_trace)
    if not res.found:
        return res
    path_xy = frame.index_to_world(res.path_rc)   # (N, 2) world, cell centres
    path_xy[0], path_xy[-1] = np.asarray(start_xy, float), np.asarray(goal_xy, float)
    length = float(np.linalg.norm(np.diff(path_xy, axis=0), axis=1).sum())
    return PlanResult(True, "", res.path_rc, path_xy, length, res.cost, res.expansions, res.trace)


# ----------------------------------------------------------------------------- 4. waypoints


def resample_path(path_xy: np.ndarray, spacing: float = 0.10) -> np.ndarray:
    """(N, 2) polyline -> (M, 2) points every `spacing` metres of arc length (§3.3: 10 cm).

    The first point is the start; then one point every `spacing` along the
    polyline; the last point is the goal (the final gap is shorter than
    `spacing`, never zero). Consecutive duplicate points are allowed. A
    one-point path (start == goal) gives that point.
    """
    path_xy = np.asarray(path_xy, float)
    if path_xy.ndim != 2 or path_xy.shape[1] != 2 or len(path_xy) == 0:
        raise PlanningError(f"resample_path needs an (N, 2) array of world points, got shape {path_xy.shape}")
    if spacing <= 0:
        raise PlanningError(f"waypoint spacing must be > 0 metres, got {spacing}")
    seg = np.linalg.norm(np.diff(path_xy, axis=0), axis=1)   # (N-1,) segment lengths
    s = np.concatenate([[0.0], np.cumsum(seg)])               # (N,) arc length at each vertex
    total = s[-1]
    if total == 0.0:
        return path_xy[:1].copy()
    n_regular = int(np.floor(total / spacing + 1e-9))
    targets = np.arange(n_regular + 1) * spacing              # 0, spacing, ...
    if total - targets[-1] > 1e-9:
        targets = np.append(targets, total)                   # the goal
    else:
        targets[-1] = total
    x = np.interp(targets, s, path_xy[:, 0])
    y = np.interp(targets, s, path_xy[:, 1])
    return np.stack([x, y], axis=1)


# ----------------------------------------------------------------------------- helpers


def _free_and_frame(grid, frame):
    if frame is None:
        if not hasattr(grid, "frame"):
            raise PlanningError("plan_path needs a NavMap-like object (with .frame and .free) "
                                "or a bool free mask together with frame=GridFrame(...)")
        frame = grid.frame
        grid = getattr(grid, "free")
    free = np.asarray(grid, bool)
    if free.shape != tuple(frame.shape):
        raise PlanningError(f"free mask of shape {free.shape} does not match its frame {tuple(frame.shape)}")
    return free, frame


def _checked_cell(name: str, xy, free: np.ndarray, frame: GridFrame) -> tuple[int, int]:
    xy = np.asarray(xy, float)
    if xy.shape != (2,) or not np.isfinite(xy).all():
        raise PlanningError(f"{name} must be a finite world point (x, y) in metres, got {xy!r}")
    rc = frame.world_to_index(xy)
    if not frame.contains(rc):
        x0, x1, y0, y1 = frame.extent
        raise PlanningError(f"{name} ({xy[0]:.3f}, {xy[1]:.3f}) m is off the map "
                            f"(x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f} m); pick a point on the map")
    if not free[rc[0], rc[1]]:
        cell = (int(rc[0]), int(rc[1]))
        raise PlanningError(f"{name} ({xy[0]:.3f}, {xy[1]:.3f}) m lies in an obstacle (cell {cell} of the "
                            f"{frame.resolution:g} m planning grid is not free); pick a navigable point")
    return int(rc[0]), int(rc[1])


def _same_component(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    from scipy import ndimage

    labels, _ = ndimage.label(free)   # default structure = 4-connectivity
    return bool(labels[a] == labels[b])


_MOVE_LISTS: list[tuple[int, ...]] = []


def _move_lists() -> list[tuple[int, ...]]:
    """For each 8-bit mask, the tuple of move numbers whose bits are set (built once)."""
    if not _MOVE_LISTS:
        _MOVE_LISTS.extend(tuple(k for k in range(8) if m >> k & 1) for m in range(256))
    return _MOVE_LISTS


def _trace_rc(trace: list[int], W: int) -> np.ndarray:
    t = np.asarray(trace, np.int64)
    return np.stack([t // W, t % W], axis=1).reshape(-1, 2)


def _not_found(reason: str, expansions: int, trace: list[int], W: int, record_trace: bool) -> PlanResult:
    return PlanResult(False, reason, np.zeros((0, 2), np.int64), np.zeros((0, 2)), math.inf, math.inf,
                      expansions, _trace_rc(trace, W) if record_trace else None)


# ----------------------------------------------------------------------------- 5. many queries to one goal


class GoalField:
    """Cheapest paths to one goal cell from every cell of a fixed grid: one Dijkstra, then O(path) per query.

    For an agent that replans to the same goal on the same map at every step (the `astar-plan`
    baseline): `astar_grid` from each new start searches the grid again (in Python; a query across a
    1,000 m² building expands ~10^5 cells), while this runs one Dijkstra from the goal over the
    reversed move graph (scipy, compiled) and answers each start by following the predecessors.
    The moves and their costs are `astar_grid`'s (8-connected, no corner cutting, entering cell n
    costs the move length times 1 + cost[n]), so a path found has `astar_grid`'s cost, the optimum;
    among paths of equal cost it may pick another one.

    free: (H, W) bool; goal_rc: (row, col), a free cell; cost: (H, W) extra costs >= 0 or None.
    """

    def __init__(self, free: np.ndarray, goal_rc, cost: np.ndarray | None = None):
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        free = np.asarray(free, bool)
        H, W = free.shape
        gr, gc = (int(v) for v in goal_rc)
        if not (0 <= gr < H and 0 <= gc < W) or not free[gr, gc]:
            raise PlanningError(f"goal cell ({gr}, {gc}) is off the {H}x{W} grid or not free")
        extra = np.ones(free.shape) if cost is None else 1.0 + np.asarray(cost, float)
        bits = allowed_moves(free)
        flat = np.arange(H * W).reshape(H, W)
        src, dst, w = [], [], []
        for k, ((dr, dc), length) in enumerate(zip(MOVES, MOVE_LENGTHS)):
            r, c = np.nonzero((bits >> k) & 1)
            src.append(flat[r, c])
            dst.append(flat[r + dr, c + dc])
            w.append(length * extra[r + dr, c + dc])
        # reversed edges (to -> from): distances from the goal on it are costs to the goal on the grid
        graph = csr_matrix((np.concatenate(w), (np.concatenate(dst), np.concatenate(src))), shape=(H * W, H * W))
        dist, pred = dijkstra(graph, directed=True, indices=gr * W + gc, return_predecessors=True)
        self.shape, self.goal = (H, W), gr * W + gc
        self.cost_to_goal = dist.reshape(H, W)      # (H, W) in cell lengths x (1 + cost); inf: cut off
        self._next = pred                           # flat: the next cell towards the goal (-9999 none)

    def path_rc(self, start_rc) -> np.ndarray | None:
        """(N, 2) int64 (row, col) from start to goal, or None when the start cannot reach the goal."""
        H, W = self.shape
        r, c = (int(v) for v in start_rc)
        if not (0 <= r < H and 0 <= c < W) or not np.isfinite(self.cost_to_goal[r, c]):
            return None
        cells, i, nxt = [r * W + c], r * W + c, self._next
        while i != self.goal:
            i = int(nxt[i])
            cells.append(i)
        flat = np.asarray(cells, np.int64)
        return np.stack([flat // W, flat % W], axis=1)
