"""Every checkpoint of the kit, planner or refiner: one file format, one tag key, one error type.

A checkpoint is a dict of plain types and tensors, read with `torch.load(weights_only=True)`,
tagged under "format" with its kind:

    format      PLANNER ("floverse-lite-planner/1") or REFINER ("floverse-lite-refiner/1")
    config      the network's config dict (PlannerConfig.to_dict() / RefinerConfig.to_dict())
    step        optimiser steps done

A planner checkpoint (`python -m floverse_lite train`) also holds
    train       the training settings (steps, batch size, lr, ...), for the record
    model, ema  state dicts (the EMA weights are the ones inference uses)
    optimizer, scheduler, rng   for resuming (absent in a shipped, `strip`ped checkpoint)
    refiner     after `train --refiner`: the refiner's EMA weights, a refiner checkpoint dict (below)
    joint       after `train --refiner`: what resuming the joint stage needs (`train.trainer`; not shipped)
and a refiner checkpoint (`train-refiner`, or embedded under "refiner")
    state_dict  the weights; optimizer, scheduler (None in an export); log (the training rows)

    save(path, state, kind)       write atomically, tagged
    load(path, expect=KIND)       the dict; CheckpointError names a missing, truncated or other file
    peek(path)                    CheckpointInfo(kind, config, has_refiner, step), building no network
    load_planner(path)            (planner with its EMA weights, the refiner stored with it or None)
    load_refiner(path)            (refiner, its dict) from a refiner checkpoint or a planner one holding it
    with_refiner(planner, refiner, dst)   a copy of a planner checkpoint with a refiner stored inside

A refiner file may carry its kind under "kind" instead of the tag key; it loads the same.
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import torch

from .. import validate
from ..errors import FloverseError
from ..fileio import atomic_write
from .planner import PlannerConfig, ThreeDiffPlanner
from .refiner import RefinerConfig, TrajectoryRefiner

PLANNER = "floverse-lite-planner/1"
REFINER = "floverse-lite-refiner/1"
KINDS = (PLANNER, REFINER)
TAG = "format"                   # the one tag key
_LEGACY_TAG = "kind"             # the key some refiner files carry their kind under instead of TAG
_NOUN = {PLANNER: "planner", REFINER: "refiner"}
_HOW = {PLANNER: "`python -m floverse_lite train --data DIR --out RUN`",
        REFINER: "`python -m floverse_lite train-refiner --data DIR --out RUN` (writes RUN/refiner.pt)"}
CHECKPOINT_FORMAT = PLANNER      # the planner's tag, by a second name that callers import


class CheckpointError(FloverseError):
    """A checkpoint is missing, truncated, not a checkpoint, of another kind, or of another configuration."""


@dataclass(frozen=True)
class CheckpointInfo:
    """What `peek` reads: kind (PLANNER or REFINER), the network's config dict, whether a refiner is stored
    (a refiner checkpoint is one), the steps done."""

    kind: str
    config: dict
    has_refiner: bool
    step: int


def kind_of(state) -> str | None:
    """The kind a checkpoint dict is tagged with (or under the "kind" key some refiner files use), or None."""
    if not isinstance(state, dict):
        return None
    return state.get(TAG, state.get(_LEGACY_TAG))


def save(path, state: dict, kind: str = PLANNER) -> Path:
    """Write `state` tagged with `kind` atomically: a crash mid-write leaves the old file intact."""
    validate.check_choice("checkpoint kind", kind, KINDS)
    buf = io.BytesIO()
    torch.save({**{k: v for k, v in state.items() if k != _LEGACY_TAG}, TAG: kind}, buf)
    atomic_write(path, buf.getvalue())
    return Path(path)


def load(path, expect: str | None = PLANNER, map_location="cpu") -> dict:
    """A checkpoint dict read with `torch.load(weights_only=True)`, of kind `expect` (None: either).

    Raises CheckpointError naming the file when it does not exist, cannot be read (truncated, corrupt,
    not a torch file), is not a floverse-lite checkpoint of that kind, or lacks its config or weights.
    """
    path = Path(path)
    noun = _NOUN.get(expect, "planner or refiner")
    if not path.is_file():
        raise CheckpointError(f"{'checkpoint' if expect == PLANNER else noun + ' checkpoint'} {path} does not "
                              f"exist; train one with {_HOW.get(expect, _HOW[PLANNER])}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:   # truncated zip, pickle of another kind, random bytes, ...
        raise CheckpointError(f"{path} is not a readable {noun} checkpoint: it is truncated, corrupt or not a "
                              f"torch file ({type(e).__name__}: {str(e)[:200]})") from e
    got = kind_of(state)
    if got not in KINDS or (expect is not None and got != expect):
        got = got if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{path} is not a floverse-lite {noun} checkpoint (format {got!r}, expected "
                              f"{expect if expect else ' or '.join(KINDS)!r})")
    for key in ("config", "ema" if got == PLANNER else "state_dict"):
        if key not in state:
            raise CheckpointError(f"checkpoint {path} lacks {key!r}")
    return state


def peek(path) -> CheckpointInfo:
    """Kind, config, whether it holds a refiner and steps of the checkpoint at `path`, building no network."""
    state = load(path, expect=None)
    kind = kind_of(state)
    return CheckpointInfo(kind, dict(state["config"]),
                          kind == REFINER or isinstance(state.get("refiner"), dict), int(state.get("step", 0)))


def check_config(path, stored: dict, wanted: dict) -> None:
    """CheckpointError when a checkpoint's config differs from the one asked for (naming the keys)."""
    diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    if diff:
        def said(cfg, k):  # a key a config leaves out holds its default
            return repr(cfg[k]) if k in cfg else "unset (the default)"
        pairs = ", ".join(f"{k}: checkpoint {said(stored, k)} vs asked {said(wanted, k)}" for k in diff)
        raise CheckpointError(f"{path} holds a planner of another configuration ({pairs}); use another --out "
                              "folder or the same options as the run that wrote it")


def strip(src, dst, half: bool = True) -> Path:
    """A shippable copy of a training checkpoint: config, training settings, step and the EMA weights only
    (fp16 when `half`), and the refiner of a joint-stage run (its EMA weights, fp32, as stored); no
    optimiser or RNG state, so it cannot be resumed but loads in `PlannerPolicy`."""
    state = load(src)
    ema = {k: (v.half() if half and v.is_floating_point() else v) for k, v in state["ema"].items()}
    out = {k: state[k] for k in ("config", "train", "step", "seconds", "refiner") if k in state}
    return save(dst, {**out, "ema": ema})


# ----------------------------------------------------------------------------- networks from checkpoints


def planner_from_state(state: dict, source="a checkpoint") -> ThreeDiffPlanner:
    """The planner (eval mode, fp32) with the EMA weights of a planner checkpoint dict."""
    try:
        config = PlannerConfig.from_dict(state["config"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{source}: its config cannot be read ({e})") from e
    model = ThreeDiffPlanner(config)
    weights = {k: v.float() if v.is_floating_point() else v for k, v in state["ema"].items()}
    try:
        model.load_state_dict(weights)
    except RuntimeError as e:
        raise CheckpointError(f"{source}: its weights do not fit its config ({str(e)[:300]})") from e
    return model.eval()


def load_planner(path) -> tuple[ThreeDiffPlanner, TrajectoryRefiner | None]:
    """(planner, refiner) from a planner checkpoint: its EMA weights, and the refiner stored with it (or None)."""
    state = load(path, expect=PLANNER)
    refiner = state.get("refiner")
    if refiner is not None:
        refiner = refiner_from_state(refiner, f"the refiner stored in {path}")
    return planner_from_state(state, str(path)), refiner


def refiner_state(refiner: TrajectoryRefiner, optimizer, scheduler, step: int, log: list,
                  train: dict | None = None) -> dict:
    """The refiner checkpoint dict (config dict, weights, optimiser, schedule, step, log, and what it was trained
    on under "train" when given; tagged REFINER), as `save_refiner` writes it and as a planner checkpoint embeds it
    under "refiner"."""
    state = {TAG: REFINER, "config": refiner.config.to_dict(), "state_dict": refiner.state_dict(),
             "optimizer": optimizer.state_dict() if optimizer is not None else None,
             "scheduler": scheduler.state_dict() if scheduler is not None else None,
             "step": int(step), "log": log}
    if train is not None:
        state["train"] = train
    return state


def save_refiner(path, refiner: TrajectoryRefiner, optimizer, scheduler, step: int, log: list,
                 train: dict | None = None) -> Path:
    """Write a refiner checkpoint atomically (`refiner_state`)."""
    return save(path, refiner_state(refiner, optimizer, scheduler, step, log, train), REFINER)


def refiner_from_state(state: dict, source="a checkpoint") -> TrajectoryRefiner:
    """A refiner (eval mode) from a refiner checkpoint dict (also as embedded in a planner checkpoint)."""
    if kind_of(state) != REFINER:
        got = kind_of(state) if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{source} is not a refiner checkpoint (format {got!r}, expected {REFINER!r})")
    try:
        refiner = TrajectoryRefiner(RefinerConfig.from_dict(state["config"]))
        refiner.load_state_dict(state["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{source}: its refiner config or weights cannot be read ({str(e)[:300]})") from e
    return refiner.eval()


def load_refiner(path, device="cpu") -> tuple[TrajectoryRefiner, dict]:
    """(refiner, its checkpoint dict) from a refiner checkpoint, or from a planner checkpoint that holds one."""
    state = load(path, expect=None, map_location=device)
    if kind_of(state) == PLANNER:
        if not isinstance(state.get("refiner"), dict):
            raise CheckpointError(f"{path} is a planner checkpoint without a refiner; not a refiner checkpoint")
        state, source = state["refiner"], f"the refiner stored in {path}"
    else:
        source = str(path)
    return refiner_from_state(state, source).to(device), state


def with_refiner(planner, refiner, dst) -> Path:
    """Write `dst`: the planner checkpoint `planner` with the refiner of `refiner` (a refiner checkpoint, or a
    planner checkpoint holding one) stored inside under "refiner", so that `PlannerPolicy.load(dst)` and
    `evaluate --agent dst` refine with no extra argument. The planner's weights, config and training record are
    copied as they are; the two networks must plan the same horizon (CheckpointError otherwise).

        with_refiner(samples.THREEDIFF_CHECKPOINT, samples.REFINER_CHECKPOINT, "threediff_refined.pt")
    """
    state = load(planner, expect=PLANNER)
    ref = load(refiner, expect=None)
    if kind_of(ref) == PLANNER:
        if not isinstance(ref.get("refiner"), dict):
            raise CheckpointError(f"{refiner} is a planner checkpoint without a refiner; not a refiner checkpoint")
        ref = ref["refiner"]
    ref = {**{k: v for k, v in ref.items() if k != _LEGACY_TAG}, TAG: REFINER}
    refiner_from_state(ref, str(refiner))                                # readable: config and weights fit
    ph, rh = int(state["config"].get("horizon", 16)), int(ref["config"].get("horizon", 16))
    if ph != rh:
        raise CheckpointError(f"{refiner} refines {rh}-waypoint plans; the planner {planner} plans {ph}")
    return save(dst, {**state, "refiner": ref}, PLANNER)


# second names of save, load and strip, for planner checkpoints (notebook 07 uses them)
save_checkpoint, load_checkpoint, strip_checkpoint = save, load, strip
