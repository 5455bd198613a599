"""The one camera model: rays, the far-plane rule and the body band, shared by the A* + depth agent and the BEV."""
import numpy as np
import torch

from floverse_lite.evaluation.occupancy import depth_obstacles
from floverse_lite.geometry.camera import Camera, as_camera
from floverse_lite.models.bev import BEVGrid, depth_points, occupancy
from floverse_lite.models.refiner import RefinerConfig
from floverse_lite.sim.simulator import SimConfig, pixel_rays


def test_band_edges_and_far_plane_are_one_rule_for_every_user():
    cam = Camera()
    assert as_camera(SimConfig(hfov_deg=70.0)) == Camera(hfov_deg=70.0) and as_camera(None) == cam
    np.testing.assert_array_equal(pixel_rays(SimConfig()), cam.rays())
    z = np.array([0.0999, 0.10, 0.8, 1.50, 1.5001])
    assert cam.in_body(z).tolist() == [False, True, True, True, False]            # both ends in the band
    assert cam.saw(np.array([9.99, 9.9995, 10.0])).tolist() == [True, False, False]
    # a row of pixels at the heights above: the depth that puts each at the band's edges, then both users
    rays = cam.rays()
    col = 48
    depth = np.full((96, 96), cam.far, np.float32)                                # nothing seen ...
    rows = [70, 80, 90]                                                           # ... but three pixels below the horizon
    d = np.array([1.2, 1.5, 1.8], np.float32)
    depth[rows, col] = d
    heights = cam.camera_height + d.astype(float) * rays[rows, col, 2]
    world = depth_obstacles(depth, [0.0, 0.0, 0.0], cam, max_range=5.0)          # (M, 2) world = agent frame here
    pts = depth_points(torch.from_numpy(depth), cam)[0].numpy()                   # (H, W, 3)
    occ = occupancy(depth, BEVGrid(), cam)[0].numpy()
    body = cam.in_body(heights)
    assert len(world) == body.sum()                                               # only the in-band pixels
    grid = BEVGrid()
    for r, inside in zip(rows, body):
        i, j = grid.cell_of(pts[r, col, :2])
        if grid.inside(pts[r, col, :2]):
            assert occ[i, j] == (0.0 if inside else 1.0)
    assert occ.sum() == occ.size - sum(grid.inside(pts[r, col, :2]) and b for r, b in zip(rows, body))


def test_refiner_config_stores_the_camera_and_reads_old_ones():
    old = RefinerConfig().to_dict()
    old["camera"] = {**SimConfig().__dict__, "light_direction": [0.3, 0.4, 1.0]}   # as refiners stored it before
    cfg = RefinerConfig.from_dict(old)
    assert cfg == RefinerConfig() and cfg.camera_model == Camera()
    assert set(RefinerConfig().camera) == set(Camera().to_dict())                    # no lighting, no rendering knobs
