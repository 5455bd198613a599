"""Samplers and denoising steps as options: DDPM at the trained steps is the paper's sampler bit for bit,
DDIM and DPM-Solver at K' steps are their `diffusers` schedulers' own loops, the choice is validated and
travels from the protocol to the policy."""
from dataclasses import replace

import pytest
import torch

from floverse_lite.models.diffusion import SAMPLERS, TrajectoryDiffusion, sampler_steps
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner

TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return ThreeDiffPlanner(PlannerConfig(**TINY)).eval()


def _reference_loop(diff, sampler, k, model_fn, cond, n, g):
    """The scheduler's own reverse loop: `diffusers` step at every step, on the same initial noise."""
    sched = diff._scheduler(sampler, k)
    x = torch.randn((n, diff.horizon, diff.action_dim), generator=g)
    for t in sched.timesteps:
        eps = model_fn(x, torch.tensor(int(t), dtype=torch.long), cond)
        kw = {"eta": 0.0} if sampler == "ddim" else {"generator": g} if sampler == "ddpm" else {}
        x = sched.step(eps, int(t), x, **kw).prev_sample
    return x


def test_ddpm_at_the_trained_steps_is_todays_sampler_bit_for_bit(net):
    diff, cond = net.diffusion, torch.randn(1, net.config.cond_dim)
    today = diff.sample(net.unet, cond, 5, torch.Generator().manual_seed(3))
    for kw in ({}, {"sampler": "ddpm"}, {"sampler": "ddpm", "denoise_steps": 10}):
        assert torch.equal(diff.sample(net.unet, cond, 5, torch.Generator().manual_seed(3), **kw), today)
    assert diff.plan("ddpm", 10)[0].tolist() == list(range(9, -1, -1))
    # and DDPM's own scheduler loop (the one the kit's precomputed step replaces) gives it too
    ref = _reference_loop(diff, "ddpm", 10, net.unet, cond, 5, torch.Generator().manual_seed(3))
    assert torch.allclose(ref, today, atol=1e-6)


@pytest.mark.parametrize("sampler,k", [("ddim", 10), ("ddim", 5), ("ddim", 3), ("ddim", 2), ("dpm", 5),
                                       ("dpm", 3), ("dpm", 2), ("ddpm", 3)])
def test_fewer_steps_match_the_schedulers_own_loop(net, sampler, k):
    diff, cond = net.diffusion, torch.randn(1, net.config.cond_dim)
    calls = []

    def fn(x, t, c):
        calls.append(int(t))
        return net.unet(x, t, c)

    out = diff.sample(fn, cond, 6, torch.Generator().manual_seed(1), sampler=sampler, denoise_steps=k)
    assert len(calls) == k and calls[0] == 9                       # K' network calls, from the noisiest step
    ref = _reference_loop(diff, sampler, k, net.unet, cond, 6, torch.Generator().manual_seed(1))
    assert torch.allclose(out, ref, atol=1e-5), (out - ref).abs().max()
    assert out.abs().max() <= 1.0


def test_ddim_differs_from_ddpm_and_is_deterministic_after_the_noise(net):
    diff, cond = net.diffusion, torch.randn(1, net.config.cond_dim)
    a = diff.sample(net.unet, cond, 4, torch.Generator().manual_seed(2), sampler="ddim", denoise_steps=3)
    ddpm = diff.sample(net.unet, cond, 4, torch.Generator().manual_seed(2))
    assert not torch.allclose(a, ddpm)
    g = torch.Generator().manual_seed(2)
    x = torch.randn((4, diff.horizon, diff.action_dim), generator=g)   # the same initial noise, no other draw
    steps = diff.sample(net.unet, cond, 4, torch.Generator().manual_seed(2), sampler="ddim", denoise_steps=3,
                        return_steps=True)[1]
    assert torch.equal(steps[0], x) and len(steps) == 4


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_batched_groups_sample_what_each_condition_samples_alone(net, sampler):
    cond = torch.randn(3, net.config.cond_dim)
    batch = net.sample_actions_batch(cond, 4, [torch.Generator().manual_seed(s) for s in range(3)],
                                     sampler=sampler, denoise_steps=3)
    for g in range(3):
        alone = net.sample_actions(cond[g:g + 1], 4, torch.Generator().manual_seed(g), sampler=sampler,
                                   denoise_steps=3)
        assert torch.allclose(batch[g], alone, atol=1e-5)


def test_sampler_steps_validates_with_the_allowed_values():
    assert sampler_steps("ddim", None, 10) == 10 and sampler_steps("dpm", 2, 10) == 2
    with pytest.raises(ValueError, match=r"sampler must be one of 'ddpm', 'ddim', 'dpm'.*did you mean 'ddim'"):
        sampler_steps("dim", 3, 10)
    for bad in (0, 11, 2.5, True):
        with pytest.raises(ValueError, match="denoise_steps must be"):
            sampler_steps("ddim", bad, 10)
    with pytest.raises(ValueError, match="between 1 and 10"):
        TrajectoryDiffusion(10).sample(lambda x, t, c: x, torch.zeros(3), 2, sampler="ddim", denoise_steps=12)


def test_the_choice_is_a_protocol_setting_and_an_option():
    from floverse_lite.cli import common
    from floverse_lite.evaluation import protocol
    from floverse_lite.evaluation.protocol import ProtocolConfig
    from floverse_lite.evaluation.tables import label
    from floverse_lite.experiments.commands import EvalRun, evaluate_argv
    from floverse_lite.evaluation.runner import EvalConfig

    assert common.SAMPLERS == protocol.SAMPLERS == SAMPLERS
    assert "sampler" not in ProtocolConfig().paper_sampling().labels()   # the paper's records carry no sampler
    kit = ProtocolConfig().labels()
    assert "sampler" not in kit and kit["n_samples"] == 16                  # the kit's default: 16 samples, DDPM
    p = ProtocolConfig(sampler="ddim", denoise_steps=3)
    assert p.labels()["sampler"] == "ddim" and p.labels()["denoise_steps"] == 3
    assert label("ThreeDiff", {"labels": p.labels()}) == "ThreeDiff (DDIM, 3 steps, 16 samples)"
    assert label("ThreeDiff", {"labels": p.paper_sampling().labels()}) == "ThreeDiff"
    argv = evaluate_argv(EvalRun("a.pt", "scenes", "out", EvalConfig(protocol=p)))
    assert argv[argv.index("--sampler") + 1] == "ddim" and argv[argv.index("--denoise-steps") + 1] == "3"
    import argparse
    ap = argparse.ArgumentParser()
    common.add_protocol(ap)
    args = ap.parse_args(["--sampler", "dpm", "--denoise-steps", "2"])
    got = common.protocol_from_args(args)
    assert (got.sampler, got.denoise_steps) == ("dpm", 2)
    got = common.protocol_from_args(ap.parse_args([]))
    assert (got.sampler, got.denoise_steps, got.n_samples) == ("ddpm", None, 16)      # the kit's default
    got = common.protocol_from_args(ap.parse_args(["--samples", "30"]))
    assert got == ProtocolConfig().paper_sampling()                                   # the paper's
    got = common.protocol_from_args(ap.parse_args(["--sampler", "ddim"]))
    assert (got.sampler, got.denoise_steps, got.n_samples) == ("ddim", 5, 16)         # its own steps
    got = common.protocol_from_args(ap.parse_args(["--denoise-steps", "3"]))
    assert (got.sampler, got.denoise_steps) == ("ddpm", 3)
    for q in (ProtocolConfig(), ProtocolConfig().paper_sampling(), ProtocolConfig(sampler="ddpm", denoise_steps=4),
              ProtocolConfig(sampler="dpm", denoise_steps=5), ProtocolConfig(denoise_steps=2),
              ProtocolConfig(n_samples=30),
              ProtocolConfig(sampler="ddim", denoise_steps=10, n_samples=8)):
        line = evaluate_argv(EvalRun("a.pt", "scenes", "out", EvalConfig(protocol=q)))[3:]
        ev = argparse.ArgumentParser()
        common.add_protocol(ev, conditions=True)
        back = common.protocol_from_args(ev.parse_known_args(line)[0])
        assert (back.sampler, back.denoise_steps, back.n_samples) == (q.sampler, q.denoise_steps, q.n_samples), line
    with pytest.raises(ValueError, match="denoise_steps=None"):
        evaluate_argv(EvalRun("a.pt", "scenes", "out", EvalConfig(protocol=ProtocolConfig(sampler="ddim",
                                                                                          denoise_steps=None))))


def test_learned_agent_passes_its_protocols_sampler():
    import numpy as np
    from floverse_lite.evaluation.learned import LearnedAgent
    from floverse_lite.evaluation.protocol import ProtocolConfig

    seen = []

    class Fake:
        def reset(self, task):
            return object()

        def sample_batch(self, states, frames, n, generators, refine, **kw):
            seen.append(kw)
            return np.zeros((len(states), n, 16, 2))

    obs = {"rgb": None, "depth": None, "pose": np.zeros(3)}
    for p, want in ((ProtocolConfig(n_samples=2).paper_sampling(), {}),
                    (ProtocolConfig(n_samples=2, sampler="ddim", denoise_steps=3),
                     {"sampler": "ddim", "denoise_steps": 3})):
        a = LearnedAgent(Fake(), p)
        a.reset(None)
        a.act(obs)
        assert seen[-1] == want


def test_a_run_recorded_before_the_sampler_fields_counts_as_ddpm(tmp_path):
    import json

    from floverse_lite.evaluation.protocol import ADDED_DEFAULTS, ProtocolConfig
    from floverse_lite.provenance import RunMismatch, check_manifest

    paper = ProtocolConfig().paper_sampling()
    old = {"config": {"protocol": {k: v for k, v in paper.to_json().items() if k not in ADDED_DEFAULTS}}}
    path = tmp_path / "run.json"
    path.write_text(json.dumps(old))
    defaults = {f"config.protocol.{k}": v for k, v in ADDED_DEFAULTS.items()}
    check_manifest(path, {"config": {"protocol": paper.to_json()}}, True, defaults=defaults)
    with pytest.raises(RunMismatch, match=r"config.protocol.sampler: 'ddpm' -> 'ddim'"):
        check_manifest(path, {"config": {"protocol": replace(paper, sampler="ddim").to_json()}}, True,
                       defaults=defaults)


def test_a_classical_run_is_not_labelled_with_a_sampling_it_never_draws():
    from floverse_lite.evaluation.runner import EvalConfig, _labels
    from floverse_lite.evaluation.tables import label

    cfg = EvalConfig()
    assert not {"sampler", "denoise_steps", "n_samples"} & set(_labels("astar-plan-depth", cfg))
    assert label("A* on plan + depth", {"labels": _labels("astar-plan-depth", cfg)}) == "A* on plan + depth"
    learned = _labels(lambda: None, cfg)                      # a learned agent's factory: its sampling is labelled
    assert learned["n_samples"] == 16 and "sampler" not in learned
