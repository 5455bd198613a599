"""The conditional 1-D U-Net and the DDPM wrapper (paper §5.1)."""
import pytest
import torch

from floverse_lite.models.diffusion import (STEP_SCALE, TrajectoryDiffusion, normalize_actions,
                                            unnormalize_actions)
from floverse_lite.models.unet import ConditionalUnet1D


def test_unet_shapes_and_conditioning():
    torch.manual_seed(0)
    net = ConditionalUnet1D(input_dim=2, global_cond_dim=32, down_dims=(16, 32, 64), n_groups=8)
    x = torch.randn(3, 16, 2)
    c = torch.randn(3, 32)
    out = net(x, torch.tensor([0, 4, 9]), c)
    assert out.shape == (3, 16, 2)
    assert net(x, 4, c).shape == (3, 16, 2)                       # a scalar step
    # the condition and the step change the output (FiLM is wired in)
    assert not torch.allclose(out, net(x, torch.tensor([0, 4, 9]), c + 1.0))
    assert not torch.allclose(out, net(x, torch.tensor([1, 5, 8]), c))
    # samples of a batch are independent
    assert torch.allclose(net(x[:1], torch.tensor([0]), c[:1]), out[:1], atol=1e-5)


def test_unet_bad_shapes():
    net = ConditionalUnet1D(2, 8, down_dims=(8, 16, 32))
    with pytest.raises(ValueError, match="divisible"):
        net(torch.randn(1, 15, 2), 0, torch.randn(1, 8))
    with pytest.raises(ValueError, match="global_cond"):
        net(torch.randn(1, 16, 2), 0, torch.randn(1, 9))
    with pytest.raises(ValueError, match="n_groups"):
        ConditionalUnet1D(2, 8, down_dims=(12, 16))


def test_unet_learns_to_denoise():
    """A few hundred steps on one fixed trajectory bring the epsilon loss well below 1 (the loss of eps = 0)."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    diff = TrajectoryDiffusion()
    net = ConditionalUnet1D(2, 4, down_dims=(16, 32), n_groups=4)
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3)
    x0 = normalize_actions(torch.stack([torch.linspace(0.1, 1.6, 16), torch.zeros(16)], -1))[None].repeat(32, 1, 1)
    losses = []
    for _ in range(150):
        noise = torch.randn(x0.shape, generator=g)
        t = diff.random_timesteps(32, g)
        loss = torch.nn.functional.mse_loss(net(diff.add_noise(x0, noise, t), t, torch.zeros(32, 4)), noise)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert sum(losses[-20:]) / 20 < 0.3


def test_normalisation_round_trip():
    p = torch.cumsum(torch.full((2, 16, 2), 0.07), dim=-2)
    a = normalize_actions(p)
    assert a.shape == p.shape and torch.allclose(a, torch.full_like(a, 0.07 / STEP_SCALE))
    assert torch.allclose(unnormalize_actions(a), p, atol=1e-6)
    assert normalize_actions(torch.tensor([[[5.0, -5.0]]])).tolist() == [[[1.0, -1.0]]]   # clipped


def test_noising_and_x0_estimate():
    diff = TrajectoryDiffusion(num_steps=10)
    abar = diff.alphas_cumprod
    assert abar.shape == (10,) and bool((abar[1:] < abar[:-1]).all()) and abar[-1] < 1e-3   # cosine schedule
    g = torch.Generator().manual_seed(1)
    x0, noise = torch.rand(4, 16, 2, generator=g) * 2 - 1, torch.randn(4, 16, 2, generator=g)
    t = torch.tensor([0, 3, 6, 9])
    xt = diff.add_noise(x0, noise, t)
    assert torch.allclose(diff.x0_from_eps(xt, noise, t), x0, atol=1e-3)
    assert torch.allclose(diff.add_noise(x0, noise, t)[0], abar[0].sqrt() * x0[0] + (1 - abar[0]).sqrt() * noise[0])


def test_sampling_is_seeded_and_clipped():
    diff = TrajectoryDiffusion()
    fn = lambda x, t, c: 0.5 * x + c[:, :1, None]   # noqa: E731 - any eps model
    c = torch.zeros(3)
    a = diff.sample(fn, c, 7, torch.Generator().manual_seed(5))
    b = diff.sample(fn, c, 7, torch.Generator().manual_seed(5))
    assert a.shape == (7, 16, 2) and torch.equal(a, b)
    assert a.abs().max() <= 1.0
    out, steps = diff.sample(fn, c, 2, torch.Generator().manual_seed(0), return_steps=True)
    assert len(steps) == 11
    # the perfect eps model of a fixed x0 recovers it
    x0 = torch.full((16, 2), 0.3)

    def oracle(x, t, cond):
        abar = diff.alphas_cumprod[t].view(-1, 1, 1)
        return (x - abar.sqrt() * x0) / (1 - abar).sqrt()

    assert torch.allclose(diff.sample(oracle, c, 4, torch.Generator().manual_seed(0)), x0.expand(4, -1, -1),
                          atol=1e-3)


def test_mish_matches_torch():
    from floverse_lite.models.unet import Mish

    x = torch.linspace(-30, 30, 2001)
    assert torch.allclose(Mish()(x), torch.nn.functional.mish(x), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("blocks", [1, 2])
def test_shared_condition_equals_repeated_rows(blocks):
    """One condition row and a scalar step (all samples of a planner step) give what n repeated rows give, within
    fp32 rounding: the two batch layouts may sum in another order (measured up to 2.3e-6 on outputs of about 1.4
    with oneDNN held to SSE4.1), so the tolerance scales with the outputs' magnitude."""
    torch.manual_seed(0)
    net = ConditionalUnet1D(2, 8, down_dims=(8, 16, 32), blocks=blocks).eval()
    x, c = torch.randn(5, 16, 2), torch.randn(1, 8)
    with torch.no_grad():
        shared = net(x, torch.tensor(3), c)
        repeated = net(x, torch.full((5,), 3), c.expand(5, -1))
    torch.testing.assert_close(shared, repeated, rtol=1e-5, atol=1e-5 * float(repeated.abs().max()))


def test_one_block_unet_is_smaller():
    two = ConditionalUnet1D(2, 8, down_dims=(8, 16, 32), blocks=2)
    one = ConditionalUnet1D(2, 8, down_dims=(8, 16, 32), blocks=1)
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert count(one) < 0.7 * count(two)
    assert one(torch.randn(2, 16, 2), 0, torch.randn(2, 8)).shape == (2, 16, 2)
    with pytest.raises(ValueError, match="blocks"):
        ConditionalUnet1D(2, 8, blocks=3)
