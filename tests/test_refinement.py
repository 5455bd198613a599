"""`evaluation.refinement` (notebook 08's helpers) and `plots.plot_refined_plans`, on the bundled eval scene."""
import numpy as np
import pytest
import torch

from floverse_lite.evaluation.refinement import (SceneEpisodes, coarse_and_refined, collision_cause,
                                                 expert_clearance, first_collision, local_map_picture, summarise)
from floverse_lite.models.bev import BEVGrid
from floverse_lite.samples import REFINER_CHECKPOINT, SAMPLES_DIR, THREEDIFF_CHECKPOINT, load_sample_scene
from floverse_lite.sim.simulator import SimConfig, Simulator

SCENE = "apartment_0012"


@pytest.fixture(scope="module")
def scene():
    return load_sample_scene(SCENE)


@pytest.fixture(scope="module")
def data():
    return SceneEpisodes.load(SAMPLES_DIR / "dataset" / "scenes" / SCENE)


@pytest.fixture(scope="module")
def sim(scene):
    s = Simulator(scene)
    yield s
    s.close()


def test_scene_episodes_load_and_refuse(data, tmp_path):
    lines = (SAMPLES_DIR / "dataset" / "scenes" / SCENE / "episodes.jsonl").read_text().split()
    assert len(data.episodes) == len([x for x in lines if x.startswith("{")]) > 0
    ep = data.episodes[0]
    assert data.poses(ep).shape == (ep.n_waypoints, 3)
    d = data.depth(ep, 0)
    assert d.dtype == np.float32 and 0.0 < d.max() < 20.0            # metres, not the stored millimetres
    with pytest.raises(FileNotFoundError, match="no episodes.jsonl"):
        SceneEpisodes.load(tmp_path)


def test_first_collision_free_expert_and_a_wall(sim, data):
    ep = data.episodes[0]
    P = data.poses(ep)
    from floverse_lite.geometry.frames import to_agent_frame

    expert = to_agent_frame(P[1:11, :2], P[0])                       # the expert never collides
    assert first_collision(sim, expert, P[0]) is None
    ahead = np.stack([np.arange(1, 17) * 1.25, np.zeros(16)], -1)      # 20 m straight ahead: out of any apartment
    hit = first_collision(sim, ahead, P[0], k=16)
    assert hit is not None and sim.collides(*hit)
    heading = np.array([np.cos(P[0, 2]), np.sin(P[0, 2])])
    back = hit - 0.06 * heading                                       # one check (5 cm) back is free
    assert not sim.collides(*back)
    assert abs(np.cross(heading, hit - P[0, :2])) < 1e-6                # on the straight line ahead


def test_collision_cause_furniture_box_and_structure(scene, sim):
    r = SimConfig().agent_radius
    bed = next(o for o in scene.objects if o.category == "bed")
    c, s = np.cos(bed.yaw), np.sin(bed.yaw)
    out = np.array([c, s])                                            # the bed's own +x side
    touching = bed.center[:2] + out * (bed.size[0] / 2 + r - 0.02)
    assert collision_cause(scene, touching, r) == "furniture"
    assert sim.collides(*touching)                                    # the simulator agrees: it is a contact
    assert collision_cause(scene, bed.center[:2] + out * (bed.size[0] / 2 + r + 0.2), r) == "structure"
    rug = next(o for o in scene.objects if o.category == "rug")         # 1 cm high: under the agent's body
    assert collision_cause(scene, rug.center[:2], r) == "structure"


def test_local_map_picture_furniture_apart():
    from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner

    ref = TrajectoryRefiner(RefinerConfig())
    grid, cam = ref.grid, ref.camera
    depth = np.full((96, 96), 1.0, np.float32)                        # a wall 1 m ahead across the view
    none = local_map_picture(depth, np.full((96, 96), -1), grid, cam)
    every = local_map_picture(depth, np.zeros((96, 96), int), grid, cam)
    assert set(np.unique(none)) <= {0.0, 0.75, 1.0} and (none == 0.0).sum() > 0
    assert (every == 0.0).sum() == 0 and (every == 0.35).sum() == (none == 0.0).sum()


def test_summarise_known_numbers():
    rho = np.array([[1.0, 0.1], [0.5, 0.5]])                           # two plans, two waypoints, m
    s = summarise([(rho, [True, False])], radius=0.18, lam=1.0)
    assert s["plans"] == 2 and s["collided"] == 0.5 and s["under_radius"] == 0.5
    assert np.isclose(s["min_clearance"], 0.3)
    assert np.isclose(s["collision_term"], np.mean(np.exp(-rho)))


def test_coarse_and_refined_shapes_and_expert_clearance(data):
    from floverse_lite.models.policy import PlannerPolicy
    from floverse_lite.train.refiner import load_refiner

    policy = PlannerPolicy.load(THREEDIFF_CHECKPOINT, refiner=REFINER_CHECKPOINT)
    ep = data.episodes[0]
    pose, coarse, refined, local = coarse_and_refined(policy, data, ep, 8, 3, torch.Generator().manual_seed(0))
    assert np.allclose(pose, data.poses(ep)[8])
    assert coarse.shape == refined.shape == (3, 16, 2) and not np.allclose(coarse, refined)
    assert local.clearance(refined).shape == (3, 16)
    refiner, _ = load_refiner(REFINER_CHECKPOINT)
    c = expert_clearance(refiner, data, ep, 8)
    assert 0.0 <= c < refiner.grid.x1 + refiner.grid.half_width        # a distance on the 2 x 5 m map


def test_plot_refined_plans_draws_every_plan():
    import matplotlib
    matplotlib.use("Agg")
    from floverse_lite.plots import plot_refined_plans

    grid = BEVGrid()
    coarse = np.cumsum(np.full((4, 16, 2), [0.1, 0.0]), 1)
    ax_d, ax_m, im = plot_refined_plans(np.ones((96, 96)), np.ones(grid.shape), grid, coarse, coarse + 0.05,
                                        coarse[0], legend=True, title="t")
    assert len([ln for ln in ax_m.lines if ln.get_marker() == "."]) == 9     # 4 coarse + 4 refined + expert
    assert ax_m.get_xlim() == (-1.5, 1.5) and ax_d.get_title() == "t"
    assert [t.get_text() for t in ax_m.get_legend().get_texts()] == ["coarse", "refined", "expert"]
