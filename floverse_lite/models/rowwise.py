"""Batch-invariant inference: every row of a batch computed as it would be alone.

Why: CPU kernels round a row of a batch differently depending on the batch. BLAS evaluates a
one-row matrix product otherwise than a many-row one (measured: a row of a 6-row Linear differs
from the same row alone by ~1e-7), and oneDNN's convolutions block a batch of images otherwise
than one image. A policy that answers B episodes in one call would then give an episode other
numbers with other batch mates, and closed-loop records would depend on the batch.

`rows_alone(module)` is a context in which `module` computes each row (each image, each episode)
with the numbers it gets alone:

- every `nn.Linear` runs as `torch.bmm` over rows, a one-row product per row (the numbers of a
  one-row `nn.Linear`, bit for bit on this project's CPU);
- every `nn.TransformerEncoderLayer` runs written out (`_encoder_layer`): its projections row by
  row as above, its attention one (L x L) product per episode and head;
- convolutions run without oneDNN (PyTorch's own kernel convolves image by image; for one image it
  is the kernel PyTorch picks anyway, so the one-image numbers do not change).

The cost: the weights are read once per row instead of once per batch, which for the policy's small
condition networks (B <= 32 rows) is small beside the U-Net's denoising. Training never uses it.
These identities hold on one machine; on another CPU the same code gives numbers within fp32
rounding of these.
"""
from __future__ import annotations

import math
import warnings
from contextlib import contextmanager

import torch
from torch import nn


def linear_rows(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
    """x (..., in) @ weight.T (+ bias) -> (..., out), each row of x a one-row product of its own."""
    rows = x.reshape(-1, x.shape[-1])                                             # (N, in)
    out = torch.bmm(rows[:, None], weight.t().expand(rows.shape[0], -1, -1))[:, 0]   # (N, out)
    if bias is not None:
        out = out + bias
    return out.reshape(*x.shape[:-1], weight.shape[0])


@contextmanager
def rows_alone(module: nn.Module):
    """Within the context, `module` computes every row as it would alone (see the module docstring)."""
    patched = []
    try:
        for m in module.modules():
            if isinstance(m, nn.Linear):
                m.forward = lambda x, m=m: linear_rows(x, m.weight, m.bias)
                patched.append(m)
            elif isinstance(m, nn.TransformerEncoderLayer):
                m.forward = lambda src, src_mask=None, src_key_padding_mask=None, is_causal=False, m=m: (
                    _encoder_layer(m, src, src_key_padding_mask))
                patched.append(m)
        flags = torch.backends.mkldnn.flags(enabled=False)
        _quietly(flags.__enter__)
        try:
            yield module
        finally:
            _quietly(flags.__exit__, None, None, None)
    finally:
        for m in patched:
            del m.forward                                                         # back to the class's forward


def _quietly(fn, *args):
    """fn(*args) without the note on TF32 that setting oneDNN's flags prints (CPUs have no TF32)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fn(*args)


def _encoder_layer(layer: nn.TransformerEncoderLayer, x: torch.Tensor, pad) -> torch.Tensor:
    """One encoder layer on x (B, L, d) (batch first), written out; pad (B, L) bool (True: padding) or
    additive float, or None."""
    if layer.norm_first:
        x = x + _attention(layer.self_attn, layer.norm1(x), pad)
        return x + _feed_forward(layer, layer.norm2(x))
    x = layer.norm1(x + _attention(layer.self_attn, x, pad))
    return layer.norm2(x + _feed_forward(layer, x))


def _feed_forward(layer: nn.TransformerEncoderLayer, x: torch.Tensor) -> torch.Tensor:
    return layer.linear2(layer.activation(layer.linear1(x)))                      # dropout 0 at inference


def _attention(mha: nn.MultiheadAttention, x: torch.Tensor, pad) -> torch.Tensor:
    """Self-attention of x (B, L, d): (B, L, d), softmax(q k^T / sqrt(d_h)) v per episode and head."""
    B, L, d = x.shape
    h = mha.num_heads
    qkv = linear_rows(x, mha.in_proj_weight, mha.in_proj_bias)                    # (B, L, 3d)
    q, k, v = (t.reshape(B, L, h, d // h).transpose(1, 2) for t in qkv.chunk(3, -1))   # (B, h, L, d_h) each
    scores = q @ k.transpose(-1, -2) / math.sqrt(d // h)                         # (B, h, L, L)
    if pad is not None:
        add = torch.zeros(B, L, device=pad.device).masked_fill(pad, float("-inf")) if pad.dtype == torch.bool else pad
        scores = scores + add.to(scores.dtype)[:, None, None, :]
    out = (scores.softmax(-1) @ v).transpose(1, 2).reshape(B, L, d)              # (B, L, d)
    return linear_rows(out, mha.out_proj.weight, mha.out_proj.bias)
