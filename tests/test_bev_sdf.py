"""Depth -> BEV occupancy -> SDF -> collision loss (paper §5.2): one grid convention, per-sample SDFs."""
import math

import numpy as np
import pytest
import torch

from floverse_lite.geometry.frames import to_world_frame
from floverse_lite.geometry.sceneio import Part, Scene
from floverse_lite.models.bev import BEVGrid, depth_points, occupancy, view_mask
from floverse_lite.models.sdf import SDFEncoder, collision_loss, read_sdf, signed_distance
from floverse_lite.sim.simulator import SimConfig, Simulator, pixel_rays

CFG = SimConfig()


def floor_depth(cfg=CFG):
    """(H, W) z-depth of an empty world with an infinite floor: far above the horizon."""
    rays = pixel_rays(cfg)
    up = rays[..., 2]
    with np.errstate(divide="ignore"):
        d = np.where(up < -1e-9, cfg.camera_height / -up, cfg.far)
    return np.minimum(d, cfg.far).astype(np.float32)


def with_post(depth, x, y, half=0.04, z=(0.3, 0.8), cfg=CFG):
    """Put a thin vertical post face at x metres ahead, covering y +- half and heights z (above floor)."""
    rays = pixel_rays(cfg)
    yy, zz = x * rays[..., 1], cfg.camera_height + x * rays[..., 2]
    sel = (np.abs(yy - y) <= half) & (zz >= z[0]) & (zz <= z[1]) & (x < depth)
    out = depth.copy()
    out[sel] = x
    assert sel.sum() > 0
    return out


def test_grid_convention_centres_and_normalized_coordinates():
    g = BEVGrid()
    assert g.shape == (20, 50) and g.half_width == pytest.approx(2.5) and g.x1 == pytest.approx(2.0)
    assert BEVGrid.released().shape == (40, 50)
    # Row 0 is nearest the agent, column 0 the leftmost (largest y).
    np.testing.assert_allclose(g.centre(0, 0), [0.05, 2.45])
    np.testing.assert_allclose(g.centre(19, 49), [1.95, -2.45])
    r, c = g.cell_of(np.array([[0.05, 2.45], [1.05, 0.35], [1.05, -0.35], [-0.01, 0.0]]))
    assert r.tolist() == [0, 10, 10, -1] and c.tolist() == [0, 21, 28, 25]
    # grid_sample coordinates of cell centres are the pixel centres of align_corners=False.
    xy = torch.tensor(g.centre(np.array([0, 10, 19]), np.array([0, 21, 49])))
    n = g.normalized(xy)
    np.testing.assert_allclose(n[:, 0], [-1 + 1 / 50, -1 + 43 / 50, 1 - 1 / 50], atol=1e-6)
    np.testing.assert_allclose(n[:, 1], [-1 + 1 / 20, -1 + 21 / 20, 1 - 1 / 20], atol=1e-6)
    with pytest.raises(ValueError):
        BEVGrid(rows=1)


def test_empty_floor_is_all_free_and_view_mask_is_the_wedge():
    occ = occupancy(floor_depth())
    assert occ.shape == (1, 20, 50) and occ.dtype == torch.float32
    assert occ.min() == 1.0                        # the floor is below agent_bottom: no obstacle
    m = view_mask()
    assert m[19, 25] and m[19, 24] and not m[0, 0] and not m[5, 0]


def test_obstacle_lands_in_the_cell_of_the_convention_and_reads_distance_zero():
    g = BEVGrid()
    for (x, y) in [(1.05, 0.35), (1.55, -0.65), (0.75, 0.05)]:
        depth = with_post(floor_depth(), x, y)
        occ = occupancy(depth, g)[0]
        rows, cols = np.nonzero(occ.numpy() == 0)
        r, c = g.cell_of(np.array([x, y]))
        assert set(zip(rows.tolist(), cols.tolist())) == {(int(r), int(c))}
        sdf = signed_distance(occ[None], g)
        pts = torch.tensor([[[x, y], [x, y + 0.1], [x + 0.3, y], [x - 0.05, y + 0.05]]], dtype=torch.float32)
        rho = read_sdf(sdf, pts, g)[0]
        # At the obstacle 0, one cell to the left 0.1 m, 3 cells ahead 0.3 m, half-way between centres:
        # bilinear between 0 and the neighbours' 0.1 and sqrt(2) * 0.1.
        np.testing.assert_allclose(rho[:3].numpy(), [0.0, 0.1, 0.3], atol=1e-5)
        assert rho[3].item() == pytest.approx((0 + 0.1 + 0.1 + math.sqrt(2) * 0.1) / 4, abs=1e-5)


def test_signed_distance_values_inside_obstacles_and_empty_maps():
    g = BEVGrid()
    occ = np.ones((2, 20, 50), np.float32)
    occ[0, 5:10, 10:20] = 0                        # a 5 x 10 block
    sdf = signed_distance(occ, g).numpy()
    assert sdf[0, 5, 15] == 0.0 and sdf[0, 7, 15] == pytest.approx(-0.2)   # boundary 0, 2 cells deep -0.2
    assert sdf[0, 4, 15] == pytest.approx(0.1) and sdf[0, 12, 15] == pytest.approx(0.3)
    assert sdf[0, 7, 25] == pytest.approx(0.6)
    diag = math.hypot(20, 50) * 0.1
    np.testing.assert_allclose(sdf[1], diag)       # no obstacle: the stated cap everywhere
    assert sdf.max() <= diag + 1e-6
    with pytest.raises(ValueError):
        signed_distance(np.ones((1, 40, 50)), g)


def test_each_sample_sdf_depends_only_on_its_own_map():
    rng = np.random.default_rng(0)
    g = BEVGrid()
    occ = (rng.random((5, 20, 50)) > 0.03).astype(np.float32)
    occ[2] = 1.0                                   # an empty map among full ones
    batch = signed_distance(occ, g)
    for b in range(5):
        alone = signed_distance(occ[b:b + 1], g)
        torch.testing.assert_close(batch[b:b + 1], alone)
    # Changing one sample's map changes only that sample's SDF.
    occ2 = occ.copy()
    occ2[3, 0:20:3, 0:50:3] = 0
    batch2 = signed_distance(occ2, g)
    assert not torch.equal(batch2[3], batch[3])
    for b in (0, 1, 2, 4):
        torch.testing.assert_close(batch2[b], batch[b])
    assert torch.all(batch[2] == batch[2].max())   # an empty map did not pick up its neighbours' obstacles


def test_outside_points_read_the_border_not_zero():
    g = BEVGrid()
    occ = np.ones((1, 20, 50), np.float32)
    occ[0, 10, 25] = 0
    sdf = signed_distance(occ, g)
    far_out = torch.tensor([[[-1.0, -0.05], [1.05, 10.0], [9.0, -0.05]]])
    edge = torch.tensor([[[0.05, -0.05], [1.05, 2.45], [1.95, -0.05]]])
    torch.testing.assert_close(read_sdf(sdf, far_out, g), read_sdf(sdf, edge, g))
    assert read_sdf(sdf, far_out, g).min() > 0.5


def test_gradients_reach_the_trajectory_and_push_it_away():
    g = BEVGrid()
    occ = np.ones((2, 20, 50), np.float32)
    occ[0, 10, 25] = 0                              # an obstacle at (1.05, -0.05)
    occ[1, 10, 20] = 0
    sdf = signed_distance(occ, g)
    xy = torch.tensor([[[1.05, 0.12], [0.5, 0.0]], [[1.05, 0.4], [1.0, 0.1]]], requires_grad=True)
    rho = read_sdf(sdf, xy, g)
    loss = collision_loss(rho).sum()
    loss.backward()
    assert xy.grad is not None and torch.isfinite(xy.grad).all()
    assert xy.grad[0, 0, 1] < 0                     # descending the loss moves the point left (+y), away
    assert xy.grad.abs().sum() > 0
    # sdf is shared (1, R, C) across a batch of trajectories as at inference
    rho_shared = read_sdf(sdf[:1], xy.detach(), g)
    torch.testing.assert_close(rho_shared[0], rho[0].detach())


def test_collision_loss_matches_the_paper_formula():
    rho = torch.tensor([[0.0, 1.0, 2.0], [0.5, 0.5, 0.5]])
    np.testing.assert_allclose(collision_loss(rho).numpy(),
                               [(1 + math.exp(-1) + math.exp(-2)) / 3, math.exp(-0.5)], rtol=1e-5)
    mask = torch.tensor([[True, True, False], [True, False, False]])
    np.testing.assert_allclose(collision_loss(rho, lam=2.0, mask=mask).numpy(),
                               [(1 + math.exp(-2)) / 2, math.exp(-1)], rtol=1e-5)


def test_sdf_encoder_shapes_and_both_grids():
    torch.manual_seed(0)
    enc = SDFEncoder(embed_dim=64).eval()
    for g in (BEVGrid(), BEVGrid.released()):
        occ = np.ones((3, *g.shape), np.float32)
        occ[1, 8:11, 20:24] = 0                       # an obstacle ahead on the left ...
        occ[2, 8:11, g.shape[1] - 24:g.shape[1] - 20] = 0   # ... and the same one on the right
        out = enc(signed_distance(occ, g))
        assert out.shape == (3, 64) and torch.isfinite(out).all()
        # f_SDF sees the obstacle and where it is: three maps, three different embeddings
        assert (out[0] - out[1]).abs().max() > 1e-3 and (out[1] - out[2]).abs().max() > 1e-3
        # and each row is its own map's alone (the released code leaked SDFs across a batch, REFERENCE §6), within
        # fp32 rounding of the embedding's scale: a batch of 3 and of 1 may sum in another order on another CPU
        alone = enc(signed_distance(occ[1:2], g))
        torch.testing.assert_close(alone[0], out[1], rtol=1e-5, atol=1e-5 * float(out[1].detach().abs().max()))


def box(name, lo, hi):
    import trimesh

    m = trimesh.creation.box(bounds=[lo, hi])
    return Part(name, "furniture", np.asarray(m.vertices, float), np.asarray(m.faces, np.int64),
                np.array((180, 120, 60, 255), np.uint8), -1)


def test_real_render_obstacle_cells_are_where_the_simulator_collides():
    """A rendered box lands in the cells over it; every obstacle cell's centre is a colliding agent pose."""
    g = BEVGrid()
    floor_part = box("floor", (-6, -6, -0.1), (6, 6, 0.0))
    table = box("table", (1.2, -0.6, 0.0), (1.6, 0.2, 0.75))
    scene = Scene("t", [floor_part, table], levels=[0.0])
    pose = (0.3, 0.1, 0.2)
    with Simulator(scene) as sim:
        obs = sim.render(*pose, segmentation=False)
        pts = depth_points(obs.depth)[0].numpy()
        world = to_world_frame(pts[..., :2], pose)
        on_table = (pts[..., 2] > 0.2) & (obs.depth < CFG.far - 1e-3)
        assert on_table.sum() > 50
        # Back-projected points lie on the table's near faces / top (within a few mm).
        w = world[on_table]
        assert w[:, 0].min() > 1.2 - 0.01 and w[:, 0].max() < 1.6 + 0.01
        assert w[:, 1].min() > -0.6 - 0.01 and w[:, 1].max() < 0.2 + 0.01
        occ = occupancy(obs.depth, g)[0].numpy()
        rows, cols = np.nonzero(occ == 0)
        assert len(rows) >= 4
        centres = to_world_frame(g.centre(rows, cols), pose)
        assert all(sim.collides(x, y) for x, y in centres)
        # and the SDF at a pose well clear of the table is at least its true clearance minus a cell
        sdf = signed_distance(occ[None], g)
        here = torch.tensor([[[0.5, 0.0]]])
        true_clear = math.hypot(1.2 - (0.3 + 0.5 * math.cos(0.2)), 0)  # lower bound of x gap
        assert read_sdf(sdf, here, g).item() >= true_clear - 0.15


def test_local_sdf_reads_like_read_sdf():
    from floverse_lite.models.sdf import LocalSDF

    depth = with_post(floor_depth(), 1.05, 0.35)
    loc = LocalSDF.from_depth(depth)
    trajs = np.zeros((3, 16, 2))
    trajs[..., 0] = 0.15 + 0.1 * np.arange(16)      # passes x = 1.05 at waypoint 9
    trajs[1, :, 1] = 0.35                          # straight through the post
    c = loc.clearance(trajs)
    assert c.shape == (3, 16) and c.dtype == np.float64
    assert c[1].min() == pytest.approx(0.0, abs=1e-6) and c[0].min() == pytest.approx(0.35, abs=0.06)
    with pytest.raises(ValueError):
        LocalSDF(np.zeros((3, 3)), BEVGrid())
