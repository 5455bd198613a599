"""The joint stage of §5.3: planner and refiner trained together on the same batch.

"we first train the first diffusion model until convergence, and then integrate the
second diffusion model, training both jointly" (§5.3). `train.trainer.train` runs the
planner alone for `steps`, then, with `refiner_steps > 0`, this stage. One step on a
planner batch b (keys in `models.planner`; B samples, T = 16 waypoints):

    c       = planner.condition_from_batch(b)                    (B, cond_dim)
    L_plan  = planner.loss(b, generator, cond=c)                 the epsilon MSE of §5.1
    coarse  = planner.sample_actions(c.detach(), n=B, generator) (B, T, 2) agent frame, m; one per row, no grad
    sdf     = refiner.sdf_from_depth(b["depth"][:, -1])          (B, rows, cols) m, each sample's current frame
    L_ref   = refiner.loss(b["target"], coarse, sdf, generator)  L2 of §5.2: noise MSE + alpha * collision
    total   = L_plan + L_ref["loss"]

The coarse input is the planner's own trajectory for that sample (its current
weights, 10 reverse steps), so the refiner learns to correct the mistakes this
planner makes, not stand-in ones (`train.refiner.perturb_towards_obstacles`).

`standin` (default 0, the paper) replaces that share of the rows' coarse inputs by the
stand-in of `train.refiner.perturb_towards_obstacles` (the expert turned towards the nearest
obstacle of the row's own map). Why a kit option: on training states the planner's own plans
are close to the expert's and keep clear of what the depth shows, so with the paper's input
alone the refiner mostly learns to copy its input, while in closed loop it meets plans that
walk into furniture; the stand-in rows show it those.

The refiner's gradient does not reach the planner: `coarse` is sampled under no_grad
from the detached condition. Back-propagating through the sampling chain would cost
ten U-Net backward passes per step and would let the refiner's loss pull the planner
towards plans that are easy to refine rather than towards the expert; the planner's
gradient comes from its own loss only, as in the planner stage (tested in
tests/test_train_joint.py).

The depth frames of a batch are the planner's, resized to its image size (48 x 48
pixels in the lite config, INTER_AREA by `train.samples`), not the simulator's full
resolution: `models.bev.camera_rays` builds the rays of the same field of view at
that resolution, so the BEV occupancy and SDF are of the same camera, with fewer
rays (a thin obstacle can fall between them; at inference the policy uses the full frame).
"""
from __future__ import annotations

import torch
from torch import nn

from ..models.planner import ThreeDiffPlanner
from ..models.refiner import TrajectoryRefiner
from .refiner import perturb_towards_obstacles


class JointModel(nn.Module):
    """Planner + refiner; forward(batch, generator) -> the joint loss and its parts (module docstring)."""

    def __init__(self, planner: ThreeDiffPlanner, refiner: TrajectoryRefiner, standin: float = 0.0):
        super().__init__()
        if not 0.0 <= standin <= 1.0:
            raise ValueError(f"standin (share of stand-in coarse plans) must lie in [0, 1], got {standin}")
        self.standin = float(standin)
        if planner.config.horizon != refiner.config.horizon:
            raise ValueError(f"planner horizon {planner.config.horizon} and refiner horizon "
                             f"{refiner.config.horizon} differ")
        self.planner, self.refiner = planner, refiner

    def forward(self, b: dict, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """{"loss": planner + refiner, "planner": epsilon MSE, "refiner": L2, "noise", "collision"} (scalars;
        "noise" and "collision" are the refiner's two terms, detached)."""
        cond = self.planner.condition_from_batch(b)                                   # (B, cond_dim)
        planner_loss = self.planner.loss(b, generator, cond=cond)
        B = cond.shape[0]
        coarse = self.planner.sample_actions(cond.detach(), B, generator)            # (B, T, 2) m, no grad
        with torch.no_grad():
            sdf = self.refiner.sdf_from_depth(b["depth"][:, -1])                     # (B, rows, cols) m
            if self.standin > 0:
                # drawn on the CPU with the run's CPU generator, then moved (the same draws on every device)
                swap = (torch.rand(B, generator=generator) < self.standin).to(coarse.device)   # (B,) rows replaced
                stand = perturb_towards_obstacles(b["target"].cpu(), sdf.cpu(), self.refiner,
                                                  generator).to(coarse.device)
                coarse = torch.where(swap[:, None, None], stand, coarse)
        r = self.refiner.loss(b["target"], coarse, sdf, generator)
        return {"loss": planner_loss + r["loss"], "planner": planner_loss, "refiner": r["loss"],
                "noise": r["noise"], "collision": r["collision"]}
