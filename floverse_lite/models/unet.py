"""The conditional 1-D U-Net that predicts the noise of a trajectory (paper §5.1; REFERENCE §5).

ThreeDiff's planner denoises a trajectory of T = 16 waypoints, a (T, 2) sequence,
with a 1-D U-Net over the time axis (Chi et al., "Diffusion Policy", 2023). The
condition (goal, floor plan and observation features, one vector of C numbers)
and the diffusion step enter every residual block through FiLM: the block's
features h (B, ch, T) become scale * h + bias, with (scale, bias) a linear
function of [step embedding, condition].

Shapes (B batch, T waypoints, D = input_dim = 2, C = global_cond_dim):
    sample      (B, T, D) the noisy trajectory (normalised, see `diffusion.normalize_actions`)
    timestep    (B,) long, or a scalar: the diffusion step k in [0, num_train_timesteps)
    global_cond (B, C)
    output      (B, T, D) the predicted noise epsilon

With down_dims = (64, 128, 256) the time axis goes 16 -> 8 -> 4 at the bottom
and back up; T must be divisible by 2 ** (len(down_dims) - 1).

Inference speed. At each planner step all N = 30 samples share one condition
and one diffusion step, so `global_cond` may be a single row (1, C) and
`timestep` a scalar: the step embedding and every block's FiLM are then
computed once and broadcast over the batch. `blocks` residual blocks per level
(Diffusion Policy: 2; the kit's lite planner: 1) set the U-Net's depth; on this
project's 2-core CPU a U-Net forward at batch 30 costs tens of microseconds per
operation whatever its size, so the number of operations, not the channels,
sets the time (`python -m floverse_lite.bench planner`).
"""
from __future__ import annotations

import math

import torch
from torch import nn


class SinusoidalPosEmb(nn.Module):
    """(B,) diffusion steps -> (B, dim) sinusoidal features (Vaswani et al. 2017)."""

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=x.device) * (-math.log(10000.0) / (half - 1)))
        arg = x.float()[:, None] * freq[None]                                      # (B, half)
        return torch.cat([arg.sin(), arg.cos()], dim=-1)                           # (B, dim)


class Mish(nn.Module):
    """Mish(x) = x tanh(softplus(x)), written with one exp: tanh(log(1 + e^x)) = m / (m + 2), m = e^x (e^x + 2).

    The same function as `torch.nn.Mish` (to float rounding, tested), about twice as fast on a CPU, where
    torch's kernel evaluates softplus and tanh separately. x is clamped at 20 before exp (m / (m + 2) = 1 there).
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_grad_enabled() and x.requires_grad:
            n = torch.exp(x.clamp(max=20.0))
            m = n * (n + 2.0)
            return x * m / (m + 2.0)
        # the same operations in the same order, in place where a temporary allows (inference: fewer allocations)
        n = x.clamp(max=20.0).exp_()
        m = (n + 2.0).mul_(n)
        return (x * m).div_(m.add_(2.0))


class Conv1dBlock(nn.Module):
    """Conv1d -> GroupNorm -> Mish: (B, c_in, T) -> (B, c_out, T)."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.block = nn.Sequential(nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
                                   nn.GroupNorm(n_groups, c_out), Mish())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


class ConditionalResidualBlock1D(nn.Module):
    """Two Conv1dBlocks with FiLM between them and a residual connection.

    x (B, c_in, T), cond (B or 1, cond_dim) -> (B, c_out, T). FiLM: the first block's output
    h becomes scale * h + bias, (scale, bias) = Linear(Mish(cond)), one pair per channel
    (a single condition row is broadcast over the batch).
    """

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int = 3, n_groups: int = 8):
        super().__init__()
        self.blocks = nn.ModuleList([Conv1dBlock(c_in, c_out, kernel_size, n_groups),
                                     Conv1dBlock(c_out, c_out, kernel_size, n_groups)])
        self.c_out = c_out
        self.cond_encoder = nn.Sequential(Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor | None = None, film: torch.Tensor | None = None
                ) -> torch.Tensor:
        """x (B, c_in, T); cond (B or 1, cond_dim), or `film` (G, 2, c_out, 1) precomputed by
        `ConditionalUnet1D.film_table` (G = 1, B, or G groups of B / G consecutive rows each)."""
        h = self.blocks[0](x)                                                       # (B, c_out, T)
        if film is None:
            film = self.cond_encoder(cond).view(-1, 2, self.c_out, 1)               # (B or 1, 2, c_out, 1)
        h = apply_film(h, film)                                                     # FiLM
        h = self.blocks[1](h)
        return h + self.residual(x)


def apply_film(h: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
    """scale * h + bias: h (B, c, T), film (G, 2, c, 1) with G = 1, B, or G groups of B / G rows each.

    The same multiply and add per element whatever G (so a group's result does not depend on the others).
    """
    G, B = film.shape[0], h.shape[0]
    if G in (1, B):
        return film[:, 0] * h + film[:, 1]
    if B % G:
        raise ValueError(f"{B} rows cannot be cut into {G} FiLM groups")
    hv = h.view(G, B // G, *h.shape[1:])
    return (film[:, None, 0] * hv + film[:, None, 1]).view(h.shape)


def _pair(res1: nn.Module, res2: nn.Module, x: torch.Tensor, res) -> torch.Tensor:
    """A level's residual blocks: res1, then res2 unless it is the Identity of a one-block U-Net."""
    x = res(res1, x)
    return x if isinstance(res2, nn.Identity) else res(res2, x)


class ConditionalUnet1D(nn.Module):
    """eps_theta(x_k, k, c): the noise in a noisy trajectory, given the step k and the condition c.

    input_dim: D, numbers per waypoint (2: x, y). global_cond_dim: C.
    down_dims: channels per level (the paper's (64, 128, 256)). kernel_size, n_groups: of the convolutions.
    diffusion_step_embed_dim: size of the step's sinusoidal embedding.
    blocks: residual blocks per level and in the middle (2 as Diffusion Policy).
    """

    def __init__(self, input_dim: int = 2, global_cond_dim: int = 256, down_dims=(64, 128, 256),
                 kernel_size: int = 3, n_groups: int = 8, diffusion_step_embed_dim: int = 64, blocks: int = 2):
        super().__init__()
        if not down_dims:
            raise ValueError("down_dims must name at least one level")
        if blocks not in (1, 2):
            raise ValueError(f"blocks (residual blocks per level) must be 1 or 2, got {blocks}")
        for d in down_dims:
            if d % n_groups:
                raise ValueError(f"every entry of down_dims must be divisible by n_groups={n_groups}; got {down_dims}")
        self.input_dim, self.global_cond_dim, self.down_dims = input_dim, global_cond_dim, tuple(down_dims)
        e = diffusion_step_embed_dim
        self.step_encoder = nn.Sequential(SinusoidalPosEmb(e), nn.Linear(e, 4 * e), Mish(), nn.Linear(4 * e, e))
        cond_dim = e + global_cond_dim
        dims = [input_dim, *down_dims]
        pairs = list(zip(dims[:-1], dims[1:]))                    # [(2, 64), (64, 128), (128, 256)]
        block = lambda a, b: ConditionalResidualBlock1D(a, b, cond_dim, kernel_size, n_groups)  # noqa: E731
        second = (lambda b: block(b, b)) if blocks == 2 else (lambda b: nn.Identity())  # noqa: E731
        self.blocks = blocks
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(pairs):
            last = i == len(pairs) - 1
            self.down.append(nn.ModuleList([block(a, b), second(b),
                                             nn.Conv1d(b, b, 3, 2, 1) if not last else nn.Identity()]))
        mid = down_dims[-1]
        self.mid = nn.ModuleList([block(mid, mid) for _ in range(blocks)])
        self.up = nn.ModuleList()
        for i, (a, b) in enumerate(reversed(pairs[1:])):          # [(128, 256), (64, 128)]
            self.up.append(nn.ModuleList([block(2 * b, a), second(a), nn.ConvTranspose1d(a, a, 4, 2, 1)]))
        self.final = nn.Sequential(Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
                                   nn.Conv1d(down_dims[0], input_dim, 1))

    def residual_blocks(self) -> list:
        """The conditional residual blocks in the order `forward` runs them."""
        out = []
        for res1, res2, _ in self.down:
            out += [res1] + ([] if isinstance(res2, nn.Identity) else [res2])
        out += list(self.mid)
        for res1, res2, _ in self.up:
            out += [res1] + ([] if isinstance(res2, nn.Identity) else [res2])
        return out

    def film_table(self, timesteps: torch.Tensor, global_cond: torch.Tensor, per_row: bool = False,
                   groups: int = 1) -> list:
        """Every block's FiLM for K diffusion steps and G conditions, computed once per sampling call.

        timesteps (K,) long, the steps a sampling call runs; global_cond (G, C). Returns a list of K lists
        (one per step), each holding one (G, 2, c_out, 1) tensor per block of `residual_blocks()`.

        Why the products are arranged so: BLAS rounds a row of a matrix product differently depending on
        how many rows the product has and where the row falls (measured: a row of a 6-row Linear differs
        from the same row alone by ~1e-7), so a FiLM computed for a batch of episodes would depend on
        the batch. per_row=False (one condition per group of samples, as the planner's n samples of an
        episode; `forward` applied each step's FiLM Linear to that single row): every row is a one-row
        product (`torch.bmm` over rows, which BLAS evaluates as a one-row product), the numbers of
        `forward` bit for bit on one machine (this project's CPU; within fp32 rounding where another BLAS
        evaluates the two otherwise). per_row=True (a condition per sample, as the refiner): the G rows are cut
        into `groups` equal groups (episodes) and each group's K steps are one product of its own, so a
        group's FiLM never depends on the other groups.
        """
        K, G = len(timesteps), global_cond.shape[0]
        if per_row:
            if G % groups:
                raise ValueError(f"{G} condition rows cannot be cut into {groups} groups")
            emb = self.step_encoder(timesteps)                                      # (K, e)
        else:
            emb = torch.cat([self.step_encoder(t.reshape(1)) for t in timesteps])   # (K, e), one row each
        rows = torch.cat([emb[:, None].expand(K, G, -1), global_cond[None].expand(K, G, -1)], -1)  # (K, G, e+C)
        n = G // groups
        table = []
        for blk in self.residual_blocks():
            mish, lin = blk.cond_encoder[0], blk.cond_encoder[1]
            if per_row:
                f = torch.cat([lin(mish(rows[:, j * n:(j + 1) * n].reshape(K * n, -1))).view(K, n, -1)
                               for j in range(groups)], 1)                           # (K, G, 2c)
            else:
                m = mish(rows.reshape(K * G, -1))
                f = torch.bmm(m[:, None], lin.weight.t().expand(K * G, -1, -1))[:, 0] + lin.bias
            table.append(f.reshape(K, G, 2, blk.c_out, 1))
        return [[f[k] for f in table] for k in range(K)]

    def forward_films(self, sample: torch.Tensor, films: list) -> torch.Tensor:
        """The predicted noise (B, T, D) of sample (B, T, D) with one step's FiLM (a `film_table` entry)."""
        it = iter(films)
        return self._trunk(sample, lambda blk, h: blk(h, film=next(it)))

    def forward(self, sample: torch.Tensor, timestep, global_cond: torch.Tensor) -> torch.Tensor:
        """sample (B, T, D), timestep (B,) or scalar, global_cond (B, C) or (1, C) -> predicted noise (B, T, D).

        A scalar timestep with a (1, C) condition (all samples of one planner step) computes the
        step embedding and the FiLM parameters once for the whole batch.
        """
        if sample.dim() != 3 or sample.shape[-1] != self.input_dim:
            raise ValueError(f"sample must be (B, T, {self.input_dim}), got {tuple(sample.shape)}")
        B, T = sample.shape[:2]
        if T % (2 ** (len(self.down_dims) - 1)):
            raise ValueError(f"T = {T} waypoints must be divisible by {2 ** (len(self.down_dims) - 1)}")
        if global_cond.dim() != 2 or global_cond.shape[0] not in (1, B) or global_cond.shape[1] != self.global_cond_dim:
            raise ValueError(f"global_cond must be ({B}, {self.global_cond_dim}) or (1, {self.global_cond_dim}), "
                             f"got {tuple(global_cond.shape)}")
        t = torch.as_tensor(timestep, device=sample.device)
        shared = t.dim() == 0 and global_cond.shape[0] == 1                         # one condition for all B
        t = t.reshape(1) if shared else (t.expand(B) if t.dim() == 0 else t)        # (1,) or (B,)
        g = global_cond if shared else global_cond.expand(B, -1)
        cond = torch.cat([self.step_encoder(t), g], dim=-1)                         # (1 or B, e + C)
        return self._trunk(sample, lambda blk, h: blk(h, cond))

    def _trunk(self, sample: torch.Tensor, res) -> torch.Tensor:
        """The U-Net on sample (B, T, D) -> (B, T, D); res(block, h) runs one conditional residual block."""
        x = sample.transpose(1, 2)                                                  # (B, D, T)
        skips = []
        for res1, res2, downsample in self.down:                                    # T -> T/2 -> T/4
            x = _pair(res1, res2, x, res)
            skips.append(x)
            x = downsample(x)
        for blk in self.mid:
            x = res(blk, x)
        for res1, res2, upsample in self.up:                                        # T/4 -> T/2 -> T
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(_pair(res1, res2, x, res))
        return self.final(x).transpose(1, 2)                                        # (B, T, D)
