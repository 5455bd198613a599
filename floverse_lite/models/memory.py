"""The episode's depth memory: every obstacle depth has shown so far, as a local map around the agent.

The paper's refiner (§5.2) reads one BEV map built from the current depth frame. At 90 degrees of
horizontal view that map is blind beside and behind the agent, so a door jamb the agent is passing,
seen a few frames earlier, reads as free space just when the agent turns into it. The kit's own
variant of the refiner (`RefinerConfig(sdf_source="memory")`) reads the same kind of map built from
this memory instead: the obstacles of every frame of the episode, placed in the world at the pose the
agent believed when it saw them, and drawn back into the agent frame of the current pose.

`DepthMemory` keeps obstacle points (`Camera.obstacle_points`: depth points in the agent's body band,
closer than the far plane and `max_range`, the rule the seen check's grid uses) on world cells of `cell`
metres, one entry per cell, and draws them onto any `BEVGrid` (`occupancy`, 1 free or unseen, 0 obstacle, as `bev.occupancy`). It holds
what the agent itself knows (its camera, its believed poses), nothing of the scene.

Frames: `add` takes a depth image (H, W) metres and the world pose [x, y, yaw] it was taken at;
`points` are world (x, y) metres; `occupancy` is on the grid in the agent frame of the given pose.
"""
from __future__ import annotations

import numpy as np
import torch

from ..geometry.camera import as_camera
from ..geometry.frames import to_agent_frame, to_world_frame
from .bev import BEVGrid

MEMORY_CELL = 0.05     # m, the world cells obstacle points are kept on (the planning grid's)


class DepthMemory:
    """Obstacle cells depth has shown in one episode (module docstring)."""

    def __init__(self, camera=None, cell: float = MEMORY_CELL, max_range: float = 5.0):
        if not cell > 0 or not max_range > 0:
            raise ValueError(f"cell and max_range must be positive metres, got {cell} and {max_range}")
        self.camera, self.cell, self.max_range = as_camera(camera), float(cell), float(max_range)
        self.cells = np.zeros((0, 2), np.int64)            # (K, 2) world cells: floor(x / cell), floor(y / cell)

    def __len__(self) -> int:
        return len(self.cells)

    def add(self, depth, pose) -> int:
        """Add the obstacles of one depth frame (H, W) metres seen at world `pose` (3,); returns the cells added."""
        d = np.asarray(depth, np.float32)
        d = d[..., 0] if d.ndim == 3 else d
        if d.ndim != 2:
            raise ValueError(f"depth must be (H, W) metres, got shape {d.shape}")
        local = self.camera.obstacle_points(d, self.max_range)                 # (M, 2) agent frame, metres
        if not len(local):
            return 0
        xy = to_world_frame(local, np.asarray(pose, float).reshape(3))
        new = np.unique(np.floor(xy / self.cell).astype(np.int64), axis=0)
        before = len(self.cells)
        self.cells = np.unique(np.concatenate([self.cells, new]), axis=0)
        return len(self.cells) - before

    @property
    def points(self) -> np.ndarray:
        """(K, 2) world (x, y) metres of the remembered obstacle cells' centres."""
        return (self.cells + 0.5) * self.cell

    def occupancy(self, pose, grid: BEVGrid) -> torch.Tensor:
        """(1, rows, cols) float32 on `grid` in the agent frame of world `pose` (3,): 0 where a remembered
        obstacle lies, 1 elsewhere (free or never seen, as the paper's binary map)."""
        occ = np.ones(grid.shape, np.float32)
        if len(self.cells):
            row, col = grid.cell_of(to_agent_frame(self.points, np.asarray(pose, float).reshape(3)))
            on = (row >= 0) & (row < grid.rows) & (col >= 0) & (col < grid.cols)
            occ[row[on], col[on]] = 0.0
        return torch.from_numpy(occ)[None]
