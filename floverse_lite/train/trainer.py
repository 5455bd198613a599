"""The planner's training loop (paper §5.3): AdamW, cosine learning rate, gradient clipping, EMA, resume, DDP.

`python -m floverse_lite train --data DIR --out RUN` calls `train(...)`:

- samples from the dataset's train-split scenes (`train.samples`); every 10th of them is
  held out for the held-out loss and cosine similarity (eval-split scenes are never read);
  `recovery=True` adds the recovery samples of `data.recovery` to the training (not the held-out) samples;
- per sample one goal modality is drawn among those its episode has and the config trains
  (`models.goals.draw_modality`); object and image samples get the route sub-goal in half
  of the draws ("goal position given" or not);
- AdamW (lr 1e-4 as in the paper unless told), CosineAnnealingLR over `steps`, gradient
  norm clipped to `clip`, an exponential moving average of the weights (`ema_decay`), which
  is what inference and the held-out metrics use;
- every `eval_every` steps a row of `RUN/log.csv`: step, the mean training loss since the last
  row, the held-out loss (fixed noise and steps) and the held-out cosine similarity between one
  sampled and the expert trajectory (flattened 16 x 2 positions), lr and seconds;
- `RUN/checkpoint.pt` (config, weights, EMA, optimiser, scheduler, step, RNG) every
  `eval_every` steps and at the end; rerunning the same command resumes from it, a checkpoint
  of another configuration is refused (`models.checkpoint.CheckpointError`);
- under `torchrun --nproc_per_node N` (gloo on CPU), each process takes batch_size / N samples
  per step and DDP averages the gradients; rank 0 writes the log and the checkpoint.
"""
from __future__ import annotations

import csv
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from ..fileio import atomic_write
from ..models.checkpoint import check_config, load_checkpoint, save_checkpoint
from ..models.goals import draw_modality
from ..models.planner import PlannerConfig, ThreeDiffPlanner
from .samples import PlannerSamples, held_out_scenes, train_scenes

LOG_COLUMNS = ("step", "loss", "heldout_loss", "heldout_cosine", "lr", "seconds")


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 2000
    batch_size: int = 64
    lr: float = 1e-4
    weight_decay: float = 1e-4
    clip: float = 1.0
    ema_decay: float = 0.995
    eval_every: int = 100
    heldout_samples: int = 128
    max_episodes: int | None = None
    seed: int = 0
    threads: int | None = None
    recovery: bool = False          # add the dataset's recovery samples (`data.recovery`) to the training samples


class EMA:
    """w_ema <- d w_ema + (1 - d) w after each step (buffers copied)."""

    def __init__(self, model: torch.nn.Module, decay: float):
        import copy

        self.decay, self.model = decay, copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int):
        d = min(self.decay, (1 + step) / (10 + step))   # warm-up: early steps follow the weights closely
        for e, p in zip(self.model.parameters(), model.parameters()):
            e.mul_(d).add_(p.detach(), alpha=1 - d)
        for e, b in zip(self.model.buffers(), model.buffers()):
            e.copy_(b)


def _dist():
    """(rank, world) under torchrun, else (0, 1); initialises gloo when needed."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1:
        import torch.distributed as dist

        if not dist.is_initialized():
            dist.init_process_group("gloo")
        return dist.get_rank(), world
    return 0, 1


def draw_conditions(samples: PlannerSamples, idx: np.ndarray, modalities, g: torch.Generator):
    """(goal_mask (B, 3), route_given (B,)) for the samples `idx`: one modality each; route always for point
    goals, with probability 1/2 for object and image goals."""
    gm = draw_modality(torch.from_numpy(samples.available[idx]), modalities, g)
    route = (gm[:, 0] > 0) | (torch.rand(len(idx), generator=g) < 0.5)
    return gm, route


@torch.no_grad()
def heldout_metrics(model: ThreeDiffPlanner, held: PlannerSamples, n: int, modalities, seed: int = 123):
    """(loss, cosine) on the first n held-out samples with fixed noise, steps and modalities."""
    g = torch.Generator().manual_seed(seed)
    idx = np.linspace(0, len(held) - 1, min(n, len(held))).astype(np.int64)
    gm, route = draw_conditions(held, idx, modalities, g)
    keep = gm.sum(1) > 0
    idx, gm, route = idx[keep.numpy()], gm[keep], route[keep]
    b = held.batch(idx, gm, route)
    model.eval()
    loss = float(model.loss(b, g))
    cond = model.condition_from_batch(b)
    x = model.diffusion.sample(model.unet, cond, len(idx), g)
    from ..models.diffusion import unnormalize_actions

    pred = unnormalize_actions(x, model.config.step_scale).reshape(len(idx), -1)
    cos = torch.nn.functional.cosine_similarity(pred, b["target"].reshape(len(idx), -1), dim=1).mean()
    return loss, float(cos)


def _write_log(path: Path, rows: list[dict]):
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=LOG_COLUMNS)
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, buf.getvalue().encode())


def read_log(path) -> list[dict]:
    """The rows of a RUN/log.csv as dicts of floats."""
    with open(path) as f:
        return [{k: float(v) if v not in ("", None) else math.nan for k, v in r.items()} for r in csv.DictReader(f)]


def train(data, out, config: PlannerConfig, tc: TrainConfig, progress: bool = True) -> dict:
    """Train (or resume) a planner; returns {"step", "checkpoint", "log", "seconds"}. See the module docstring."""
    from tqdm import tqdm

    rank, world = _dist()
    if tc.threads:
        torch.set_num_threads(tc.threads)
    if tc.batch_size % world:
        raise ValueError(f"batch size {tc.batch_size} must be divisible by the {world} processes")
    out = Path(out)
    ckpt_path, log_path = out / "checkpoint.pt", out / "log.csv"
    state = None
    if ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        check_config(ckpt_path, state["config"], config.to_dict())
    scenes = train_scenes(data)
    held_names = held_out_scenes(scenes)
    fit_names = [s for s in scenes if s not in held_names]
    t0 = time.time()
    fit = PlannerSamples(data, fit_names, config, tc.max_episodes, progress=progress and rank == 0,
                         recovery=tc.recovery)
    held = PlannerSamples(data, held_names, config, tc.max_episodes) if held_names else None
    prep_s = time.time() - t0

    torch.manual_seed(tc.seed)
    model = ThreeDiffPlanner(config)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=tc.steps)
    ema = EMA(model, tc.ema_decay)
    step, rows, elapsed = 0, [], 0.0
    g = torch.Generator().manual_seed(tc.seed * 1000 + rank)
    if state is not None:
        model.load_state_dict(state["model"])
        ema.model.load_state_dict(state["ema"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        step, elapsed = int(state["step"]), float(state.get("seconds", 0.0))
        g.set_state(state["rng"][rank] if rank < len(state["rng"]) else state["rng"][0])
        rows = read_log(log_path) if log_path.exists() else []
        rows = [r for r in rows if r["step"] <= step]
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, find_unused_parameters=True)
    per_rank = tc.batch_size // world
    out.mkdir(parents=True, exist_ok=True)

    def save():
        if world > 1:
            import torch.distributed as dist

            rngs = [None] * world
            dist.all_gather_object(rngs, g.get_state())
        else:
            rngs = [g.get_state()]
        if rank == 0:
            save_checkpoint(ckpt_path, {"config": config.to_dict(), "train": asdict(tc), "step": step,
                                        "model": model.state_dict(), "ema": ema.model.state_dict(),
                                        "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                                        "rng": rngs, "seconds": elapsed})
            _write_log(log_path, rows)

    bar = tqdm(total=tc.steps, initial=step, desc="train", unit="step", disable=not progress or rank != 0)
    losses, t_last = [], time.time()
    while step < tc.steps:
        model.train()
        idx = torch.randint(0, len(fit), (per_rank,), generator=g).numpy()
        gm, route = draw_conditions(fit, idx, config.modalities, g)
        keep = (gm.sum(1) > 0).numpy()
        if not keep.all():   # samples whose episode has none of the trained modalities
            idx, gm, route = idx[keep], gm[keep], route[keep]
        loss = net.loss(fit.batch(idx, gm, route), g) if world == 1 else _ddp_loss(net, fit.batch(idx, gm, route), g)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), tc.clip)
        opt.step()
        sched.step()
        step += 1
        ema.update(model, step)
        losses.append(loss.item())
        bar.update(1)
        bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
        if step % tc.eval_every == 0 or step == tc.steps:
            now = time.time()
            elapsed += now - t_last
            t_last = now
            hl, hc = heldout_metrics(ema.model, held, tc.heldout_samples, config.modalities) if held else (math.nan,) * 2
            mean = float(np.mean(losses)) if losses else math.nan
            if world > 1:
                import torch.distributed as dist

                m = torch.tensor([mean])
                dist.all_reduce(m)
                mean = float(m) / world
            rows.append({"step": step, "loss": mean, "heldout_loss": hl, "heldout_cosine": hc,
                         "lr": sched.get_last_lr()[0], "seconds": round(elapsed, 1)})
            losses = []
            save()
            t_last = time.time()
    bar.close()
    if world > 1:
        import torch.distributed as dist

        dist.barrier()
    return {"step": step, "checkpoint": ckpt_path, "log": log_path, "seconds": elapsed, "prepare_seconds": prep_s,
            "train_samples": len(fit), "recovery_samples": fit.n_recovery, "heldout_samples": len(held) if held else 0,
            "rank": rank}


def _ddp_loss(net, batch, g):
    """The loss through the DDP wrapper's forward (so that its gradient hooks run)."""
    return net(batch, g)
