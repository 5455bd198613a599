"""Which torch device the networks run on: `resolve_device("auto" | "cpu" | "cuda")`.

    resolve_device("auto")   # cuda when torch sees a CUDA GPU, else cpu
    resolve_device("cpu")    # always the CPU
    resolve_device("cuda")   # the first CUDA GPU; ValueError when torch sees none

What moves to the device: the planner's and the refiner's weights, the condition tensors the policy
builds from a step's frames, training batches, and the noise of every denoising step. What stays on
the CPU: the simulator (pybullet), the depth -> BEV occupancy -> SDF of the policy's refiner at
inference (a numpy distance transform; its result is moved to the refiner's device), the
aggregation of the samples, and every random generator. The generators are CPU `torch.Generator`s:
noise is drawn on the CPU and then moved, so one seed gives the same noise on every device and the
samples of a CUDA run equal the CPU's within fp32 rounding (the kernels, not the noise, differ).
Results come back to the CPU as float64 numpy.
"""
from __future__ import annotations

import torch

from .. import validate

DEVICES = ("auto", "cpu", "cuda")     # what --device takes


def resolve_device(name) -> torch.device:
    """The torch device for `name`: "auto" (cuda when `torch.cuda.is_available()`, else cpu), "cpu" or "cuda".

    A `torch.device`, or another device string torch knows ("cuda:1", "meta"), is returned as that device.
    Raises ValueError for an unknown name (naming the choices), and for "cuda" when torch sees no CUDA GPU.
    """
    if isinstance(name, torch.device):
        return name
    text = str(name)
    if ":" in text or text == "meta":
        device = torch.device(text)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(_NO_CUDA)
        return device
    validate.check_choice("--device", text, DEVICES)
    if text == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if text == "cuda" and not torch.cuda.is_available():
        raise ValueError(_NO_CUDA)
    return torch.device(text)


def to_device(batch: dict, device) -> dict:
    """A batch {name: tensor or other} with every tensor moved to `device` (the others as they are)."""
    return {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}


def to_cpu(obj):
    """`obj` (a state dict, an optimiser's state, nested dicts, lists and tuples) with every tensor on the CPU,
    so that a checkpoint saved from a CUDA run loads on any machine."""
    if torch.is_tensor(obj):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return type(obj)((k, to_cpu(v)) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_cpu(v) for v in obj)
    return obj


_NO_CUDA = ("--device cuda: no CUDA GPU is visible to torch (torch.cuda.is_available() is False); "
            "use --device cpu or auto")
