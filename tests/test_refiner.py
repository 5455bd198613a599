"""The refiner (paper §5.2): condition, loss terms, the collision gradient, sampling shapes, determinism."""
import numpy as np
import pytest
import torch

from floverse_lite.models.diffusion import normalize_actions
from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner
from floverse_lite.models.sdf import collision_loss, read_sdf, signed_distance


def straight(B, step=0.1, T=16):
    x = step * torch.arange(1, T + 1, dtype=torch.float32)
    return torch.stack([x, torch.zeros(T)], -1).expand(B, T, 2).clone()


def blocked_sdf(B, g):
    occ = np.ones((B, *g.shape), np.float32)
    occ[:, 8:11, 23:27] = 0                      # a box on the straight line, 0.8-1.1 m ahead
    return signed_distance(occ, g)


def test_config_round_trip_and_condition_shape():
    cfg = RefinerConfig()
    assert RefinerConfig.from_dict(cfg.to_dict()) == cfg
    torch.manual_seed(0)
    r = TrajectoryRefiner(RefinerConfig(down_dims=(16, 32), embed_dim=32))
    sdf = blocked_sdf(1, r.grid)
    c = r.condition(straight(4), sdf)
    assert c.shape == (4, r.cond_dim) == (4, 32 + 80)
    # the probe sees the box: tanh(rho) of the straight line's waypoints near 0.8-1.1 m is ~0
    probe = c[0, 32 + 32:].view(16, 3)
    assert probe[8, 0].abs() < 0.05 and probe[2, 0] > 0.4
    with pytest.raises(ValueError):
        r.condition(straight(4), blocked_sdf(3, r.grid))


def test_loss_terms_and_collision_gradient_reach_the_unet():
    torch.manual_seed(0)
    r = TrajectoryRefiner(RefinerConfig(down_dims=(16, 32), embed_dim=32))
    sdf = blocked_sdf(6, r.grid)
    target, coarse = straight(6), straight(6)
    out = r.loss(target, coarse, sdf, generator=torch.Generator().manual_seed(1))
    assert set(out) == {"loss", "noise", "collision"}
    assert out["loss"].item() == pytest.approx(out["noise"].item() + 0.1 * out["collision"].item(), rel=1e-5)
    assert 0 < out["collision"].item() <= 1
    # The collision term alone has a gradient on the U-Net (through eps_pred and x0_hat).
    r.zero_grad()
    g = torch.Generator().manual_seed(1)
    cfg = r.config
    x0 = normalize_actions(target)
    noise = torch.randn(x0.shape, generator=g)
    t = torch.full((6,), 3, dtype=torch.long)
    x_t = r.diffusion.add_noise(x0, noise, t)
    eps = r.unet(x_t, t, r.condition(coarse, sdf))
    from floverse_lite.models.diffusion import unnormalize_actions
    rho = read_sdf(sdf, unnormalize_actions(r.diffusion.x0_from_eps(x_t, eps, t)), r.grid)
    collision_loss(rho, cfg.lam).mean().backward()
    grads = [p.grad for p in r.unet.parameters() if p.grad is not None]
    assert grads and sum(float(gr.abs().sum()) for gr in grads) > 0
    with pytest.raises(ValueError):
        r.loss(target[:, :8], coarse[:, :8], sdf)


def test_refine_shapes_one_shared_map_and_determinism():
    torch.manual_seed(0)
    r = TrajectoryRefiner(RefinerConfig(down_dims=(16, 32), embed_dim=32)).eval()
    sdf = blocked_sdf(1, r.grid)
    a = r.refine(straight(5), sdf, torch.Generator().manual_seed(3))
    b = r.refine(straight(5), sdf, torch.Generator().manual_seed(3))
    assert a.shape == (5, 16, 2) and torch.equal(a, b)
    # clipped normalised steps bound every step to 0.125 m per axis
    steps = torch.diff(a, dim=1, prepend=torch.zeros(5, 1, 2))
    assert steps.abs().max() <= 0.125 + 1e-5


def test_sdf_from_depth_of_an_empty_floor_has_no_obstacle():
    from floverse_lite.sim.simulator import pixel_rays
    r = TrajectoryRefiner(RefinerConfig(down_dims=(16, 32), embed_dim=32))
    cam = r.camera
    up = pixel_rays(cam)[..., 2]
    depth = np.where(up < -1e-9, cam.camera_height / np.maximum(-up, 1e-9), cam.far).clip(max=cam.far)
    sdf = r.sdf_from_depth(depth.astype(np.float32))
    assert sdf.shape == (1, 20, 50) and torch.all(sdf == sdf.max())


def test_refine_frame_returns_numpy_and_the_frames_sdf():
    from floverse_lite.sim.simulator import pixel_rays
    torch.manual_seed(0)
    r = TrajectoryRefiner(RefinerConfig(down_dims=(16, 32), embed_dim=32)).eval()
    cam = r.camera
    up = pixel_rays(cam)[..., 2]
    depth = np.where(up < -1e-9, cam.camera_height / np.maximum(-up, 1e-9), cam.far).clip(max=cam.far)
    out, loc = r.refine_frame(straight(3).numpy(), depth.astype(np.float32), torch.Generator().manual_seed(0))
    assert out.shape == (3, 16, 2) and out.dtype == np.float64
    assert loc.values.shape == (20, 50) and loc.clearance(out).shape == (3, 16)
