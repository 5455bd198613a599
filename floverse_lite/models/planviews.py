"""What the planner is given of the floor plan (paper §5.1 "floor plan features C_F"): four views, one option.

`plan_view` chooses exactly what the network receives of the floor plan F:

- ``global`` (the released code, REFERENCE §5): the whole plan image resized to
  S x S (one channel, 1 free / 0 wall). The agent's place on it is *not* given:
  poses and goals are in the agent frame, so the network must guess where it is.
- ``egocentric``: an S x S crop of the plan around the agent's pose, rotated so
  that the agent's heading points up (image row 0 is `S/2 * resolution` metres
  ahead), `ego_resolution` metres per pixel (default 0.1 m: a 6.4 m square at
  S = 64), the agent at the centre; outside the plan reads as wall (0).
- ``route`` (the kit's own): a sub-goal `route_lookahead` metres (default 1.5 m)
  down the geodesic distance field of the goal, computed on the floor plan alone
  (walls only, no navigable map, no furniture), given as (x, y) in the agent
  frame (metres) with a flag saying it is there. The field needs the goal's
  position: always for point goals; for image and object goals only when the
  evaluator gives the goal position (labelled "goal position given"); without it
  the flag is 0 and the sub-goal zeros.
- ``ego_route``: both the egocentric crop and the route sub-goal. One planner for all three goal types
  sees the plan around it for every goal (so an object or image goal without its position still gets
  the plan), and the route where a goal point is given.
- ``none``: no floor plan (the paper's "w/o F" ablation).

With `PlannerConfig.plan_visited` the egocentric crop (``egocentric``, ``ego_route``) gains a second
channel (`EgocentricView.visited`): 1 where the crop lies within `VISITED_RADIUS` of the path walked so
far, 0 elsewhere. It is what a plan can tell of a goal that has no position: which part of the plan the
agent has already been through, so that the rooms not yet visited stand out.

With `PlannerConfig.plan_rooms` (the kit's variant) the crop gains one more channel (`EgocentricView.rooms`):
each typed room of the plan (`geometry.typedrooms.TypedRooms`) shaded by how often the goal's category is
found in a room of its type in the training apartments (`PlannerConfig.room_prior`), 1 for its likeliest
type; zeros for point and image goals, for a category the prior has not seen and for a plan without types.

The route field (`RouteField`): the plan is pooled to `cell` metres (a cell is
a wall if any plan pixel in it is a wall), every free cell costs
1 + 3 * max(0, 1 - clearance / 0.4 m) per metre travelled (so the route keeps
off walls as the kit's margin expert does), and Dijkstra over 8-connected cells
from the goal gives the distance field. The sub-goal follows the steepest
descent of the field from the agent's cell for `route_lookahead` metres.
"""
from __future__ import annotations

import math

import numpy as np

from .. import validate
from ..geometry.floorplan import FloorPlan
from ..geometry.frames import to_agent_frame
from ..geometry.grid import any_pool

PLAN_VIEWS = ("global", "egocentric", "route", "ego_route", "none")
ROUTE_CELL = 0.10          # m, cell of the route field
ROUTE_CLEARANCE = 0.40     # m, clearance below which a cell costs more
ROUTE_LOOKAHEAD = 1.5      # m, how far down the field the sub-goal lies
VISITED_RADIUS = 1.0       # m, how far either side of the walked path the visited channel marks the plan
_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def check_plan_view(view: str) -> str:
    """`view` when it is one of PLAN_VIEWS, else a ValueError naming them (and the nearest)."""
    return validate.check_choice("plan_view", view, PLAN_VIEWS)


def plan_image_view(view: str):
    """Which plan image the view encodes: "global", "egocentric" or None."""
    return {"global": "global", "egocentric": "egocentric", "ego_route": "egocentric"}.get(check_plan_view(view))


def uses_route(view: str) -> bool:
    """Whether the view gives the route sub-goal."""
    return check_plan_view(view) in ("route", "ego_route")


def plan_free(floor_plan: FloorPlan) -> np.ndarray:
    """(H, W) float32, 1 free, 0 wall."""
    return (floor_plan.image > 0).astype(np.float32)


def global_view(floor_plan: FloorPlan, size: int) -> np.ndarray:
    """(size, size) float32: the whole plan resized (INTER_AREA), 1 free / 0 wall; the agent is not marked."""
    import cv2

    return cv2.resize(plan_free(floor_plan), (size, size), interpolation=cv2.INTER_AREA)


class EgocentricView:
    """Crops of one plan around poses: `crop(pose)` -> (size, size) float32, heading up, agent at the centre.

    The plan is first pooled (INTER_AREA) to `resolution` metres per pixel, then warped per pose.
    Output pixel (r, c) shows the agent-frame point x = (size/2 - r - 0.5) * res (forward),
    y = (size/2 - c - 0.5) * res (left).

    rooms: the level's `geometry.typedrooms.TypedRooms` (world frame, as the plan); room_weights:
    (len(ROOM_TYPES),) one weight per room type (`typedrooms.goal_weights`). With both, `rooms(pose)` crops
    the rooms shaded by their weight; without, it gives zeros.
    """

    def __init__(self, floor_plan: FloorPlan, size: int = 64, resolution: float = 0.10, rooms=None,
                 room_weights=None):
        import cv2

        self.size, self.res = int(size), float(resolution)
        f = floor_plan.frame
        scale = f.resolution / self.res
        h, w = max(1, round(f.shape[0] * scale)), max(1, round(f.shape[1] * scale))
        self.small = cv2.resize(plan_free(floor_plan), (w, h), interpolation=cv2.INTER_AREA)
        self.sx, self.sy = f.shape[1] * f.resolution / w, f.shape[0] * f.resolution / h   # m per small pixel
        self.origin = f.origin
        self.room_small = None   # (h, w) float32: each typed room's weight, on the pooled grid
        # (len(ROOM_TYPES),) float32 weight per room type, or None
        self.room_weights = None if room_weights is None else np.asarray(room_weights, np.float32).reshape(-1)
        if rooms is not None and room_weights is not None:
            lut = np.concatenate([[0.0], self.room_weights]).astype(np.float32)
            types = cv2.resize(rooms.raster(f), (w, h), interpolation=cv2.INTER_NEAREST)   # NO_ROOM = -1 -> 0
            self.room_small = lut[types.astype(np.int64) + 1]

    def crop(self, pose) -> np.ndarray:
        """(size, size) float32: the plan (1 free, 0 wall) around world `pose` (3,), heading up."""
        return self._warp(self.small, pose)

    def rooms(self, pose) -> np.ndarray:
        """(size, size) float32, pixels as `crop(pose)`: the goal's weight of the room type under each pixel
        (`geometry.typedrooms.goal_weights`: 1 for the type the goal's category is most often found in), zeros
        where no typed room is or when the view has no rooms or no weights."""
        if self.room_small is None:
            return np.zeros((self.size, self.size), np.float32)
        return self._warp(self.room_small, pose)

    def _warp(self, small: np.ndarray, pose) -> np.ndarray:
        import cv2

        x0, y0, yaw = (float(v) for v in pose)
        c, s, n, r = math.cos(yaw), math.sin(yaw), self.size, self.res
        # output (col u, row v) -> agent (fx, ly) = ((n/2 - v - .5) r, (n/2 - u - .5) r) -> world -> small pixel
        # world x = x0 + c fx - s ly ; world y = y0 + s fx + c ly
        # small col = (x - ox) / sx ; small row = (oy - y) / sy
        ox, oy = self.origin
        # fx = a0 - r v, ly = a0 - r u with a0 = (n/2 - .5) r
        a0 = (n / 2 - 0.5) * r
        # x = x0 + c (a0 - r v) - s (a0 - r u) = (x0 + (c - s) a0) + s r u - c r v
        # y = y0 + s (a0 - r v) + c (a0 - r u) = (y0 + (s + c) a0) - c r u - s r v
        xc, yc = x0 + (c - s) * a0, y0 + (s + c) * a0
        M = np.array([[s * r / self.sx, -c * r / self.sx, (xc - ox) / self.sx - 0.5],
                      [c * r / self.sy, s * r / self.sy, (oy - yc) / self.sy - 0.5]], np.float64)
        return cv2.warpAffine(small, M, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)

    def channels(self, pose, walked=None, rooms: bool = False) -> np.ndarray:
        """(C, size, size) float32: `crop(pose)`, then `visited(walked, pose)` when `walked` is given
        (`PlannerConfig.plan_visited`), then `rooms(pose)` when `rooms` (`PlannerConfig.plan_rooms`): the
        plan image the planner reads at `pose`, C = 1 to 3."""
        chans = [self.crop(pose)] + ([self.visited(walked, pose)] if walked is not None else [])
        chans += [self.rooms(pose)] if rooms else []
        return np.stack(chans).astype(np.float32)

    def visited(self, walked, pose, radius: float = VISITED_RADIUS) -> np.ndarray:
        """(size, size) float32 in {0, 1}, pixels as `crop(pose)`: 1 within `radius` metres of the walked path.

        walked: (k, 2) world positions walked, oldest first (k >= 1; the current one last, as `path_input`
        takes them): expert waypoints 10 cm apart in training, the poses the policy was called at (about
        1 m apart) in closed loop; the path is the polyline through them, so both give the same band.
        """
        import cv2

        pts = to_agent_frame(np.asarray(walked, float).reshape(-1, 2), np.asarray(pose, float).reshape(3))
        n, r = self.size, self.res
        # agent (forward fx, left ly) -> crop pixel (col u, row v): v = n/2 - fx/r - 0.5, u = n/2 - ly/r - 0.5
        u, v = n / 2 - pts[:, 1] / r - 0.5, n / 2 - pts[:, 0] / r - 0.5
        SHIFT = 4                                    # cv2's sub-pixel bits: coordinates in 1/16 pixel
        xy = np.clip(np.round(np.stack([u, v], -1) * (1 << SHIFT)), -(1 << 24), 1 << 24).astype(np.int32)
        out = np.zeros((n, n), np.uint8)
        width = max(1, int(round(2 * radius / r)))
        cv2.polylines(out, [xy.reshape(-1, 1, 2)], False, 1, thickness=width, lineType=cv2.LINE_8, shift=SHIFT)
        cv2.circle(out, tuple(int(c) for c in xy[-1]), int(round(radius / r * (1 << SHIFT))), 1, -1,
                   cv2.LINE_8, SHIFT)
        return out.astype(np.float32)


class RouteField:
    """The geodesic distance field of a goal on the floor plan alone, and sub-goals down it.

    floor_plan: the level's FloorPlan; goal_xy: (2,) world metres. `distance` (h, w) float64 metres-with-cost
    on cells of `cell` metres (inf where unreachable), `frame` its (origin, cell).
    """

    def __init__(self, floor_plan: FloorPlan, goal_xy, cell: float = ROUTE_CELL):
        from scipy import ndimage
        from scipy.sparse.csgraph import dijkstra

        from ..geometry.pathlength import grid_graph

        f = floor_plan.frame
        k = max(1, int(round(cell / f.resolution)))
        self.cell = k * f.resolution
        blocked = any_pool(floor_plan.image == 0, k, pad=True)   # (h, w) a cell with any wall pixel; outside: wall
        h, w = blocked.shape
        free = ~blocked
        clearance = ndimage.distance_transform_edt(free) * self.cell
        cost = 1.0 + 3.0 * np.clip(1.0 - clearance / ROUTE_CLEARANCE, 0.0, 1.0)   # (h, w) per metre
        self.origin, self.shape, self.free = f.origin, (h, w), free
        g = grid_graph(free, cost, self.cell)                    # A*'s moves, each weighted by its cells' cost
        self.goal_xy = np.asarray(goal_xy, float).reshape(2)
        src = self._nearest_free(self._cell_of(self.goal_xy))
        self.distance = dijkstra(g, indices=int(src[0] * w + src[1]), directed=True).reshape(h, w)

    def _cell_of(self, xy) -> tuple[int, int]:
        r = int(math.floor((self.origin[1] - xy[1]) / self.cell))
        c = int(math.floor((xy[0] - self.origin[0]) / self.cell))
        return min(max(r, 0), self.shape[0] - 1), min(max(c, 0), self.shape[1] - 1)

    def _centre(self, rc) -> np.ndarray:
        return np.array([self.origin[0] + (rc[1] + 0.5) * self.cell, self.origin[1] - (rc[0] + 0.5) * self.cell])

    def _nearest_free(self, rc, mask=None) -> tuple[int, int]:
        mask = self.free if mask is None else mask
        if mask[rc]:
            return rc
        rr, cc = np.nonzero(mask)
        if len(rr) == 0:
            return rc
        i = int(np.argmin((rr - rc[0]) ** 2 + (cc - rc[1]) ** 2))
        return int(rr[i]), int(cc[i])

    def path(self, xy, lookahead: float = ROUTE_LOOKAHEAD) -> np.ndarray:
        """(M, 2) world points of the steepest-descent walk from `xy` for `lookahead` metres (or to the goal)."""
        rc = self._nearest_free(self._cell_of(xy), np.isfinite(self.distance))
        pts = [self._centre(rc)]
        walked = 0.0
        h, w = self.shape
        while walked < lookahead:
            best, best_d = None, self.distance[rc]
            for dr, dc in _NEIGHBOURS:
                r, c = rc[0] + dr, rc[1] + dc
                if 0 <= r < h and 0 <= c < w and self.distance[r, c] < best_d:
                    best, best_d = (r, c), self.distance[r, c]
            if best is None:      # the goal's cell
                break
            walked += self.cell * math.hypot(best[0] - rc[0], best[1] - rc[1])
            rc = best
            pts.append(self._centre(rc))
        return np.array(pts)

    def subgoal(self, pose, lookahead: float = ROUTE_LOOKAHEAD) -> np.ndarray:
        """(2,) agent-frame (x forward, y left, m) sub-goal `lookahead` metres down the field from `pose`.

        Within `lookahead` of the goal along the field it is the goal itself.
        """
        p = self.path(pose[:2], lookahead)
        end = p[-1]
        if np.isclose(self.distance[self._cell_of(end)], np.nanmin(self.distance)):
            end = self.goal_xy
        return to_agent_frame(end[None], pose)[0]

    def geodesic(self, xy) -> float:
        """The field's value (cost-weighted metres) at the cell of `xy` (inf when cut off)."""
        return float(self.distance[self._cell_of(xy)])
