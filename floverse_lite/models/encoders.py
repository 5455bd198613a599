"""Image encoders of ThreeDiff (paper §5.1, §5.3; REFERENCE §5): the paper's EfficientNet-B0 and the kit's lite CNN.

The paper encodes RGB, depth, the floor plan and the goal image with separate
EfficientNet-B0 networks trained from scratch (the released code builds them with
`efficientnet_pytorch`'s `from_name`, random weights, and replaces every BatchNorm
by GroupNorm), each giving a 1280-d feature. `efficientnet_b0(in_channels)`
builds that. On a 2-core CPU one EfficientNet-B0 at 96 x 96 is far too slow to
train (see `python -m floverse_lite.bench planner`), so the kit's `lite`
configuration uses `SmallCNN`: four stride-2 3x3 convolutions with GroupNorm
and SiLU, channel widths w, 2w, 4w, 4w, then global average pooling and a
linear layer to `out_dim`.

Every encoder maps (B, C, H, W) float images to (B, out_dim) features. Inputs:
RGB in [0, 1], depth in metres divided by `DEPTH_SCALE` (so about [0, 1]), the
floor plan 1 free / 0 wall.
"""
from __future__ import annotations

import torch
from torch import nn

from .. import validate

DEPTH_SCALE = 5.0   # metres; depth is divided by this before an encoder sees it
ENCODERS = ("small", "efficientnet")   # `make_encoder`'s kinds


def _groups(c: int) -> int:
    """Groups of a GroupNorm over c channels: 8 when possible, else the largest divisor <= 8."""
    return max(g for g in range(1, 9) if c % g == 0)


class SmallCNN(nn.Module):
    """(B, in_channels, H, W) -> (B, out_dim): 4 stride-2 conv-GN-SiLU layers (w, 2w, 4w, 4w), pool, linear."""

    def __init__(self, in_channels: int, out_dim: int, width: int = 16):
        super().__init__()
        chans = [in_channels, width, 2 * width, 4 * width, 4 * width]
        layers = []
        for a, b in zip(chans[:-1], chans[1:]):
            layers += [nn.Conv2d(a, b, 3, stride=2, padding=1), nn.GroupNorm(_groups(b), b), nn.SiLU()]
        self.net = nn.Sequential(*layers)
        self.head = nn.Linear(chans[-1], out_dim)
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.net(x).mean(dim=(2, 3)))


def batchnorm_to_groupnorm(module: nn.Module, groups: int = 8) -> nn.Module:
    """Replace every BatchNorm2d in `module` (in place, recursively) by a GroupNorm over the same channels."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            c = child.num_features
            g = groups if c % groups == 0 else _groups(c)
            setattr(module, name, nn.GroupNorm(g, c))
        else:
            batchnorm_to_groupnorm(child, groups)
    return module


class EfficientNetEncoder(nn.Module):
    """The paper's encoder: EfficientNet-B0 from `efficientnet_pytorch` (random init, GroupNorm), 1280-d pooled
    features, then a linear layer to out_dim. (B, in_channels, H, W) -> (B, out_dim)."""

    def __init__(self, in_channels: int, out_dim: int):
        super().__init__()
        try:
            from efficientnet_pytorch import EfficientNet
        except ImportError as e:
            raise ImportError("the paper configuration needs `pip install efficientnet_pytorch==0.7.1`") from e
        net = EfficientNet.from_name("efficientnet-b0", in_channels=in_channels)   # random weights, no download
        self.net = batchnorm_to_groupnorm(net)
        self.head = nn.Linear(1280, out_dim)
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.net.extract_features(x)                     # (B, 1280, H/32, W/32)
        return self.head(f.mean(dim=(2, 3)))


def make_encoder(kind: str, in_channels: int, out_dim: int, width: int = 16) -> nn.Module:
    """kind "small" (SmallCNN of `width`) or "efficientnet" (EfficientNet-B0 with GroupNorm)."""
    validate.check_choice("encoder", kind, ENCODERS)
    if kind == "small":
        return SmallCNN(in_channels, out_dim, width)
    return EfficientNetEncoder(in_channels, out_dim)
