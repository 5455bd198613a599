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

The joint stage (§5.3, `train --refiner`): with `refiner_steps > 0`, after the planner's `steps`
a new refiner (`models.refiner.TrajectoryRefiner(RefinerConfig())`) and the planner are trained
together for `refiner_steps` more steps on the same batches (`train.joint.JointModel`: the
planner's loss plus the refiner's L2 on the planner's own coarse trajectories):

- one AdamW over both, the refiner at `lr`, the planner gently at `lr * joint_planner_lr`;
  a cosine schedule over `refiner_steps` (closed form, so a changed `refiner_steps` on resume
  continues on the new schedule); the same clipping; an EMA of each (the planner's continues);
- log rows keep counting `step` past `steps`; `loss` and `lr` stay the planner's (its epsilon loss
  and learning rate, so their curves read on), `refiner_noise` and `refiner_collision` are the refiner's two terms (empty in
  planner-only rows); the held-out columns are the planner's, as before;
- the checkpoint gains "refiner" (the refiner's EMA weights in `save_refiner`'s format, which
  `PlannerPolicy.load(RUN/checkpoint.pt)` picks up) and "joint" (the refiner's weights, the joint
  optimiser and schedule, the joint step). "step" stays the planner stage's step count.
  Rerunning resumes in either stage; adding `--refiner` to a finished planner-only run continues
  into the joint stage without retraining the planner.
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
from ..models.checkpoint import CheckpointError, check_config, load_checkpoint, refiner_state, save_checkpoint
from ..models.goals import draw_modality
from ..models.planner import PlannerConfig, ThreeDiffPlanner
from ..models.refiner import RefinerConfig, TrajectoryRefiner
from .joint import JointModel
from .samples import PlannerSamples, held_out_scenes, train_scenes

LOG_COLUMNS = ("step", "loss", "heldout_loss", "heldout_cosine", "lr", "seconds", "refiner_noise",
               "refiner_collision")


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
    refiner_steps: int = 0          # joint-stage steps (planner + refiner, §5.3) after `steps`; 0: planner only
    joint_planner_lr: float = 0.1   # the planner's lr in the joint stage, as a fraction of `lr` (the refiner's)
    refiner_standin: float = 0.0    # share of joint-stage rows refined from a stand-in plan (`train.joint`); 0: the paper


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
    """Write the rows: step as an integer, NaN (a value a row does not have) as an empty field, so a
    rewritten row reads the same as when first written."""
    import io

    def cell(k, v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        return int(v) if k == "step" else v

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=LOG_COLUMNS)
    w.writeheader()
    w.writerows([{k: cell(k, r.get(k)) for k in LOG_COLUMNS} for r in rows])
    atomic_write(path, buf.getvalue().encode())


def read_log(path) -> list[dict]:
    """The rows of a RUN/log.csv as dicts of floats."""
    with open(path) as f:
        return [{k: float(v) if v not in ("", None) else math.nan for k, v in r.items()} for r in csv.DictReader(f)]


def train(data, out, config: PlannerConfig, tc: TrainConfig, progress: bool = True) -> dict:
    """Train (or resume) a planner, then (refiner_steps > 0) planner and refiner jointly; returns {"step" (all
    steps, both stages), "joint_step", "checkpoint", "log", "seconds", ...}. See the module docstring."""
    from tqdm import tqdm

    rank, world = _dist()
    if tc.threads:
        torch.set_num_threads(tc.threads)
    if tc.batch_size % world:
        raise ValueError(f"batch size {tc.batch_size} must be divisible by the {world} processes")
    if tc.refiner_steps < 0:
        raise ValueError(f"refiner_steps must be >= 0, got {tc.refiner_steps}")
    out = Path(out)
    ckpt_path, log_path = out / "checkpoint.pt", out / "log.csv"
    state = None
    if ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        check_config(ckpt_path, state["config"], config.to_dict())
        if "joint" in state and tc.steps != int(state["step"]):
            raise ValueError(f"{ckpt_path} is in its joint stage after {int(state['step'])} planner steps; pass "
                             f"--steps {int(state['step'])} (not {tc.steps}) to resume it, or use another --out")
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
        done = step + (int(state["joint"]["step"]) if "joint" in state else 0)
        rows = [r for r in rows if r["step"] <= done]
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, find_unused_parameters=True)
    per_rank = tc.batch_size // world
    out.mkdir(parents=True, exist_ok=True)
    joint = None   # the joint stage's {"refiner", "ema", "optimizer", "scheduler", "step"} once it runs

    def save():
        if world > 1:
            import torch.distributed as dist

            rngs = [None] * world
            dist.all_gather_object(rngs, g.get_state())
        else:
            rngs = [g.get_state()]
        if rank == 0:
            extra = {}
            if joint is not None:
                log = [{"step": int(r["step"]), "noise": r["refiner_noise"], "collision": r["refiner_collision"]}
                       for r in rows if not math.isnan(r.get("refiner_noise", math.nan))]
                extra = {"refiner": refiner_state(joint["ema"].model, None, None, joint["step"], log),
                         "joint": {"step": joint["step"], "refiner": joint["refiner"].state_dict(),
                                   "optimizer": joint["optimizer"].state_dict(),
                                   "scheduler": joint["scheduler"].state_dict()}}
            save_checkpoint(ckpt_path, {"config": config.to_dict(), "train": asdict(tc), "step": step,
                                        "model": model.state_dict(), "ema": ema.model.state_dict(),
                                        "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                                        "rng": rngs, "seconds": elapsed, **extra})
            _write_log(log_path, rows)

    def draw_batch():
        idx = torch.randint(0, len(fit), (per_rank,), generator=g).numpy()
        gm, route = draw_conditions(fit, idx, config.modalities, g)
        keep = (gm.sum(1) > 0).numpy()
        if not keep.all():   # samples whose episode has none of the trained modalities
            idx, gm, route = idx[keep], gm[keep], route[keep]
        return fit.batch(idx, gm, route)

    def log_row(at: int, losses: list, lr: float, extra: dict):
        """Append the row of step `at` (held-out metrics of the planner's EMA, means over ranks) and save."""
        nonlocal elapsed, t_last
        now = time.time()
        elapsed += now - t_last
        hl, hc = heldout_metrics(ema.model, held, tc.heldout_samples, config.modalities) if held else (math.nan,) * 2
        means = {k: float(np.mean([x[k] for x in losses])) if losses else math.nan for k in ("loss", *extra)}
        if world > 1:
            import torch.distributed as dist

            m = torch.tensor([means[k] for k in means])
            dist.all_reduce(m)
            means = {k: float(v) / world for k, v in zip(means, m)}
        rows.append({"step": at, "loss": means["loss"], "heldout_loss": hl, "heldout_cosine": hc, "lr": lr,
                     "seconds": round(elapsed, 1), **{v: means[k] for k, v in extra.items()}})
        save()
        t_last = time.time()

    bar = tqdm(total=tc.steps, initial=step, desc="train", unit="step", disable=not progress or rank != 0)
    losses, t_last = [], time.time()
    while step < tc.steps:
        model.train()
        b = draw_batch()
        loss = net.loss(b, g) if world == 1 else _ddp_loss(net, b, g)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), tc.clip)
        opt.step()
        sched.step()
        step += 1
        ema.update(model, step)
        losses.append({"loss": loss.item()})
        bar.update(1)
        bar.set_postfix(loss=f"{np.mean([x['loss'] for x in losses[-20:]]):.3f}")
        if step % tc.eval_every == 0 or step == tc.steps:
            log_row(step, losses, sched.get_last_lr()[0], {})
            losses = []
    bar.close()

    jstep, last = 0, {}
    if tc.refiner_steps > 0 or (state is not None and "joint" in state):
        del net   # its DDP hooks must not see the joint stage's backward passes
        joint = _joint_stage(model, tc, state)
        jstep = joint["step"]
    if tc.refiner_steps > jstep:
        jnet = joint["module"]
        if world > 1:
            jnet = torch.nn.parallel.DistributedDataParallel(jnet, find_unused_parameters=True)
        jopt, jsched, refiner = joint["optimizer"], joint["scheduler"], joint["refiner"]
        params = list(joint["module"].parameters())
        bar = tqdm(total=tc.refiner_steps, initial=jstep, desc="joint", unit="step",
                   disable=not progress or rank != 0)
        losses, t_last = [], time.time()
        while jstep < tc.refiner_steps:
            model.train()
            refiner.train()
            parts = jnet(draw_batch(), g)
            jopt.zero_grad(set_to_none=True)
            parts["loss"].backward()
            torch.nn.utils.clip_grad_norm_(params, tc.clip)
            jopt.step()
            jsched.step()
            jstep += 1
            joint["step"] = jstep
            ema.update(model, step + jstep)
            joint["ema"].update(refiner, jstep)
            losses.append({k: parts[k].item() for k in ("planner", "noise", "collision")})
            losses[-1]["loss"] = losses[-1].pop("planner")
            bar.update(1)
            bar.set_postfix(loss=f"{np.mean([x['loss'] for x in losses[-20:]]):.3f}",
                            noise=f"{np.mean([x['noise'] for x in losses[-20:]]):.3f}",
                            collision=f"{np.mean([x['collision'] for x in losses[-20:]]):.3f}")
            if jstep % tc.eval_every == 0 or jstep == tc.refiner_steps:
                log_row(step + jstep, losses, jsched.get_last_lr()[0],
                        {"noise": "refiner_noise", "collision": "refiner_collision"})
                losses = []
        bar.close()
    if joint is not None:
        last = next((r for r in reversed(rows) if not math.isnan(r.get("refiner_noise", math.nan))), {})
    if world > 1:
        import torch.distributed as dist

        dist.barrier()
    return {"step": step + jstep, "planner_step": step, "joint_step": jstep, "checkpoint": ckpt_path,
            "log": log_path, "seconds": elapsed, "prepare_seconds": prep_s, "train_samples": len(fit),
            "recovery_samples": fit.n_recovery, "heldout_samples": len(held) if held else 0, "rank": rank,
            "refiner_noise": last.get("refiner_noise", math.nan),
            "refiner_collision": last.get("refiner_collision", math.nan)}


def _joint_stage(planner: ThreeDiffPlanner, tc: TrainConfig, state: dict | None) -> dict:
    """The joint stage's refiner, module, EMA, optimiser and schedule, new or from a checkpoint's "joint".

    The refiner is initialised from its own seed (`tc.seed + 1`), so an interrupted and an uninterrupted
    run build the same one. AdamW: the planner's parameters at lr * joint_planner_lr, the refiner's at lr;
    the cosine factor 0.5 (1 + cos(pi j / refiner_steps)) is computed from the joint step j alone.
    """
    torch.manual_seed(tc.seed + 1)
    refiner = TrajectoryRefiner(RefinerConfig())
    module = JointModel(planner, refiner, tc.refiner_standin)
    ema = EMA(refiner, tc.ema_decay)
    opt = torch.optim.AdamW([{"params": planner.parameters(), "lr": tc.lr * tc.joint_planner_lr},
                             {"params": refiner.parameters(), "lr": tc.lr}], weight_decay=tc.weight_decay)
    total = max(tc.refiner_steps, 1)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda j: 0.5 * (1 + math.cos(math.pi * min(j, total) / total)))
    step = 0
    if state is not None and "joint" in state:
        j = state["joint"]
        stored = RefinerConfig.from_dict(state["refiner"]["config"])
        if stored != refiner.config:
            raise CheckpointError("the checkpoint's refiner was built with another RefinerConfig "
                                  f"({stored} vs {refiner.config}); use another --out folder")
        refiner.load_state_dict(j["refiner"])
        ema.model.load_state_dict(state["refiner"]["state_dict"])
        opt.load_state_dict(j["optimizer"])
        sched.load_state_dict(j["scheduler"])
        step = int(j["step"])
    return {"refiner": refiner, "module": module, "ema": ema, "optimizer": opt, "scheduler": sched, "step": step}


def _ddp_loss(net, batch, g):
    """The loss through the DDP wrapper's forward (so that its gradient hooks run)."""
    return net(batch, g)
