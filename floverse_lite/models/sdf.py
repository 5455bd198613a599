"""Signed distance field of the local BEV map, its read-out at waypoints, the collision loss and f_SDF (§5.2).

"Next, we compute a local Signed Distance Field (SDF), which is then encoded
using a CNN ... L_collision = 1/N sum_i exp(-lambda rho_i), where rho_i is the
l2 distance from the i-th point to the nearest obstacle ... to ensure
differentiability, rho_i is computed from the SDF after applying linear
interpolation." (§5.2)

Definitions (grid convention: `floverse_lite.models.bev.BEVGrid`; values at cell centres):

- `signed_distance(occ, grid)`: per sample, scipy's exact Euclidean distance
  transform, in metres. A free cell reads the distance from its centre to the
  nearest obstacle cell's centre (> 0); an obstacle cell on the boundary of an
  obstacle reads 0, one deeper inside reads minus its distance to the nearest
  boundary obstacle cell (free cells' distance - one cell), so a waypoint
  standing on an observed obstacle point reads rho = 0 and the field is
  continuous across the boundary. Each sample is transformed on its own 2-D map
  (the released code transformed a (B, H, W) batch as one 3-D volume, leaking
  distances across samples: REFERENCE §6). A map with no obstacle reads
  `max_distance` everywhere; all values are clipped to `max_distance`
  (default: the map's diagonal, the largest in-map distance).
- `read_sdf(sdf, xy, grid)`: bilinear interpolation between cell centres with
  `torch.nn.functional.grid_sample` (align_corners=False, `BEVGrid.normalized`),
  differentiable in xy. **Points outside the map read the value at the nearest
  point of the map's border** (padding_mode="border"), never 0: the released
  code read 0 (a collision) outside, which punishes any trajectory leaving the
  2 m x 5 m window; a constant "free" value instead would reward leaving it.
- `collision_loss(rho, lam)`: mean_i exp(-lam * rho_i) over waypoints (lam = 1 in the paper).
- `SDFEncoder`: the CNN embedding f_SDF of the SDF map.
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.ndimage import distance_transform_edt

from .bev import BEVGrid


def signed_distance(occ, grid: BEVGrid | None = None, max_distance: float | None = None) -> torch.Tensor:
    """(B, rows, cols) occupancy (1 free, 0 obstacle; numpy or torch) -> (B, rows, cols) float32 SDF, metres.

    (rows, cols) input gives (1, rows, cols). See the module docstring for the values. The transform runs
    on the CPU (scipy); a torch input gets its result on its own device.
    """
    grid = grid or BEVGrid()
    o = occ.detach().cpu().numpy() if torch.is_tensor(occ) else np.asarray(occ)
    if o.ndim == 2:
        o = o[None]
    if o.ndim != 3 or o.shape[1:] != grid.shape:
        raise ValueError(f"occupancy must be (B, {grid.rows}, {grid.cols}) for this grid, got {o.shape}")
    cap = math.hypot(grid.rows, grid.cols) * grid.cell if max_distance is None else float(max_distance)
    free = o > 0.5                                                  # (B, R, C)
    out = np.full(o.shape, cap, np.float32)
    for b in range(len(o)):                                         # one 2-D transform per sample
        if free[b].all():
            continue                                                # no obstacle: max_distance everywhere
        outside = distance_transform_edt(free[b])                   # free cells: cells to nearest obstacle
        if free[b].any():
            inside = np.maximum(distance_transform_edt(~free[b]) - 1.0, 0.0)   # obstacle cells: depth
        else:
            inside = np.zeros(o.shape[1:])
        out[b] = np.minimum((outside - inside) * grid.cell, cap)
    return torch.from_numpy(out).to(occ.device) if torch.is_tensor(occ) else torch.from_numpy(out)


def read_sdf(sdf: torch.Tensor, xy: torch.Tensor, grid: BEVGrid | None = None) -> torch.Tensor:
    """SDF values (B, ...) at agent-frame points xy (B, ..., 2), metres; bilinear, differentiable in xy.

    sdf: (B, rows, cols), or (1, rows, cols) shared by every row of xy.
    Outside the map: the value at the nearest border point (module docstring).
    """
    grid = grid or BEVGrid()
    if sdf.dim() != 3 or tuple(sdf.shape[1:]) != grid.shape:
        raise ValueError(f"sdf must be (B, {grid.rows}, {grid.cols}), got {tuple(sdf.shape)}")
    if xy.shape[-1] != 2:
        raise ValueError(f"points must be (..., 2) agent-frame (x, y), got {tuple(xy.shape)}")
    B = xy.shape[0]
    if sdf.shape[0] == 1 and B != 1:
        sdf = sdf.expand(B, -1, -1)
    elif sdf.shape[0] != B:
        raise ValueError(f"sdf batch {sdf.shape[0]} does not match the points' batch {B}")
    g = grid.normalized(xy.reshape(B, 1, -1, 2).to(sdf.dtype))     # (B, 1, M, 2)
    v = F.grid_sample(sdf[:, None], g, mode="bilinear", padding_mode="border", align_corners=False)
    return v.reshape(xy.shape[:-1])                                  # (B, ...)


def collision_loss(rho: torch.Tensor, lam: float = 1.0, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Per-trajectory collision loss mean_i exp(-lam * rho_i) (§5.2): rho (B, N) metres -> (B,).

    mask: (B, N) bool, waypoints to count (e.g. not padded); None counts all.
    """
    e = torch.exp(-lam * rho)
    if mask is None:
        return e.mean(-1)
    m = mask.to(e.dtype)
    return (e * m).sum(-1) / m.sum(-1).clamp_min(1.0)


def sdf_input(sdf: torch.Tensor, scale: float = 1.0) -> torch.Tensor:
    """SDF (B, rows, cols) metres -> the CNN's (B, 1, rows, cols) input tanh(sdf / scale), in (-1, 1).

    Squashing keeps the near field (where collisions happen) finely resolved and
    the "no obstacle" cap from dominating.
    """
    return torch.tanh(sdf / scale)[:, None]


class SDFEncoder(nn.Module):
    """f_SDF: a small CNN on the SDF map (B, rows, cols) metres -> (B, embed_dim).

    Three 3x3 conv blocks (GroupNorm, Mish; the last two stride 2), pooled to a
    fixed 4 x 8 so any grid size works and the layout (where the obstacles are)
    survives, then a linear layer. The paper does not give the CNN.
    """

    def __init__(self, embed_dim: int = 128, channels: int = 32, scale: float = 1.0):
        super().__init__()
        c = channels
        self.scale = scale

        def block(i, o, s):
            return nn.Sequential(nn.Conv2d(i, o, 3, stride=s, padding=1), nn.GroupNorm(8, o), nn.Mish())

        self.net = nn.Sequential(block(1, c, 1), block(c, 2 * c, 2), block(2 * c, 2 * c, 2),
                                 nn.AdaptiveAvgPool2d((4, 8)), nn.Flatten(), nn.Linear(2 * c * 32, embed_dim))
        self.embed_dim = embed_dim

    def forward(self, sdf: torch.Tensor) -> torch.Tensor:
        return self.net(sdf_input(sdf, self.scale))


class LocalSDF:
    """The SDF of one depth frame on its grid, with a read-out: what `PlannerPolicy.sdf()` returns.

    values: (rows, cols) float32 metres on `grid` (agent frame of the pose the frame was taken at), kept on the CPU.
    `clearance(xy)` reads it at agent-frame points (..., 2) -> (...) metres (bilinear, border outside),
    e.g. for choosing the safest of N sampled trajectories (the one with the largest minimum clearance).
    """

    def __init__(self, values, grid: BEVGrid):
        v = torch.as_tensor(np.asarray(values) if not torch.is_tensor(values) else values).float().cpu()
        if tuple(v.shape) != grid.shape:
            raise ValueError(f"values must be {grid.shape} for this grid, got {tuple(v.shape)}")
        self.values, self.grid = v, grid

    @classmethod
    def from_depth(cls, depth, grid: BEVGrid | None = None, camera=None) -> "LocalSDF":
        """The SDF of a depth image (H, W) metres from the simulator's camera (`bev.occupancy`)."""
        from .bev import occupancy

        grid = grid or BEVGrid()
        return cls(signed_distance(occupancy(depth, grid, camera), grid)[0], grid)

    def clearance(self, xy) -> np.ndarray:
        """Distance (m) to the nearest obstacle seen at agent-frame points xy (..., 2); float64 array (...)."""
        p = torch.as_tensor(np.asarray(xy, np.float32))
        flat = p.reshape(1, -1, 2)
        return read_sdf(self.values[None], flat, self.grid).reshape(p.shape[:-1]).double().numpy()
