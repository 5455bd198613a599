"""Planner checkpoints: one file holding the config beside the weights, read with `weights_only=True`.

A checkpoint written by `python -m floverse_lite train` is a dict of plain types and tensors:

    format      "floverse-lite-planner/1"
    config      PlannerConfig.to_dict()      (the architecture and inputs)
    train       the training settings (steps, batch size, lr, ...), for the record
    step        optimiser steps done
    model, ema  state dicts (the EMA weights are the ones inference uses)
    optimizer, scheduler, rng   for resuming (absent in a shipped, stripped checkpoint)
    refiner     after `train --refiner`: the refiner's EMA weights (`models.refiner.refiner_state` format)
    joint       after `train --refiner`: what resuming the joint stage needs (`train.trainer`; not shipped)

`load_checkpoint` raises `CheckpointError` naming the file for a missing, truncated or
non-checkpoint file, and `check_config` for a checkpoint of another configuration.
"""
from __future__ import annotations

import io
from pathlib import Path

import torch

from ..errors import FloverseError
from ..fileio import atomic_write

CHECKPOINT_FORMAT = "floverse-lite-planner/1"


class CheckpointError(FloverseError):
    """A planner checkpoint is missing, truncated, not a checkpoint, or of another configuration."""


def save_checkpoint(path, state: dict) -> Path:
    """Write `state` (with `format` set) atomically: a crash mid-write leaves the old file intact."""
    buf = io.BytesIO()
    torch.save({"format": CHECKPOINT_FORMAT, **state}, buf)
    atomic_write(path, buf.getvalue())
    return Path(path)


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a planner checkpoint with `torch.load(weights_only=True)`; CheckpointError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist; train one with "
                              "`python -m floverse_lite train --data DIR --out RUN`")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:   # truncated zip, pickle of another kind, random bytes, ...
        raise CheckpointError(f"{path} is not a readable planner checkpoint: it is truncated, corrupt or not a "
                              f"torch file ({type(e).__name__}: {str(e)[:200]})") from e
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{path} is not a floverse-lite planner checkpoint (format {got!r}, "
                              f"expected {CHECKPOINT_FORMAT!r})")
    for key in ("config", "ema"):
        if key not in state:
            raise CheckpointError(f"checkpoint {path} lacks {key!r}")
    return state


def check_config(path, stored: dict, wanted: dict) -> None:
    """CheckpointError when a checkpoint's config differs from the one asked for (naming the keys)."""
    diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    if diff:
        pairs = ", ".join(f"{k}: checkpoint {stored.get(k)!r} vs asked {wanted.get(k)!r}" for k in diff)
        raise CheckpointError(f"{path} holds a planner of another configuration ({pairs}); use another --out "
                              "folder or the same options as the run that wrote it")


def strip_checkpoint(src, dst, half: bool = True) -> Path:
    """A shippable copy of a training checkpoint: config, training settings, step and the EMA weights only
    (fp16 when `half`), and the refiner of a joint-stage run (its EMA weights, fp32, as stored); no
    optimiser or RNG state, so it cannot be resumed but loads in `PlannerPolicy`."""
    state = load_checkpoint(src)
    ema = {k: (v.half() if half and v.is_floating_point() else v) for k, v in state["ema"].items()}
    out = {k: state[k] for k in ("config", "train", "step", "seconds", "refiner") if k in state}
    return save_checkpoint(dst, {**out, "ema": ema})
