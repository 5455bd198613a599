"""The planner's training loop (paper §5.3): AdamW, cosine learning rate, gradient clipping, EMA, resume, DDP.

`python -m floverse_lite train --data DIR --out RUN` calls `train(...)`, two stages of the one training
loop `train.stage.run_stage` (the refiner alone, `train.refiner.train_refiner`, runs it too):

- samples from the dataset's train-split scenes (`train.samples`); every 10th of them is
  held out for the held-out loss and cosine similarity (eval-split scenes are never read);
  `recovery=True` adds the recovery samples of `data.recovery` to the training (not the held-out) samples,
  `dagger=K` the on-policy samples of DAgger rounds 1..K (`evaluation.dagger`) the same way;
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
- `RUN/run.json`, what made the run (`floverse_lite.provenance`): the model and training settings;
  a rerun with other training settings is refused naming each change, more `steps` extend the run,
  the threads and `refiner_steps` may change, and `overwrite=True` (`--overwrite`) clears the run first;
- under `torchrun --nproc_per_node N` (gloo on CPU), each process takes batch_size / N samples
  per step and DDP averages the gradients; rank 0 writes the log and the checkpoint;
- `device` ("cpu", "cuda" or "auto", `models.device.resolve_device`): the models, their optimiser and
  EMA, and every batch live there; the samples are built and every random draw (sample order,
  modalities, noise, steps) is made on the CPU with the run's CPU generator, then moved, so a run's
  draws do not depend on the device. The checkpoint is saved from CPU copies and loads anywhere
  (`torch.load(map_location="cpu", weights_only=True)`); the device is not a setting of the run
  (not in RUN/run.json): a run may resume on another device. CUDA training is one process on one GPU
  (torchrun's processes train on the CPU).

The joint stage (§5.3, `train --refiner`): with `refiner_steps > 0`, after the planner's `steps`
a new refiner (`models.refiner.TrajectoryRefiner(RefinerConfig())`) and the planner are trained
together for `refiner_steps` more steps on the same batches (`train.joint.JointModel`: the
planner's loss plus the refiner's L2 on the planner's own coarse trajectories):

- one AdamW over both, the refiner at `lr`, the planner gently at `lr * joint_planner_lr`;
  a cosine schedule over `refiner_steps` (closed form, so a changed `refiner_steps` on resume
  continues on the new schedule); the same clipping; an EMA of each (the planner's continues);
- log rows keep counting `step` past `steps`; `loss` and `lr` stay the planner's (its epsilon loss
  and learning rate, so their curves read on), `refiner_noise` and `refiner_collision` are the refiner's two terms (empty in
  planner-only rows); the held-out columns stay the planner's;
- the checkpoint gains "refiner" (the refiner's EMA weights in `save_refiner`'s format, which
  `PlannerPolicy.load(RUN/checkpoint.pt)` picks up) and "joint" (the refiner's weights, the joint
  optimiser and schedule, the joint step). "step" stays the planner stage's step count.
  Rerunning resumes in either stage; adding `--refiner` to a finished planner-only run continues
  into the joint stage without retraining the planner.

Two settings serve the study of a stage: `init` (`--init FILE`) starts the planner (and its EMA) from a
planner file's EMA weights, whose configuration must be the run's, and RUN/run.json names that file by
its sha256; with `steps=0` the run goes straight to the joint stage, e.g. the paper's joint stage behind
a bundled planner. A file without `plan_visited` may start a run with it (the plan encoder's first layer
gains that channel at zero weights: the run starts from the file's planner). `keep_every`
(`--keep-every N`) also keeps a copy of the checkpoint, RUN/checkpoint_<step>.pt (the step counted over
both stages), every N steps, so closed-loop success can be measured along the run.
"""
from __future__ import annotations

import csv
import math
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from .. import validate
from ..data.rooms import dataset_room_prior
from ..fileio import atomic_write
from ..models.checkpoint import CheckpointError, check_config, load_checkpoint, refiner_state, save_checkpoint
from ..models.device import to_cpu, to_device
from ..models.goals import draw_modality
from ..models.planner import PlannerConfig, ThreeDiffPlanner
from ..models.refiner import RefinerConfig, TrajectoryRefiner
from .joint import JointModel
from .stage import EMA, Stage, run_stage
from .samples import DAGGER_PATHS, PlannerSamples, held_out_scenes, train_scenes

LOG_COLUMNS = ("step", "loss", "heldout_loss", "heldout_cosine", "lr", "seconds", "refiner_noise",
               "refiner_collision")


@dataclass(frozen=True)
class TrainConfig:
    """How a planner is trained (the module docstring gives the schedule); counts are optimiser steps."""

    steps: int = 2000               # planner steps (the cosine schedule's length)
    batch_size: int = 64            # samples per step
    lr: float = 1e-4                # AdamW learning rate (the paper's)
    weight_decay: float = 1e-4      # AdamW weight decay
    clip: float = 1.0               # gradient norm clip; 0: no clipping
    ema_decay: float = 0.995        # decay of the weights' exponential moving average, in [0, 1)
    eval_every: int = 100           # steps between log rows and checkpoints
    heldout_samples: int = 128      # held-out samples scored at each log row
    max_episodes: int | None = None  # use at most this many episodes (None: all)
    seed: int = 0                   # seeds the sample order, noise and modalities drawn
    threads: int | None = None      # torch CPU threads (None: torch's default)
    recovery: bool = False          # add the dataset's recovery samples (`data.recovery`) to the training samples
    dagger: int = 0                 # add the dataset's DAgger rounds 1..dagger (`evaluation.dagger`) likewise
    dagger_path: str = "walked"     # a DAgger state's walked-path input: "walked" (its own), "none" (the current
                                    # position repeated, as docs/threediff.md's round-1 planner reads it; `train.samples`)
    refiner_steps: int = 0          # joint-stage steps (planner + refiner, §5.3) after `steps`; 0: planner only
    joint_planner_lr: float = 0.1   # the planner's lr in the joint stage, as a fraction of `lr` (the refiner's)
    refiner_standin: float = 0.0    # share of joint-stage rows refined from a stand-in plan (`train.joint`); 0: the paper
    init: str | None = None         # a planner file whose EMA weights start the planner (None: a new one); with it
                                    # `steps` may be 0: the joint stage starts from that planner at once
    keep_every: int = 0             # also keep RUN/checkpoint_<step>.pt every this many steps of the run; 0: none

    def __post_init__(self):
        validate.positive_int("steps", self.steps, minimum=0)
        if self.steps == 0 and not self.init:
            raise ValueError("steps must be at least 1, not 0: 0 planner steps only with init (a planner file to "
                             "start the joint stage from)")
        for name in ("batch_size", "eval_every", "heldout_samples"):
            validate.positive_int(name, getattr(self, name))
        validate.positive_int("keep_every", self.keep_every, minimum=0)
        if self.keep_every % self.eval_every:
            raise ValueError(f"keep_every ({self.keep_every}) must be a multiple of eval_every ({self.eval_every}): "
                             "a kept checkpoint is the one written at a log row")
        for name in ("lr", "weight_decay", "clip"):
            validate.finite(name, getattr(self, name), minimum=0.0)
        validate.finite("ema_decay", self.ema_decay, minimum=0.0)
        if not self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be less than 1, not {self.ema_decay:g}")
        if self.max_episodes is not None:
            validate.positive_int("max_episodes", self.max_episodes)
        validate.seed("seed", self.seed)
        if self.threads is not None:
            validate.positive_int("threads", self.threads)
        validate.positive_int("dagger", self.dagger, minimum=0)
        validate.check_choice("dagger_path", self.dagger_path, DAGGER_PATHS)
        validate.positive_int("refiner_steps", self.refiner_steps, minimum=0)
        validate.finite("joint_planner_lr", self.joint_planner_lr, minimum=0.0)
        validate.fraction("refiner_standin", self.refiner_standin)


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
    b = to_device(held.batch(idx, gm, route), next(model.parameters()).device)   # built on the CPU, then moved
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


def train(data, out, config: PlannerConfig, tc: TrainConfig, progress: bool = True,
          overwrite: bool = False, device="cpu") -> dict:
    """Train (or resume) a planner, then (refiner_steps > 0) planner and refiner jointly; returns {"step" (all
    steps, both stages), "joint_step", "checkpoint", "log", "seconds", ...}. See the module docstring.

    overwrite: clear the run folder's checkpoint, log and run.json first (and say so on stderr), so that
    training starts afresh; without it a rerun whose settings differ from RUN/run.json is refused.
    device: where the models train ("cpu", "cuda", "auto"; the module docstring)."""
    run = _Run(data, out, config, tc, progress, overwrite, device)
    run_stage(run.planner_stage(), run.show)
    if tc.refiner_steps > 0 or run.resumed_joint:
        run_stage(run.joint_stage(), run.show)
    return run.finish()


class _Run:
    """One `train` call's state: processes, samples, the planner with its optimiser, schedule and EMA, the
    generator, the log rows, the checkpoint; `planner_stage` and `joint_stage` give its two stages."""

    def __init__(self, data, out, config: PlannerConfig, tc: TrainConfig, progress: bool, overwrite: bool = False,
                 device="cpu"):
        from ..models.device import resolve_device

        self.device = resolve_device(device)
        if self.device.type != "cpu" and int(os.environ.get("WORLD_SIZE", "1")) > 1:
            raise ValueError(f"--device {device}: training in several processes (torchrun) runs on the CPU (gloo); "
                             "CUDA training is one process on one GPU: run without torchrun, or use --device cpu")
        self.rank, self.world = rank, world = _dist()
        if tc.threads:
            torch.set_num_threads(tc.threads)
        if tc.batch_size % world:
            raise ValueError(f"batch size {tc.batch_size} must be divisible by the {world} processes")
        if tc.refiner_steps < 0:
            raise ValueError(f"refiner_steps must be >= 0, got {tc.refiner_steps}")
        if config.plan_rooms and not config.room_prior:   # the prior of the training apartments' goal objects
            config = replace(config, room_prior=dataset_room_prior(data, train_scenes(data)))
        self.config, self.tc, self.show = config, tc, progress and rank == 0
        out = Path(out)
        self.ckpt_path, self.log_path = out / "checkpoint.pt", out / "log.csv"
        if overwrite:
            _clear_run(out, rank, world)
        state = None
        if self.ckpt_path.exists():
            state = load_checkpoint(self.ckpt_path)
            check_config(self.ckpt_path, state["config"], config.to_dict())
            if "joint" in state and tc.steps != int(state["step"]):
                raise ValueError(f"{self.ckpt_path} is in its joint stage after {int(state['step'])} planner steps; "
                                 f"pass --steps {int(state['step'])} (not {tc.steps}) to resume it, or use another --out")
        _start_run(data, out, config, tc, rank, world)
        self.state, self.resumed_joint = state, state is not None and "joint" in state
        scenes = train_scenes(data)
        held_names = held_out_scenes(scenes)
        fit_names = [s for s in scenes if s not in held_names]
        t0 = time.time()
        # image_rooms: the room-type guesser first, on the image goals of the fit scenes (a resumed run's own)
        self.room_guess, room_w = _room_guess(data, fit_names, held_names, config, tc.seed, state, self.show) \
            if config.image_rooms else (None, None)
        self.fit = PlannerSamples(data, fit_names, config, tc.max_episodes, progress=self.show, recovery=tc.recovery,
                                  dagger=tc.dagger, dagger_path=tc.dagger_path, image_room_weights=room_w)
        self.held = PlannerSamples(data, held_names, config, tc.max_episodes,
                                   image_room_weights=room_w) if held_names else None
        self.prep_s = time.time() - t0

        torch.manual_seed(tc.seed)
        self.model = model = ThreeDiffPlanner(config).to(self.device)   # initialised on the CPU, then moved
        self.opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
        self.sched = torch.optim.lr_scheduler.CosineAnnealingLR(self.opt, T_max=max(tc.steps, 1))
        self.ema = EMA(model, tc.ema_decay)
        self.step, self.rows, self.elapsed = 0, [], 0.0
        self.g = torch.Generator().manual_seed(tc.seed * 1000 + rank)
        if state is None and tc.init:
            start = _init_weights(tc.init, config)                         # CheckpointError naming the file
            model.load_state_dict(start)
            self.ema.model.load_state_dict(start)
        if state is None and self.room_guess is not None:   # frozen: the planner and its EMA hold the same one
            for m in (model, self.ema.model):
                m.room_guess.load_state_dict(self.room_guess.state_dict())
        if state is not None:   # CPU tensors, copied into the device's parameters (the optimiser state moved)
            model.load_state_dict(state["model"])
            self.ema.model.load_state_dict(state["ema"])
            self.opt.load_state_dict(state["optimizer"])
            self.sched.load_state_dict(state["scheduler"])
            self.step, self.elapsed = int(state["step"]), float(state.get("seconds", 0.0))
            self.g.set_state(state["rng"][rank] if rank < len(state["rng"]) else state["rng"][0])
            rows = read_log(self.log_path) if self.log_path.exists() else []
            done = self.step + (int(state["joint"]["step"]) if "joint" in state else 0)
            self.rows = [r for r in rows if r["step"] <= done]
        self.per_rank = tc.batch_size // world
        out.mkdir(parents=True, exist_ok=True)
        self.joint = None   # the joint stage's {"refiner", "module", "ema", "optimizer", "scheduler"} once it runs
        self.jstage: Stage | None = None
        self.t_last = time.time()

    # ------------------------------------------------------------------ the two stages
    def planner_stage(self) -> Stage:
        """The planner alone for `steps` (its epsilon loss), a log row and checkpoint every `eval_every` steps."""
        net = self.model if self.world == 1 else torch.nn.parallel.DistributedDataParallel(
            self.model, find_unused_parameters=True)
        loss = (lambda: {"loss": net.loss(self.draw_batch(), self.g)}) if self.world == 1 else (
            lambda: {"loss": _ddp_loss(net, self.draw_batch(), self.g)})
        self.t_last = time.time()

        def on_log(at, records, lr):
            self.step = at
            self.log_row(at, records, lr, {})

        return Stage("train", self.model, loss, self.opt, self.sched, self.tc.steps, self.step, self.tc.clip,
                     emas=[(self.ema, self.model, 0)], log_every=self.tc.eval_every, on_log=on_log)

    def joint_stage(self) -> Stage:
        """Planner and refiner together for `refiner_steps` (`train.joint`), log rows past the planner's steps."""
        self.joint = j = _joint_stage(self.model, self.tc, self.state, self.device)
        jnet = j["module"] if self.world == 1 else torch.nn.parallel.DistributedDataParallel(
            j["module"], find_unused_parameters=True)
        self.t_last = time.time()

        def on_log(at, records, lr):
            self.log_row(self.step + at, records, lr, {"noise": "refiner_noise", "collision": "refiner_collision"})

        self.jstage = Stage("joint", j["module"], lambda: jnet(self.draw_batch(), self.g), j["optimizer"],
                            j["scheduler"], self.tc.refiner_steps, j["step"], self.tc.clip,
                            emas=[(self.ema, self.model, self.step), (j["ema"], j["refiner"], 0)],
                            record={"planner": "loss", "noise": "noise", "collision": "collision"},
                            log_every=self.tc.eval_every, on_log=on_log)
        return self.jstage

    def draw_batch(self) -> dict:
        fit = self.fit
        idx = torch.randint(0, len(fit), (self.per_rank,), generator=self.g).numpy()
        gm, route = draw_conditions(fit, idx, self.config.modalities, self.g)
        keep = (gm.sum(1) > 0).numpy()
        if not keep.all():   # samples whose episode has none of the trained modalities
            idx, gm, route = idx[keep], gm[keep], route[keep]
        return to_device(fit.batch(idx, gm, route), self.device)     # built on the CPU, then moved

    # ------------------------------------------------------------------ log and checkpoint
    def log_row(self, at: int, losses: list, lr: float, extra: dict):
        """Append the row of step `at` (held-out metrics of the planner's EMA, means over ranks) and save."""
        now = time.time()
        self.elapsed += now - self.t_last
        held, tc = self.held, self.tc
        hl, hc = (heldout_metrics(self.ema.model, held, tc.heldout_samples, self.config.modalities) if held
                  else (math.nan,) * 2)
        means = {k: float(np.mean([x[k] for x in losses])) if losses else math.nan for k in ("loss", *extra)}
        if self.world > 1:
            import torch.distributed as dist

            m = torch.tensor([means[k] for k in means])
            dist.all_reduce(m)
            means = {k: float(v) / self.world for k, v in zip(means, m)}
        self.rows.append({"step": at, "loss": means["loss"], "heldout_loss": hl, "heldout_cosine": hc, "lr": lr,
                          "seconds": round(self.elapsed, 1), **{v: means[k] for k, v in extra.items()}})
        self.save()
        if self.tc.keep_every and at % self.tc.keep_every == 0 and self.rank == 0:
            keep = self.ckpt_path.with_name(f"checkpoint_{at}.pt")
            atomic_write(keep, self.ckpt_path.read_bytes())
        self.t_last = time.time()

    def save(self):
        """The checkpoint (every rank's generator gathered) and the log, written by rank 0."""
        if self.world > 1:
            import torch.distributed as dist

            rngs = [None] * self.world
            dist.all_gather_object(rngs, self.g.get_state())
        else:
            rngs = [self.g.get_state()]
        if self.rank != 0:
            return
        extra, j = {}, self.joint
        if j is not None:
            jstep = self.jstage.step
            log = [{"step": int(r["step"]), "noise": r["refiner_noise"], "collision": r["refiner_collision"]}
                   for r in self.rows if not math.isnan(r.get("refiner_noise", math.nan))]
            extra = {"refiner": refiner_state(j["ema"].model, None, None, jstep, log),
                     "joint": {"step": jstep, "refiner": j["refiner"].state_dict(),
                               "optimizer": j["optimizer"].state_dict(), "scheduler": j["scheduler"].state_dict()}}
        save_checkpoint(self.ckpt_path, to_cpu({"config": self.config.to_dict(), "train": asdict(self.tc),
                                                "step": self.step, "model": self.model.state_dict(),
                                                "ema": self.ema.model.state_dict(), "optimizer": self.opt.state_dict(),
                                                "scheduler": self.sched.state_dict(), "rng": rngs,
                                                "seconds": self.elapsed, **extra}))   # loads on any machine
        _write_log(self.log_path, self.rows)

    def finish(self) -> dict:
        """What `train` returns (after a barrier under DDP)."""
        jstep = self.jstage.step if self.jstage is not None else 0
        last = {}
        if self.joint is not None:
            last = next((r for r in reversed(self.rows) if not math.isnan(r.get("refiner_noise", math.nan))), {})
        if self.world > 1:
            import torch.distributed as dist

            dist.barrier()
        return {"step": self.step + jstep, "planner_step": self.step, "joint_step": jstep,
                "checkpoint": self.ckpt_path, "log": self.log_path, "seconds": self.elapsed,
                "prepare_seconds": self.prep_s, "train_samples": len(self.fit), "recovery_samples": self.fit.n_recovery,
                "heldout_samples": len(self.held) if self.held else 0, "rank": self.rank,
                "refiner_noise": last.get("refiner_noise", math.nan),
                "refiner_collision": last.get("refiner_collision", math.nan)}


RUN_FORMAT = "floverse-lite-training/1"
RUN_FILES = ("checkpoint.pt", "log.csv", "run.json")           # what `overwrite` clears in a run folder
# RUN/run.json fields that do not change the checkpoint, or that a resumed run may change: not compared.
# More steps extend a run (`steps` may grow); `refiner_steps` may change on resume (the joint stage's
# schedule is computed from the joint step alone).
RUN_FREE = ("format", "kit", "data", "train.threads", "train.refiner_steps", "train.keep_every")


def _clear_run(out: Path, rank: int, world: int) -> None:
    """`overwrite`: rank 0 clears the run folder's RUN_FILES (saying so on stderr); the others wait for it."""
    from ..provenance import clear_folder

    if rank == 0:
        clear_folder(out, RUN_FILES)
    if world > 1:
        import torch.distributed as dist

        dist.barrier()


def run_manifest(data, config: PlannerConfig, tc: TrainConfig) -> dict:
    """What RUN/run.json holds: {"format", "model": `PlannerConfig.to_dict()`, "train": the `TrainConfig`
    fields, "data": the dataset folder (absolute), "kit": the kit's version}. `train --config RUN/run.json`
    reads it back (`experiments.configs.load_train_run`) and trains the same run again."""
    from ..provenance import checkpoint_fingerprint, kit_version

    out = {"format": RUN_FORMAT, "model": config.to_dict(), "train": asdict(tc),
           "data": str(Path(data).resolve()), "kit": kit_version()}
    if tc.init:
        out["init"] = checkpoint_fingerprint(tc.init)      # the starting planner's file, by its sha256
    return out


def _room_guess(data, fit_names, held_names, config: PlannerConfig, seed: int, state, show: bool):
    """(the frozen `RoomGuess`, {image episode id: rooms-channel weights}) for a planner with image_rooms: the
    one a resumed run's checkpoint `state` holds, or one fitted on the image goals of `fit_names` (seed `seed`),
    its accuracy on `held_names` printed."""
    from ..models.roomguess import RoomGuess
    from . import roomguess as rg       # FIT_STEPS read at the call (tests shorten it)

    fit = rg.image_goal_rooms(data, fit_names, config.image_size)
    held = rg.image_goal_rooms(data, held_names, config.image_size)
    if state is not None:
        net = RoomGuess()
        net.load_state_dict({k.removeprefix("room_guess."): v for k, v in state["model"].items()
                             if k.startswith("room_guess.")})
        net.eval().requires_grad_(False)
    else:
        net = rg.fit_room_guess(fit[0], fit[1], seed=seed, steps=rg.FIT_STEPS)
    if show:
        acc = rg.room_accuracy(net, held[0], held[1])
        print(f"room guess of image goals: {len(fit[2])} fit, {len(held[2])} held out"
              + (f", held-out accuracy {acc:.2f}" if acc is not None else ""), flush=True)
    return net, {**rg.image_room_weights(net, *fit[::2]), **rg.image_room_weights(net, *held[::2])}


def _init_weights(path, config: PlannerConfig) -> dict:
    """The EMA weights (fp32) of the planner file `path` (`TrainConfig.init`), whose config must be `config`, or
    `config` without `plan_visited`: then the plan encoder's first layer (whichever encoder) gains the visited
    channel's input weights at zero, so that the new planner starts as the file's (the channel is read as it
    learns)."""
    state = load_checkpoint(path)
    stored = dict(state["config"])
    widen = config.plan_visited and not stored.get("plan_visited", False)
    check_config(path, {**stored, "plan_visited": True} if widen else stored, config.to_dict())
    weights = {k: v.float() if v.is_floating_point() else v for k, v in state["ema"].items()}
    if widen:
        shapes = {k: v.shape for k, v in ThreeDiffPlanner(config).state_dict().items()}
        for k, w in weights.items():                                   # the input layer: (out, 1, ...) -> (out, 2, ...)
            if k.startswith("plan_encoder.") and w.dim() > 1 and shapes[k][1] == w.shape[1] + 1:
                weights[k] = torch.cat([w, torch.zeros_like(w[:, :1])], 1)
    return weights


def _start_run(data, out: Path, config: PlannerConfig, tc: TrainConfig, rank: int, world: int) -> None:
    """RUN/run.json (`provenance`): the model and training settings that made the run, checked against
    the stored ones when the folder holds a checkpoint (a refused rerun names every change; a folder
    without a checkpoint is fresh). The model's configuration is checked first, against the checkpoint
    itself (`models.checkpoint.check_config`). Rank 0 alone writes; the other processes wait for it."""
    from ..provenance import check_manifest, write_manifest

    manifest = run_manifest(data, config, tc)
    if rank == 0:
        check_manifest(out / "run.json", manifest, (out / "checkpoint.pt").exists(), ignore=RUN_FREE,
                       grows=("train.steps",), what="a training run", error=CheckpointError)
        out.mkdir(parents=True, exist_ok=True)
        write_manifest(out / "run.json", manifest)
    if world > 1:
        import torch.distributed as dist

        dist.barrier()


def _joint_stage(planner: ThreeDiffPlanner, tc: TrainConfig, state: dict | None, device="cpu") -> dict:
    """The joint stage's refiner, module, EMA, optimiser and schedule, new or from a checkpoint's "joint".

    The refiner is initialised from its own seed (`tc.seed + 1`), so an interrupted and an uninterrupted
    run build the same one. AdamW: the planner's parameters at lr * joint_planner_lr, the refiner's at lr;
    the cosine factor 0.5 (1 + cos(pi j / refiner_steps)) is computed from the joint step j alone.
    """
    torch.manual_seed(tc.seed + 1)
    refiner = TrajectoryRefiner(RefinerConfig()).to(device)         # initialised on the CPU, then moved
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
