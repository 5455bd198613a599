"""Rooms read off a floor plan, and the order an explorer visits them in (for `evaluation.explorer`).

A floor plan (`geometry.floorplan.FloorPlan`) draws walls; doors are gaps in them. The rooms of a
plan, found with the plan alone (no scene annotation), on the planning grid of `occupancy.plan_blocked`:

1. Inside: the free cells not connected to the raster's border (the border's component is outside).
2. Cores: the inside cells farther than `door_clearance` (0.45 m) from every wall. A door is at most
   about 1 m wide, so its middle is about 0.5 m from its jambs: at 0.45 m most doors close and the
   inside falls apart into one core per room (a corridor of 1.2 m or more keeps its own). Cores smaller
   than `min_area` (0.15 m^2) are dropped.
3. Rooms: every inside cell joins its nearest core (`PlanRooms.labels`); a room's centre
   (`PlanRooms.centres`) is its core cell farthest from the walls, where a look around sees the most.

`visiting_order(rooms, start_xy)`: nearest first, greedily, by the walking distance on the plan
(`geometry.astar.GoalField` from each room's centre), every reachable room exactly once; rooms the
plan cannot reach from the start come last, nearest in a straight line first.
Frames: grids (h, w) on a `GridFrame` (world metres, rows along -y).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.astar import GoalField
from ..geometry.grid import GridFrame

DOOR_CLEARANCE = 0.45   # m: cores are the cells farther than this from every wall
MIN_ROOM_AREA = 0.15    # m^2: smaller cores (wall ends, niches) are not rooms


@dataclass(frozen=True)
class PlanRooms:
    """labels: (h, w) int, room index per inside cell (-1 outside or on a wall); centres: (R, 2) world m;
    areas: (R,) m^2 of each room's cells; frame: the grid's `GridFrame`."""

    labels: np.ndarray
    centres: np.ndarray
    areas: np.ndarray
    frame: GridFrame

    def __len__(self) -> int:
        return len(self.centres)

    def room_of(self, xy) -> int:
        """The room index at world (x, y), -1 outside every room or off the grid."""
        rc = self.frame.world_to_index(np.asarray(xy, float))
        return int(self.labels[rc[0], rc[1]]) if self.frame.contains(rc) else -1


def inside_cells(blocked: np.ndarray) -> np.ndarray:
    """(h, w) bool: free cells (not `blocked`) whose 4-connected component does not touch the grid's border."""
    from scipy import ndimage as ndi

    lab, _ = ndi.label(~blocked)
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    return ~blocked & ~np.isin(lab, border[border > 0])


def plan_rooms(blocked: np.ndarray, frame: GridFrame, door_clearance: float = DOOR_CLEARANCE,
               min_area: float = MIN_ROOM_AREA) -> PlanRooms:
    """The rooms of a plan's wall grid `blocked` (h, w) bool on `frame` (see the module docstring)."""
    from scipy import ndimage as ndi

    inside = inside_cells(blocked)
    cell = frame.resolution
    dist = ndi.distance_transform_edt(inside) * cell                        # (h, w) m to the nearest wall
    cores, n = ndi.label(dist > door_clearance)
    sizes = np.bincount(cores.ravel(), minlength=n + 1)[1:] * cell ** 2
    keep = np.flatnonzero(sizes >= min_area) + 1
    labels = np.full(blocked.shape, -1, np.int64)
    if not len(keep):
        if inside.any():                                                     # one room: the whole inside
            labels[inside] = 0
            rc = np.unravel_index(np.argmax(np.where(inside, dist, -1)), dist.shape)
            return PlanRooms(labels, frame.index_to_world(np.array(rc))[None], np.array([inside.sum() * cell ** 2]),
                             frame)
        return PlanRooms(labels, np.zeros((0, 2)), np.zeros(0), frame)
    core_index = np.full(n + 1, -1, np.int64)
    core_index[keep] = np.arange(len(keep))
    core = core_index[cores]                                                 # (h, w) room of a core cell, -1
    _, (ir, ic) = ndi.distance_transform_edt(core < 0, return_indices=True)  # nearest core cell of every cell
    labels[inside] = core[ir[inside], ic[inside]]
    centres = []
    for k in range(len(keep)):
        rc = np.unravel_index(np.argmax(np.where(core == k, dist, -1)), dist.shape)
        centres.append(frame.index_to_world(np.array(rc)))
    areas = np.bincount(labels[labels >= 0], minlength=len(keep)) * cell ** 2
    return PlanRooms(labels, np.array(centres, float).reshape(-1, 2), areas.astype(float), frame)


def visiting_order(rooms: PlanRooms, start_xy, free: np.ndarray) -> list[int]:
    """Room indices, nearest first from `start_xy` and then from each room visited (walking distance on the
    (h, w) bool grid `free` of the rooms' frame); every room exactly once, those `free` cannot reach last."""
    n = len(rooms)
    if n == 0:
        return []
    frame = rooms.frame
    cells = [frame.world_to_index(c) for c in rooms.centres]
    fields = []
    for rc in cells:
        f = free.copy()
        f[rc[0], rc[1]] = True
        fields.append(GoalField(f, rc).cost_to_goal)                         # (h, w) cells from anywhere
    here = frame.world_to_index(np.asarray(start_xy, float))
    here = here if frame.contains(here) else None
    order, left = [], set(range(n))
    pos_xy = np.asarray(start_xy, float)
    while left:
        costs = {k: (fields[k][here[0], here[1]] if here is not None else np.inf) for k in left}
        reach = [k for k in left if np.isfinite(costs[k])]
        if reach:
            nxt = min(reach, key=lambda k: (costs[k], k))
        else:
            nxt = min(left, key=lambda k: (float(np.linalg.norm(rooms.centres[k] - pos_xy)), k))
        order.append(nxt)
        left.discard(nxt)
        here, pos_xy = cells[nxt], rooms.centres[nxt]
    return order
