"""A few-step planner distilled from a trained one: the teacher's DDIM map from noise to trajectory, in K' steps.

The planner's U-Net is trained for K = 10 denoising steps; sampled in fewer by DDIM alone it loses success
(docs/measured.md §14). Distillation (after progressive distillation, Salimans & Ho 2022, with the student's
steps matched to the teacher's ones they skip) trains a copy of the teacher's U-Net, the student, so that its
K' DDIM steps land where the teacher's K DDIM steps land from the same initial noise, for the conditions
the teacher meets in closed loop (`evaluation.conditions`). The condition encoders are the teacher's, frozen:
the conditions are recorded once and only the U-Net trains.

For a condition c and initial noise x_T (T = K - 1, the noisiest step), the teacher's deterministic DDIM run
(eta 0, every trained step) passes through x_t at every step; the student's K' steps start at the same t_0 = T
and stop at t_1 > t_2 > ... (K / K' teacher steps apart, so K' must divide K). With `step(x, t)` the student's
DDIM update at t (`diffusion.reverse_step`, the clean estimate clipped to [-1, 1]):

    L = sum_i || step(x^teacher_{t_i}, t_i) - x^teacher_{t_(i+1)} ||^2      each student step, from the teacher's state
      +       || step(... step(x_T, t_0) ..., t_(K'-1)) - x^teacher_0 ||^2   the student's own chain, end to end

(mean squared error over the (T, 2) normalised actions). The first term is progressive distillation's; the
second trains the chain the student will run at test time, where its own step errors compound.

    teacher_targets(unet, diffusion, cond, noise, K')   the teacher's states at the student's steps, (K'+1, B, T, 2)
    distill(teacher, conditions, out, config)           the student checkpoint (a planner checkpoint with
                                                        `PlannerConfig.distilled_steps` = K'), log.csv
"""
from __future__ import annotations

import copy
import csv
import io
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from .. import validate
from ..fileio import atomic_write
from ..models.checkpoint import load, planner_from_state, save
from ..models.diffusion import reverse_step
from .stage import Stage, run_stage

LOG_COLUMNS = ("step", "loss", "step_loss", "chain_loss", "held_rmse", "lr", "seconds")


@dataclass(frozen=True)
class DistillConfig:
    """denoise_steps: K', the student's DDIM steps (a divisor of the teacher's trained steps, below them).
    noises: initial noises drawn per recorded condition (the targets are computed once for each pair).
    steps, batch_size, lr: AdamW steps, (condition, noise) rows per step, peak learning rate (cosine decay).
    held_out: the fraction of conditions kept out of training to measure the student (`held_rmse`, the RMS
    distance in metres between the student's and the teacher's trajectories from the same noise).
    """

    denoise_steps: int = 2
    noises: int = 16
    steps: int = 4000
    batch_size: int = 128
    lr: float = 3e-4
    weight_decay: float = 0.0
    held_out: float = 0.1
    log_every: int = 100
    seed: int = 0

    def __post_init__(self):
        for name in ("denoise_steps", "noises", "steps", "batch_size", "log_every"):
            validate.positive_int(name, getattr(self, name))
        validate.finite("lr", self.lr, above=0.0)
        validate.finite("weight_decay", self.weight_decay, minimum=0.0)
        validate.finite("held_out", self.held_out, minimum=0.0, maximum=0.5)
        validate.seed("seed", self.seed)


def check_student_steps(k: int, trained: int) -> None:
    """ValueError unless 1 <= k < trained and k divides trained (so each student step skips whole teacher steps)."""
    if not (1 <= k < trained) or trained % k:
        ok = [d for d in range(1, trained) if trained % d == 0]
        raise ValueError(f"a student of a planner trained for {trained} steps samples in one of {ok} DDIM steps "
                         f"(a divisor of {trained}, below it), not {k}")


@torch.no_grad()
def teacher_targets(unet, diffusion, cond: torch.Tensor, noise: torch.Tensor, k: int) -> torch.Tensor:
    """The teacher's DDIM states at the student's steps: (k + 1, B, T, 2), entry 0 the noise (B, T, 2), entry i
    the state at the student's i-th timestep, entry k the teacher's result. cond (B, C), one row per noise."""
    check_student_steps(k, diffusion.num_steps)
    ts, coefs = diffusion.plan("ddim", diffusion.num_steps)
    every = diffusion.num_steps // k
    out, x = [noise], noise
    for i, (t, coef) in enumerate(zip(ts, coefs)):
        x = reverse_step(x, unet(x, t.expand(len(x)), cond), coef, "ddim")
        if (i + 1) % every == 0:
            out.append(x)
    return torch.stack(out)


def _targets(unet, diffusion, conds: torch.Tensor, noises: int, k: int, g: torch.Generator, chunk: int = 2048):
    """(rows (R,) index into conds, targets (k + 1, R, T, 2)) for `noises` draws per condition, R = N noises."""
    rows = torch.arange(len(conds)).repeat_interleave(noises)
    shape = (diffusion.horizon, diffusion.action_dim)
    out = []
    for s in range(0, len(rows), chunk):
        r = rows[s:s + chunk]
        out.append(teacher_targets(unet, diffusion, conds[r], torch.randn((len(r), *shape), generator=g), k))
    return rows, torch.cat(out, 1)


def _student_losses(unet, diffusion, cond, target, k: int) -> dict:
    """The module docstring's two terms on a batch: cond (B, C), target (k + 1, B, T, 2)."""
    ts, coefs = diffusion.plan("ddim", k)
    step_loss, x = 0.0, target[0]
    for i, (t, coef) in enumerate(zip(ts, coefs)):
        tt = t.expand(len(cond))
        y = reverse_step(target[i], unet(target[i], tt, cond), coef, "ddim")
        step_loss = step_loss + torch.nn.functional.mse_loss(y, target[i + 1])
        x = y if i == 0 else reverse_step(x, unet(x, tt, cond), coef, "ddim")   # the chain starts at target[0]
    chain = torch.nn.functional.mse_loss(x, target[-1])
    return {"loss": step_loss / k + chain, "step_loss": step_loss / k, "chain_loss": chain}


@torch.no_grad()
def held_rmse(unet, diffusion, cond, target, k: int, step_scale: float) -> float:
    """RMS distance (m) between the student's k-step trajectories and the teacher's (target[-1]), over waypoints."""
    from ..models.diffusion import unnormalize_actions

    ts, coefs = diffusion.plan("ddim", k)
    x = target[0]
    for t, coef in zip(ts, coefs):
        x = reverse_step(x, unet(x, t.expand(len(cond)), cond), coef, "ddim")
    d = unnormalize_actions(x, step_scale) - unnormalize_actions(target[-1], step_scale)
    return float(d.norm(dim=-1).pow(2).mean().sqrt())


def _write_log(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=LOG_COLUMNS)
    w.writeheader()
    w.writerows([{c: r.get(c, "") for c in LOG_COLUMNS} for r in rows])
    atomic_write(path, buf.getvalue().encode())


def distill(teacher, conditions: np.ndarray, out, config: DistillConfig = DistillConfig(),
            progress: bool = True) -> dict:
    """Distil the planner checkpoint `teacher` into a `config.denoise_steps`-step student; see the module docstring.

    conditions: (N, cond_dim) float32, the teacher's closed-loop conditions (`evaluation.conditions`).
    Writes out/checkpoint.pt (the teacher's checkpoint with the student's U-Net weights as its "ema", fp32, and
    `distilled_steps` in its config; `models.checkpoint.strip` ships it) and out/log.csv (every `log_every`
    steps: the losses, the held-out RMS in metres, the learning rate). Returns {"checkpoint", "log", "held_rmse"
    (teacher's DDIM against itself is 0; the student's last), "seconds"}.
    """
    c = config
    t0 = time.perf_counter()
    state = load(teacher)
    model = planner_from_state(state, str(teacher))
    if state.get("refiner") is not None:
        raise ValueError(f"{teacher} holds a refiner: distil a planner without one (the refiner samples too)")
    if model.config.distilled_steps:
        raise ValueError(f"{teacher} is already a {model.config.distilled_steps}-step student")
    diffusion, k = model.diffusion, c.denoise_steps
    check_student_steps(k, diffusion.num_steps)
    conds = torch.as_tensor(np.asarray(conditions, np.float32))
    if conds.dim() != 2 or conds.shape[1] != model.config.cond_dim or len(conds) < 2:
        raise ValueError(f"conditions must be (N >= 2, {model.config.cond_dim}), got {tuple(conds.shape)}")
    g = torch.Generator().manual_seed(c.seed)
    order = torch.randperm(len(conds), generator=g)
    n_held = int(round(c.held_out * len(conds)))
    held, train = conds[order[:n_held]], conds[order[n_held:]]
    teacher_unet = model.unet.eval()
    for p in teacher_unet.parameters():
        p.requires_grad_(False)
    rows, targets = _targets(teacher_unet, diffusion, train, c.noises, k, g)
    held_rows, held_targets = _targets(teacher_unet, diffusion, held, 2, k, g) if n_held else (None, None)
    student = copy.deepcopy(teacher_unet)
    for p in student.parameters():
        p.requires_grad_(True)
    opt = torch.optim.AdamW(student.parameters(), lr=c.lr, weight_decay=c.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 0.5 * (1 + math.cos(math.pi * min(s, c.steps) / c.steps)))

    def loss():
        idx = torch.randint(0, len(rows), (c.batch_size,), generator=g)
        return _student_losses(student, diffusion, train[rows[idx]], targets[:, idx], k)

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log: list[dict] = []

    def on_log(at, records, lr):
        student.eval()
        rmse = (held_rmse(student, diffusion, held[held_rows], held_targets, k, model.config.step_scale)
                if n_held else math.nan)
        log.append({"step": at, **{key: float(np.mean([r[key] for r in records])) for key in records[0]},
                    "held_rmse": rmse, "lr": lr, "seconds": round(time.perf_counter() - t0, 1)})
        _write_log(out / "log.csv", log)

    if n_held:                                   # step 0: the teacher's own U-Net in K' steps
        log.append({"step": 0, "held_rmse": held_rmse(student, diffusion, held[held_rows], held_targets, k,
                                                      model.config.step_scale),
                    "lr": c.lr, "seconds": round(time.perf_counter() - t0, 1)})
    stage = Stage("distil", student, loss, opt, sched, c.steps, log_every=c.log_every, on_log=on_log,
                  record={"loss": "loss", "step_loss": "step_loss", "chain_loss": "chain_loss"})
    run_stage(stage, progress)
    student.eval()
    weights = {k_: v.float() if v.is_floating_point() else v for k_, v in state["ema"].items()}
    weights.update({f"unet.{name}": v.detach().clone() for name, v in student.state_dict().items()})
    config_dict = replace(model.config, distilled_steps=k).to_dict()
    seconds = time.perf_counter() - t0
    save(out / "checkpoint.pt", {"config": config_dict, "ema": weights, "step": int(state.get("step", 0)),
                                 "train": {**dict(state.get("train") or {}), "distill": asdict(c),
                                           "teacher": str(teacher), "conditions": int(len(conds))},
                                 "seconds": float(state.get("seconds", 0.0)) + seconds})
    return {"checkpoint": out / "checkpoint.pt", "log": out / "log.csv",
            "held_rmse": log[-1]["held_rmse"] if log else math.nan, "seconds": seconds}
