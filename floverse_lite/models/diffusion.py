"""DDPM over trajectories (paper §5.1, §5.3; REFERENCE §5), and the one place actions are normalised.

The planner is a denoising diffusion probabilistic model (Ho et al. 2020) over
the trajectory x0, a (T, 2) sequence of T = 16 waypoints. Training noises x0 to

    x_k = sqrt(abar_k) x0 + sqrt(1 - abar_k) eps,      eps ~ N(0, I), k in {0, ..., K-1}

and the network learns eps (epsilon prediction, MSE loss). Sampling starts from
x_K ~ N(0, I) and runs the K = 10 reverse steps of `diffusers.DDPMScheduler`
with the `squaredcos_cap_v2` (cosine) noise schedule, clipping the clean
estimate to [-1, 1] at every step (`clip_sample`), as the authors' code does.

Samplers (`SAMPLERS`, `sampler_steps`): the same epsilon network can be sampled in
K' <= K steps by three `diffusers` schedulers, all on the cosine schedule and
clipping the clean estimate to [-1, 1]:

- "ddpm" (the default and the paper's): `DDPMScheduler`, stochastic;
- "ddim": `DDIMScheduler` with eta = 0 (deterministic after the initial noise;
  Song et al. 2021);
- "dpm": `DPMSolverMultistepScheduler`, DPM-Solver++ of order 2 (Lu et al. 2022),
  deterministic, its clip being `thresholding` with `sample_max_value` = 1.

With K' < K the steps are "trailing" (K' steps from the noisiest, t = K - 1).
DDPM and DDIM step by a closed form whose coefficients are computed once, from
the scheduler itself (`_step_coefficients`, `_ddim_coefficients`); DPM-Solver's
multistep update mixes the last two clean estimates, so its batch is stepped by
a fresh scheduler's own `step` (`_dpm_loop`). At K' = K, "ddpm" is the
paper's sampler bit for bit.

Action normalisation (the only place it is defined)
---------------------------------------------------
A trajectory is given to the kit as T cumulative positions in the agent frame
(x forward, y left, metres; waypoint 0 is the first future position, ~10 cm
ahead for the expert), which is what `FloVerseEnv` takes as its action. The
network sees the **per-step displacements** instead, d_i = p_i - p_{i-1}
(p_{-1} = the agent, 0), divided by `step_scale` (metres) and clipped to [-1, 1]:

    normalize_actions(p)  = clip(diff(p, prepend=0) / step_scale, -1, 1)
    unnormalize_actions(a) = cumsum(a * step_scale)

Expert waypoints are 0.10 m apart, so with the default step_scale = 0.125 m
every expert displacement lies inside [-0.8, 0.8] and the clip of samples to
[-1, 1] bounds one step of a sampled trajectory to 0.125 m per axis. (The
released code min-max normalises the deltas by dataset statistics; a fixed
physical scale is the same for every dataset and can be read in metres.)
"""
from __future__ import annotations

from typing import Callable

import torch

from .. import validate

STEP_SCALE = 0.125   # metres per unit of a normalised displacement (see the module docstring)
SAMPLERS = ("ddpm", "ddim", "dpm")   # see the module docstring


def sampler_steps(sampler: str, denoise_steps: int | None, trained_steps: int) -> int:
    """The number of reverse steps K' for `sampler` ("ddpm" | "ddim" | "dpm"): `denoise_steps`, or the
    trained steps K when None; a ValueError names the allowed values (1 <= K' <= K)."""
    validate.check_choice("sampler", sampler, SAMPLERS)
    if denoise_steps is None:
        return int(trained_steps)
    return validate.positive_int("denoise_steps", denoise_steps, maximum=int(trained_steps))


def normalize_actions(positions: torch.Tensor, step_scale: float = STEP_SCALE) -> torch.Tensor:
    """(..., T, 2) cumulative agent-frame positions (m) -> (..., T, 2) normalised displacements in [-1, 1]."""
    deltas = torch.diff(positions, dim=-2, prepend=torch.zeros_like(positions[..., :1, :]))
    return (deltas / step_scale).clamp(-1.0, 1.0)


def unnormalize_actions(actions: torch.Tensor, step_scale: float = STEP_SCALE) -> torch.Tensor:
    """(..., T, 2) normalised displacements -> (..., T, 2) cumulative agent-frame positions (m)."""
    return torch.cumsum(actions * step_scale, dim=-2)


class TrajectoryDiffusion:
    """A thin wrapper on `diffusers.DDPMScheduler`: noising for training, batched sampling for inference.

    num_steps: K, the diffusion steps (10 in the paper's code); horizon: T; action_dim: 2.
    """

    def __init__(self, num_steps: int = 10, horizon: int = 16, action_dim: int = 2):
        from diffusers import DDPMScheduler

        if num_steps < 1 or horizon < 1:
            raise ValueError(f"num_steps and horizon must be >= 1, got {num_steps}, {horizon}")
        self.num_steps, self.horizon, self.action_dim = int(num_steps), int(horizon), int(action_dim)
        self.scheduler = DDPMScheduler(num_train_timesteps=self.num_steps, beta_schedule="squaredcos_cap_v2",
                                       clip_sample=True, clip_sample_range=1.0, prediction_type="epsilon")
        self.alphas_cumprod = self.scheduler.alphas_cumprod.clone()      # (K,) abar_k, float32
        self.scheduler.set_timesteps(self.num_steps)
        self.timesteps = self.scheduler.timesteps.clone()                 # (K,) long, K-1 .. 0
        self._steps = [_step_coefficients(self.scheduler, int(k)) for k in self.timesteps]
        self._plans = {("ddpm", self.num_steps): (self.timesteps, self._steps)}

    def plan(self, sampler: str = "ddpm", denoise_steps: int | None = None) -> tuple:
        """(timesteps (K',) long, from the noisiest down, the steps' precomputed coefficients or None for
        "dpm") of `sampler` in `denoise_steps` K' steps (None: the trained K); computed once per setting."""
        k = sampler_steps(sampler, denoise_steps, self.num_steps)
        if (sampler, k) not in self._plans:
            sched = self._scheduler(sampler, k)
            ts = sched.timesteps.clone()
            coef = (None if sampler == "dpm" else
                    [(_step_coefficients if sampler == "ddpm" else _ddim_coefficients)(sched, int(t)) for t in ts])
            self._plans[(sampler, k)] = (ts, coef)
        return self._plans[(sampler, k)]

    def _scheduler(self, sampler: str, k: int):
        """A fresh `diffusers` scheduler of `sampler` on this schedule, set to k trailing steps."""
        import diffusers

        common = dict(num_train_timesteps=self.num_steps, beta_schedule="squaredcos_cap_v2",
                      prediction_type="epsilon", timestep_spacing="trailing")
        if sampler == "ddpm":
            sched = diffusers.DDPMScheduler(clip_sample=True, clip_sample_range=1.0, **common)
        elif sampler == "ddim":
            sched = diffusers.DDIMScheduler(clip_sample=True, clip_sample_range=1.0, set_alpha_to_one=True, **common)
        else:
            sched = diffusers.DPMSolverMultistepScheduler(thresholding=True, sample_max_value=1.0, solver_order=2,
                                                          algorithm_type="dpmsolver++", **common)
        sched.set_timesteps(k)
        return sched

    def random_timesteps(self, n: int, generator: torch.Generator | None = None, device="cpu") -> torch.Tensor:
        """(n,) long steps drawn uniformly from [0, K)."""
        return torch.randint(0, self.num_steps, (n,), generator=generator).to(device)

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise. x0, noise (B, T, D); t (B,) long -> (B, T, D)."""
        abar = self.alphas_cumprod.to(x0.device)[t].view(-1, *([1] * (x0.dim() - 1)))
        return abar.sqrt() * x0 + (1 - abar).sqrt() * noise

    def x0_from_eps(self, x_t: torch.Tensor, eps: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The one-step clean estimate x0 = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t), differentiable.

        x_t, eps (B, T, D); t (B,) long -> (B, T, D), not clipped (the refiner's collision loss reads it).
        """
        abar = self.alphas_cumprod.to(x_t.device)[t].view(-1, *([1] * (x_t.dim() - 1)))
        return (x_t - (1 - abar).sqrt() * eps) / abar.sqrt()

    @torch.no_grad()
    def sample(self, model_fn: Callable, cond: torch.Tensor, n: int,
               generator: torch.Generator | None = None, return_steps: bool = False,
               sampler: str = "ddpm", denoise_steps: int | None = None):
        """Draw n trajectories in one batch by the K' reverse steps of `sampler` (see `plan`).

        model_fn(x_t (n, T, D), t () long, the step shared by all n, cond (1 or n, C)) -> eps (n, T, D).
        cond: (C,) or (1, C), shared by the n samples (passed to model_fn as one row, which the U-Net
        broadcasts), or (n, C). generator: a CPU torch.Generator for
        the initial noise and every step's noise (the result is then reproducible).
        Returns (n, T, D) normalised actions in [-1, 1]; with return_steps also the list of
        the K' + 1 intermediate x_t, from pure noise to the result.
        """
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        cond = cond.reshape(1, -1) if cond.dim() == 1 else cond
        if cond.shape[0] not in (1, n):
            raise ValueError(f"cond must have 1 or n={n} rows, got {cond.shape[0]}")
        device = cond.device
        steps = []
        timesteps = self.plan(sampler, denoise_steps)[0]

        def eps_fn(x, i):
            steps.append(x)
            return model_fn(x, torch.tensor(int(timesteps[i]), dtype=torch.long, device=device), cond)

        x = self.sample_groups(eps_fn, n, [generator], device, sampler, denoise_steps)
        steps.append(x)
        return (x, steps) if return_steps else x

    @torch.no_grad()
    def sample_groups(self, eps_fn: Callable, n: int, generators: list, device="cpu",
                      sampler: str = "ddpm", denoise_steps: int | None = None) -> torch.Tensor:
        """G groups of n trajectories denoised together: (G * n, T, D) normalised actions, group g in rows
        g n .. (g + 1) n - 1.

        eps_fn(x_t (G n, T, D), i) -> eps (G n, T, D) at the i-th of `plan(sampler, denoise_steps)`'s
        timesteps (`timesteps` at the defaults). generators: G CPU
        generators (None: torch's global one); group g's initial and per-step noise come from its own, in
        the order a one-group call draws them, so a group's samples do not depend on the other groups.
        The reverse step is `diffusers.DDPMScheduler.step` with its coefficients computed once (at
        construction, from the scheduler itself: `_step_coefficients`), the same arithmetic in the same order;
        "ddim" likewise (`_ddim_coefficients`, no noise after the initial one at eta = 0); "dpm" steps the
        whole batch with a fresh `DPMSolverMultistepScheduler.step` (`_dpm_loop`).
        """
        if n < 1 or not generators:
            raise ValueError(f"need n >= 1 and at least one generator, got n={n}, {len(generators)} generators")
        shape = (n, self.horizon, self.action_dim)
        timesteps, coefficients = self.plan(sampler, denoise_steps)
        x = torch.cat([torch.randn(shape, generator=g) for g in generators]).to(device)   # (G n, T, D) x_K
        if sampler == "dpm":
            return _dpm_loop(self._scheduler(sampler, len(timesteps)), eps_fn, x)
        for i, coef in enumerate(coefficients):
            eps = eps_fn(x, i)
            x = reverse_step(x, eps, coef, sampler)
            sigma = coef[4]
            if sigma is not None:
                noise = torch.cat([torch.randn(shape, generator=g, dtype=eps.dtype) for g in generators])
                x = x + sigma * noise.to(device)
        return x


def reverse_step(x: torch.Tensor, eps: torch.Tensor, coef: tuple, sampler: str = "ddpm") -> torch.Tensor:
    """One reverse step without its noise: x_t (B, T, D) and the predicted eps (B, T, D) -> the mean of x_prev.

    coef: one entry of `TrajectoryDiffusion.plan(sampler, K')[1]`. The clean estimate is clipped to [-1, 1]
    (`clip_sample`); DDPM mixes it with x_t, DDIM (eta 0) with eps. Differentiable (`train.distill` trains
    through it); the arithmetic of `diffusers`' step, in its order.
    """
    sqrt_beta, sqrt_alpha, c_x0, c_x, _ = coef
    x0 = ((x - sqrt_beta * eps) / sqrt_alpha).clamp(-1.0, 1.0)              # clip_sample, range 1
    return c_x0 * x0 + c_x * (x if sampler == "ddpm" else eps)              # DDIM: x_prev from x0 and eps


def _step_coefficients(sched, t: int) -> tuple:
    """The numbers `DDPMScheduler.step` computes for step t (epsilon prediction, fixed_small variance):
    (sqrt(1 - abar_t), sqrt(abar_t), coefficient of the clipped x0, of x_t, noise std or None at t = 0),
    as 0-d float32 tensors computed by the scheduler's own expressions."""
    if sched.config.prediction_type != "epsilon" or sched.config.thresholding or sched.variance_type != "fixed_small":
        raise ValueError("the precomputed reverse step covers epsilon prediction with fixed_small variance only")
    prev_t = sched.previous_timestep(t)
    alpha_prod_t = sched.alphas_cumprod[t]
    alpha_prod_t_prev = sched.alphas_cumprod[prev_t] if prev_t >= 0 else sched.one
    beta_prod_t = 1 - alpha_prod_t
    beta_prod_t_prev = 1 - alpha_prod_t_prev
    current_alpha_t = alpha_prod_t / alpha_prod_t_prev
    current_beta_t = 1 - current_alpha_t
    c_x0 = (alpha_prod_t_prev ** (0.5) * current_beta_t) / beta_prod_t
    c_x = current_alpha_t ** (0.5) * beta_prod_t_prev / beta_prod_t
    sigma = sched._get_variance(t) ** 0.5 if t > 0 else None
    return beta_prod_t ** (0.5), alpha_prod_t ** (0.5), c_x0, c_x, sigma


def _ddim_coefficients(sched, t: int) -> tuple:
    """The numbers `DDIMScheduler.step` computes for step t at eta = 0 (epsilon prediction, clipped x0):
    (sqrt(1 - abar_t), sqrt(abar_t), coefficient of the clipped x0, of eps, None: no noise), as 0-d float32
    tensors by the scheduler's own expressions; x_prev = sqrt(abar_prev) x0 + sqrt(1 - abar_prev) eps, with
    the scheduler's previous step t - K // K' (abar = 1 past the last). Where K' does not divide K (K' = 3 of
    10: trailing steps 9, 6, 2) that previous step is not always the next one sampled (6 -> 3, then the network
    is asked at t = 2): the scheduler's own arithmetic, kept so that the kit's DDIM is `diffusers`' DDIM."""
    if sched.config.prediction_type != "epsilon" or sched.config.thresholding:
        raise ValueError("the precomputed DDIM step covers epsilon prediction without thresholding only")
    prev_t = t - sched.config.num_train_timesteps // sched.num_inference_steps
    alpha_prod_t = sched.alphas_cumprod[t]
    alpha_prod_t_prev = sched.alphas_cumprod[prev_t] if prev_t >= 0 else sched.final_alpha_cumprod
    beta_prod_t = 1 - alpha_prod_t
    return beta_prod_t ** (0.5), alpha_prod_t ** (0.5), alpha_prod_t_prev ** (0.5), (1 - alpha_prod_t_prev) ** (0.5), None


def _dpm_loop(sched, eps_fn: Callable, x: torch.Tensor) -> torch.Tensor:
    """DPM-Solver++ by the scheduler's own `step` on the whole batch x (B, T, D); deterministic, and each row's
    update reads only that row, so a group's samples do not depend on the others. Returns (B, T, D) in [-1, 1]
    (the last step returns the clipped clean estimate)."""
    for i, t in enumerate(sched.timesteps):
        x = sched.step(eps_fn(x, i), t, x).prev_sample
    return x
