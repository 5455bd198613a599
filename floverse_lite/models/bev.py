"""Depth image -> bird's-eye-view (BEV) occupancy in front of the agent (paper §5.2).

"We first project the depth into a local binary occupancy map from a Bird's
Eye View (BEV) perspective, with a grid size of 20 x 50 and a resolution of
0.1 m, where 0 represents obstacles and 1 represents free space." (§5.2)

The grid convention (`BEVGrid`), used by everything that touches the local map
(occupancy, the SDF and its read-out in `models/sdf.py`, plots):

- The map lives in the **agent frame** of the current pose: x forward, y to
  the left, metres, origin at the agent (under the camera).
- The array is (rows, cols). Row i covers x in [x0 + i*cell, x0 + (i+1)*cell):
  row 0 is the row nearest the agent, rows grow forward. Column j covers
  y in (half_width - (j+1)*cell, half_width - j*cell]: column 0 is the
  leftmost (largest y), columns grow to the agent's right. half_width =
  cols * cell / 2, so the map is centred on the agent's heading.
- A cell's value is its value at its **centre**: x = x0 + (i + 0.5) * cell,
  y = half_width - (j + 0.5) * cell. A point is binned into the cell it lies
  in (floor of the coordinates above), and the bilinear read-out interpolates
  between cell centres, so a point at a cell's centre reads exactly that cell.
- Drawn with `imshow(..., origin="lower", extent=grid.extent)` and points
  plotted at (-y, x) (`grid.plot_xy`), forward is up and the agent's left is
  on the left of the picture.
- Defaults: 20 rows x 50 columns at 0.1 m (2 m ahead x 5 m wide), the paper's
  text; `BEVGrid.released()` gives the authors' released 40 x 50 (4 m x 5 m).

Occupancy rule. Every depth pixel that saw something (`Camera.saw`: closer than
the far plane) is turned back into a 3-D point with the simulator's own camera
model (`floverse_lite.geometry.camera.Camera`: z-depth, the rays TinyRenderer
samples). A point in the agent's body band (`Camera.in_body`, 0.10-1.50 m above
the floor: what the agent's cylinder would hit; the floor and door lintels are
not obstacles) marks its cell 0 (obstacle).
**Every other cell is 1 (free), seen or not**: cells outside the camera's
view (the wedge behind 45 degrees either side, the strip under the camera's
lower field of view) and cells hidden behind an obstacle are unknown to the
depth image and are counted as free, as in the paper's binary map. The refiner
must not treat them as walls, or the agent's own surroundings (mostly unseen at
90 degrees hfov) would read as collisions. `view_mask` gives the cells inside
the camera's view wedge for plots.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from .. import validate
from ..geometry.camera import Camera, as_camera


@dataclass(frozen=True)
class BEVGrid:
    """The local map's grid: `rows` along x (forward), `cols` along y, square cells of `cell` metres.

    x0: x (agent frame, m) of the near edge of row 0. See the module docstring for the convention.
    """

    rows: int = 20
    cols: int = 50
    cell: float = 0.1
    x0: float = 0.0

    def __post_init__(self):
        validate.positive_int("rows", self.rows, minimum=2)
        validate.positive_int("cols", self.cols, minimum=2)
        validate.finite("cell", self.cell, above=0.0)
        validate.finite("x0", self.x0)

    @classmethod
    def released(cls) -> "BEVGrid":
        """The authors' released code's 40 x 50 grid (4 m ahead x 5 m wide) at 0.1 m (REFERENCE §3)."""
        return cls(rows=40, cols=50, cell=0.1)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def half_width(self) -> float:
        """Half the map's width, m: columns span y in [-half_width, +half_width]."""
        return self.cols * self.cell / 2

    @property
    def x1(self) -> float:
        """x (m) of the far edge of the last row."""
        return self.x0 + self.rows * self.cell

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) for `imshow(..., origin="lower")` in the (-y, x) plot coordinates."""
        return (-self.half_width, self.half_width, self.x0, self.x1)

    def cell_of(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int64 arrays of the cells holding agent-frame points xy (..., 2); may lie outside."""
        xy = np.asarray(xy, float)
        row = np.floor((xy[..., 0] - self.x0) / self.cell).astype(np.int64)
        col = np.floor((self.half_width - xy[..., 1]) / self.cell).astype(np.int64)
        return row, col

    def centre(self, row, col) -> np.ndarray:
        """Agent-frame (x, y) (..., 2) of the centres of cells (row, col)."""
        row, col = np.asarray(row, float), np.asarray(col, float)
        return np.stack([self.x0 + (row + 0.5) * self.cell, self.half_width - (col + 0.5) * self.cell], -1)

    def inside(self, xy) -> np.ndarray:
        """(...,) bool: agent-frame points xy (..., 2) that lie on the map."""
        row, col = self.cell_of(xy)
        return (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)

    def normalized(self, xy: torch.Tensor) -> torch.Tensor:
        """Agent-frame points (..., 2) -> `grid_sample` coordinates (..., 2) with align_corners=False.

        grid_sample's (-1, -1) is the outer corner of pixel (0, 0), its (+1, +1)
        the outer corner of pixel (rows-1, cols-1); the first coordinate runs
        along columns. Column j's centre (y = half_width - (j + 0.5) cell) maps
        to -1 + (2j + 1) / cols, row i's centre to -1 + (2i + 1) / rows: the
        same cell centres as `centre`, no half-cell offset.
        """
        gx = -xy[..., 1] / self.half_width                               # along columns (y, right positive)
        gy = 2.0 * (xy[..., 0] - self.x0) / (self.rows * self.cell) - 1.0  # along rows (x, forward)
        return torch.stack([gx, gy], dim=-1)

    @staticmethod
    def plot_xy(xy) -> tuple[np.ndarray, np.ndarray]:
        """Plot coordinates (u, v) = (-y, x) of agent-frame points (..., 2), matching `extent`."""
        xy = np.asarray(xy, float)
        return -xy[..., 1], xy[..., 0]


def _as_batch(depth) -> torch.Tensor:
    """Depth (H, W), (B, H, W) or (B, 1, H, W), numpy or torch -> (B, H, W) float32 tensor."""
    d = torch.as_tensor(np.asarray(depth) if not torch.is_tensor(depth) else depth).float()
    if d.dim() == 4:
        if d.shape[1] != 1:
            raise ValueError(f"depth batch must be (B, 1, H, W), got {tuple(d.shape)}")
        d = d[:, 0]
    elif d.dim() == 2:
        d = d[None]
    elif d.dim() != 3:
        raise ValueError(f"depth must be (H, W), (B, H, W) or (B, 1, H, W), got {tuple(d.shape)}")
    return d


def camera_rays(camera, height: int, width: int) -> torch.Tensor:
    """(H, W, 3) float32 rays of the camera (a `Camera` or a `SimConfig`) for an H x W depth image (agent frame,
    per metre); another size than the camera's keeps its field of view (e.g. a policy that resized its input)."""
    return torch.from_numpy(as_camera(camera).rays(height, width)).float()


def depth_points(depth, camera: Camera | None = None) -> torch.Tensor:
    """Metric z-depth -> (B, H, W, 3) points: agent-frame x (forward), y (left), z above the floor, metres."""
    camera = as_camera(camera)
    d = _as_batch(depth)
    rays = camera_rays(camera, d.shape[-2], d.shape[-1]).to(d.device)   # (H, W, 3)
    pts = d[..., None] * rays                                      # (B, H, W, 3) from the camera
    return torch.cat([pts[..., :2], pts[..., 2:] + camera.camera_height], dim=-1)


def occupancy(depth, grid: BEVGrid | None = None, camera: Camera | None = None,
              z_min: float | None = None, z_max: float | None = None) -> torch.Tensor:
    """BEV occupancy (B, rows, cols) float32 of depth images: 1 free (or unseen), 0 obstacle.

    depth: (H, W), (B, H, W) or (B, 1, H, W) metric z-depth, metres, from the
    simulator's camera `camera` (a `Camera` or a `SimConfig`; default Camera()). Pixels
    at the far plane saw nothing (`Camera.saw`). z_min, z_max: the height band above
    the floor that counts as obstacle (default the agent's body, `Camera.in_body`).
    See the module docstring for the rule and the grid.
    """
    grid = grid or BEVGrid()
    camera = as_camera(camera)
    d = _as_batch(depth)
    B = d.shape[0]
    pts = depth_points(d, camera)                                  # (B, H, W, 3)
    row = torch.floor((pts[..., 0] - grid.x0) / grid.cell).long()
    col = torch.floor((grid.half_width - pts[..., 1]) / grid.cell).long()
    z = pts[..., 2]
    band = camera.in_body(z) if z_min is None and z_max is None else (
        (z >= (camera.agent_bottom if z_min is None else z_min)) & (z <= (camera.agent_top if z_max is None else z_max)))
    hit = (camera.saw(d) & band
           & (row >= 0) & (row < grid.rows) & (col >= 0) & (col < grid.cols))
    b = torch.arange(B, device=d.device).view(B, 1, 1).expand_as(row)
    flat = (b * grid.rows + row) * grid.cols + col                 # (B, H, W) index into the flat maps
    occ = torch.ones(B * grid.rows * grid.cols, device=d.device)
    occ[flat[hit]] = 0.0
    return occ.view(B, grid.rows, grid.cols)


def view_mask(grid: BEVGrid | None = None, camera: Camera | None = None) -> np.ndarray:
    """(rows, cols) bool: cells whose centre lies inside the camera's horizontal view wedge and range.

    Only for pictures: cells outside it are never seen and read free (module docstring).
    """
    grid = grid or BEVGrid()
    camera = as_camera(camera)
    rows, cols = np.meshgrid(np.arange(grid.rows), np.arange(grid.cols), indexing="ij")
    xy = grid.centre(rows, cols)
    t = math.tan(math.radians(camera.hfov_deg) / 2)
    return (np.abs(xy[..., 1]) <= t * xy[..., 0]) & (xy[..., 0] < camera.far)
