"""One training stage, the loop every trainer of the kit runs: the planner stage, the joint stage, the refiner alone.

A `Stage` names what differs between them; `run_stage` does what they share. One step:

    module.train()
    parts = loss()                        {"loss": scalar tensor to minimise, other parts (logged)}
    optimizer.zero_grad(set_to_none=True); parts["loss"].backward()
    clip_grad_norm_(module.parameters(), clip)
    optimizer.step(); scheduler.step(); step += 1
    ema.update(source, step + offset)     for each (ema, source, offset) in emas

then every `log_every` steps (and at the last) `on_log(step, records, lr)` with the per-step records
since the last call (`record` says which parts, under which names, as floats) and the scheduler's
(first group's) learning rate, and every `save_every` steps (and at the last) `on_save(step)`.
The loss function draws its own batch and noise from the stage's generator, so a stage resumed from a
checkpoint (its step, weights, optimiser, scheduler and generator restored) continues bit for bit on one
machine (the same CPU, torch build and thread count; another CPU may round fp32 sums otherwise).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch


class EMA:
    """w_ema <- d w_ema + (1 - d) w after each step (frozen weights and buffers copied)."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay, self.model = decay, copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int):
        d = min(self.decay, (1 + step) / (10 + step))   # warm-up: early steps follow the weights closely
        for e, p in zip(self.model.parameters(), model.parameters()):
            if p.requires_grad:
                e.mul_(d).add_(p.detach(), alpha=1 - d)
            else:                           # a frozen part (`models.roomguess`): copied, not rounded by the mean
                e.copy_(p.detach())
        for e, b in zip(self.model.buffers(), model.buffers()):
            e.copy_(b)


@dataclass
class Stage:
    """What one stage trains and how (module docstring).

    module: what is trained (put in train mode each step; its parameters are clipped).
    loss: () -> {"loss": tensor, ...}, one step's batch and losses (the forward pass, DDP-wrapped or not).
    steps: the stage's total steps; step: those done (a resumed stage starts there).
    emas: (EMA, source module, step offset) updated after each step with step + offset.
    record: {part of loss(): name in the records given to on_log}.
    """

    name: str
    module: torch.nn.Module
    loss: Callable[[], dict]
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    steps: int
    step: int = 0
    clip: float = 1.0
    emas: list = field(default_factory=list)
    record: dict = field(default_factory=lambda: {"loss": "loss"})
    log_every: int = 100
    on_log: Callable[[int, list, float], None] | None = None
    save_every: int | None = None
    on_save: Callable[[int], None] | None = None


def run_stage(stage: Stage, progress: bool = False) -> int:
    """Run `stage` from its step to its steps (module docstring); returns the step reached.

    progress: a tqdm bar (the mean of the last 20 steps' records beside it).
    """
    from tqdm import tqdm

    params = list(stage.module.parameters())
    bar = tqdm(total=stage.steps, initial=stage.step, desc=stage.name, unit="step", disable=not progress)
    records = []
    while stage.step < stage.steps:
        stage.module.train()
        parts = stage.loss()
        stage.optimizer.zero_grad(set_to_none=True)
        parts["loss"].backward()
        torch.nn.utils.clip_grad_norm_(params, stage.clip)
        stage.optimizer.step()
        stage.scheduler.step()
        stage.step += 1
        for ema, source, offset in stage.emas:
            ema.update(source, stage.step + offset)
        records.append({name: parts[k].item() for k, name in stage.record.items()})
        bar.update(1)
        bar.set_postfix({k: f"{np.mean([r[k] for r in records[-20:]]):.3f}" for k in records[-1]})
        last = stage.step == stage.steps
        if stage.on_log is not None and (stage.step % stage.log_every == 0 or last):
            stage.on_log(stage.step, records, stage.scheduler.get_last_lr()[0])
            records = []
        if stage.on_save is not None and (stage.step % (stage.save_every or stage.log_every) == 0 or last):
            stage.on_save(stage.step)
    bar.close()
    return stage.step
