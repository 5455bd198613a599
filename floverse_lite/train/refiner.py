"""Training the depth-based refiner (paper §5.2 loss, §5.3 schedule) and measuring what it does.

§5.3 trains the planner alone first, then planner and refiner jointly. The
refiner learns P(expert | coarse, f_SDF) with the loss L2 of
`floverse_lite.models.refiner` (noise MSE + 0.1 * collision term). What the
coarse input is decides what it learns:

- `coarse="planner"` (the joint stage, driven by the planner's training loop):
  the planner's trajectory for the same sample.
- `coarse="perturbed"` (`perturb_towards_obstacles`, used by `train_refiner`
  here and when no planner is given): the expert trajectory rotated about the
  agent, with probability `p_towards` by the angle in [-max_deg, max_deg]
  that brings it closest to an obstacle of the local map (a coarse plan that
  would hit furniture), otherwise by a small random angle, plus smooth noise.
  Rotation keeps the expert's step lengths. This is NOT the paper's input; it
  stands in for a planner's mistakes so the refiner can be trained and tested
  without one, and says so wherever it is used.

Samples (`refiner_arrays`) are one per dataset sample: the current depth frame
(the last of the history), its SDF, and the expert's 16 future positions
p_{t+1} .. p_{t+16} in the agent frame (waypoint 0 the first future position,
as the policy returns them).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch

from ..data.dataset import FloVerseDataset
from ..models.checkpoint import load_refiner, save_refiner
from ..models.refiner import RefinerConfig, TrajectoryRefiner
from ..models.sdf import read_sdf
from .stage import Stage, run_stage


def refiner_arrays(dataset: FloVerseDataset, refiner: TrajectoryRefiner, batch: int = 64) -> dict:
    """Per sample of a dataset: SDF (N, rows, cols) m, future positions (N, T, 2) m, their mask (N, T) bool.

    The dataset must have horizon T + 1 (its target[0] is the agent's own position, dropped here).
    """
    T = refiner.config.horizon
    if dataset.horizon != T + 1:
        raise ValueError(f"the dataset needs horizon={T + 1} (target[0] is the agent itself), got {dataset.horizon}")
    sdfs, targets, masks = [], [], []
    for start in range(0, len(dataset), batch):
        items = [dataset[i] for i in range(start, min(start + batch, len(dataset)))]
        depth = torch.stack([it["depth"][-1] for it in items])                   # (b, 1, H, W) the frame at t
        sdfs.append(refiner.sdf_from_depth(depth))
        targets.append(torch.stack([it["target"][1:] for it in items]))          # (b, T, 2)
        masks.append(torch.stack([it["target_mask"][1:] for it in items]))
    return {"sdf": torch.cat(sdfs), "target": torch.cat(targets), "mask": torch.cat(masks)}


def _rotate(xy: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate (B, ..., 2) points about the origin by (B,) angles (radians, counter-clockwise)."""
    c, s = torch.cos(angle), torch.sin(angle)
    shape = (-1,) + (1,) * (xy.dim() - 2)
    c, s = c.view(shape), s.view(shape)
    return torch.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], dim=-1)


def perturb_towards_obstacles(target: torch.Tensor, sdf: torch.Tensor, refiner: TrajectoryRefiner,
                              generator: torch.Generator, p_towards: float = 0.6, max_deg: float = 30.0,
                              random_deg: float = 8.0, noise_m: float = 0.02) -> torch.Tensor:
    """Coarse stand-ins (B, T, 2) m for expert trajectories target (B, T, 2) on maps sdf (B, rows, cols).

    See the module docstring. Deterministic given `generator`.
    """
    B, T, _ = target.shape
    cands = torch.linspace(-math.radians(max_deg), math.radians(max_deg), 13)            # (K,)
    rot = torch.stack([_rotate(target, torch.full((B,), float(a))) for a in cands], 1)  # (B, K, T, 2)
    clear = read_sdf(sdf, rot, refiner.grid).amin(-1)                                   # (B, K) min over waypoints
    worst = cands[clear.argmin(1)]                                                      # (B,) most dangerous
    near = clear.amin(1) < 0.3                                                          # an obstacle can be hit
    towards = (torch.rand(B, generator=generator) < p_towards) & near
    small = torch.randn(B, generator=generator) * math.radians(random_deg)
    angle = torch.where(towards, worst, small)
    out = _rotate(target, angle)
    # smooth noise: a random walk of small steps, so the coarse plan is not an exact copy
    out = out + torch.cumsum(torch.randn(B, T, 2, generator=generator) * (noise_m / math.sqrt(T)), dim=1)
    return out


def refiner_logger(log: list, steps: int, progress=print):
    """The `Stage.on_log` of a refiner's training: appends {step, noise, collision, lr, seconds} (the means over the
    logged steps; seconds since this call) to `log` and prints a line."""
    t0 = time.perf_counter()

    def on_log(at, records, lr):
        entry = {"step": at, "noise": sum(r["noise"] for r in records) / len(records),
                 "collision": sum(r["collision"] for r in records) / len(records), "lr": lr,
                 "seconds": time.perf_counter() - t0}
        log.append(entry)
        progress(f"step {at}/{steps}  noise {entry['noise']:.4f}  collision {entry['collision']:.4f}  "
                 f"({entry['seconds']:.0f} s)")

    return on_log


def export_refiner(src, dst) -> Path:
    """Write the weights, config, step and log of checkpoint `src` to `dst`, without the optimiser (to ship)."""
    refiner, ckpt = load_refiner(src)
    return save_refiner(dst, refiner, None, None, ckpt["step"], ckpt["log"])


def train_refiner(root, out, steps: int = 600, batch_size: int = 64, lr: float = 1e-3, seed: int = 0,
                  config: RefinerConfig | None = None, save_every: int = 250, log_every: int = 50,
                  progress=print) -> Path:
    """Train the refiner alone on perturbed expert trajectories (module docstring); resumes from `out`.

    root: a collected dataset (its train split). out: the checkpoint path (.pt); when it exists,
    training continues from its step with its optimiser and schedule (AdamW and cosine annealing over
    `steps` as §5.3; lr 1e-3 rather than the paper's 1e-4, for a run of a few hundred steps on a CPU).
    Logs the noise MSE and the collision term side by side.
    """
    out = Path(out)
    gen = torch.Generator().manual_seed(seed)
    refiner = TrajectoryRefiner(config)
    opt = torch.optim.AdamW(refiner.parameters(), lr=lr, weight_decay=1e-6)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
    step, log = 0, []
    if out.is_file():
        r, ckpt = load_refiner(out)
        if ckpt["optimizer"] is None:
            raise ValueError(f"{out} holds weights only (an export); training cannot resume from it")
        if RefinerConfig.from_dict(ckpt["config"]) != refiner.config:
            raise ValueError(f"{out} was trained with another refiner config; remove it or pass the same config")
        refiner.load_state_dict(ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        step, log = ckpt["step"], list(ckpt["log"])
        gen.manual_seed(seed + step)   # a resumed run draws fresh batches, deterministically
        progress(f"resuming {out} at step {step}")
    data = refiner_arrays(FloVerseDataset(root, split="train", horizon=refiner.config.horizon + 1), refiner)
    N = len(data["target"])

    def loss():
        idx = torch.randint(0, N, (batch_size,), generator=gen)
        target, sdf = data["target"][idx], data["sdf"][idx]
        return refiner.loss(target, perturb_towards_obstacles(target, sdf, refiner, gen), sdf, generator=gen)

    on_log = refiner_logger(log, steps, progress)
    run_stage(Stage("refiner", refiner, loss, opt, sched, steps, step, clip=1.0,
                    record={"noise": "noise", "collision": "collision"}, log_every=log_every, on_log=on_log,
                    save_every=save_every, on_save=lambda at: save_refiner(out, refiner, opt, sched, at, log)))
    return out


@torch.no_grad()
def clearance_report(refiner: TrajectoryRefiner, sdf: torch.Tensor, coarse: torch.Tensor,
                     generator: torch.Generator, radius: float = 0.18) -> dict:
    """Compare coarse (B, T, 2) and refined trajectories on their maps sdf (B, rows, cols).

    Returns per-trajectory minimum SDF clearance (m) before and after, the refined trajectories,
    and the fraction of trajectories whose minimum clearance is under `radius` (the agent's body).
    """
    refined = refiner.refine(coarse, sdf, generator)
    before = read_sdf(sdf, coarse, refiner.grid).amin(-1)
    after = read_sdf(sdf, refined, refiner.grid).amin(-1)
    return {"refined": refined, "min_clear_before": before, "min_clear_after": after,
            "hit_before": float((before < radius).float().mean()), "hit_after": float((after < radius).float().mean())}
