"""The refiner inside PlannerPolicy (§5.2, CONTRACT): sample(refine=True/False), sdf(state), loading."""
import numpy as np
import pytest
import torch

from floverse_lite.errors import FloverseError
from floverse_lite.models.checkpoint import load_refiner, save_checkpoint, save_refiner
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner
from floverse_lite.models.policy import PlannerPolicy
from floverse_lite.sim.episode import Task
from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner
from floverse_lite.models.sdf import LocalSDF
from floverse_lite.sim.simulator import SimConfig, pixel_rays

TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)


def plan():
    from floverse_lite.geometry.floorplan import FloorPlan
    from floverse_lite.geometry.grid import GridFrame

    img = np.full((80, 120), 255, np.uint8)
    img[:4], img[-4:], img[:, :4], img[:, -4:] = 0, 0, 0, 0
    return FloorPlan(img, GridFrame(0.05, (0.0, 4.0), img.shape), 0, 0.0, 1.25)


def wall_depth(x=1.03, cfg=SimConfig()):
    """Depth of a floor and a wall across the view x metres ahead (z-depth x where the wall is seen)."""
    up = pixel_rays(cfg)[..., 2]
    floor = np.where(up < -1e-9, cfg.camera_height / np.maximum(-up, 1e-9), cfg.far)
    return np.minimum(floor, x).astype(np.float32)


def test_policy_refines_and_gives_the_frames_sdf(tmp_path):
    torch.manual_seed(0)
    planner = ThreeDiffPlanner(PlannerConfig.lite(**TINY))
    refiner = TrajectoryRefiner(RefinerConfig(down_dims=(8, 16), embed_dim=16))
    pol = PlannerPolicy(planner, refiner=refiner)
    st = pol.reset(Task("point", plan(), goal_xy=np.array([5.0, 1.0])))
    with pytest.raises(RuntimeError, match="sample"):
        pol.sdf(st)
    rgb, depth, pose = np.zeros((96, 96, 3), np.uint8), wall_depth(), np.array([1.0, 1.0, 0.0])
    a = pol.sample(st, rgb, depth, pose, 5, torch.Generator().manual_seed(0), refine=True)
    st = pol.reset(Task("point", plan(), goal_xy=np.array([5.0, 1.0])))
    b = pol.sample(st, rgb, depth, pose, 5, torch.Generator().manual_seed(0), refine=False)
    assert a.shape == b.shape == (5, 16, 2) and a.dtype == np.float64
    assert not np.allclose(a, b)                               # the refiner changed the planner's samples
    s = pol.sdf(st)
    assert isinstance(s, LocalSDF) and s.values.shape == (20, 50)
    # the wall 1.03 m ahead lies in row 10 (x in [1.0, 1.1)): its centre reads 0, row 0's centre 1.0 m
    c = s.clearance(np.array([[1.05, 0.0], [0.05, 0.0]]))
    assert c[0] == pytest.approx(0.0, abs=1e-5) and c[1] == pytest.approx(1.0, abs=1e-5)
    # no refiner: sdf() still works (paper grid, kit camera)
    plain = PlannerPolicy(planner)
    ps = plain.reset(Task("point", plan(), goal_xy=np.array([5.0, 1.0])))
    plain.sample(ps, rgb, depth, pose, 2, torch.Generator().manual_seed(0))
    np.testing.assert_allclose(plain.sdf(ps).values.numpy(), s.values.numpy())

    # loading: a refiner path beside the planner checkpoint, or one stored inside it
    ck = tmp_path / "planner.pt"
    state = {"config": planner.config.to_dict(), "step": 0, "model": planner.state_dict(), "ema": planner.state_dict()}
    save_checkpoint(ck, state)
    rpath = save_refiner(tmp_path / "refiner.pt", refiner, None, None, 0, [])
    assert PlannerPolicy.load(ck).refiner is None
    p2 = PlannerPolicy.load(ck, refiner=rpath)
    _, rstate = load_refiner(rpath)
    save_checkpoint(tmp_path / "both.pt", {**state, "refiner": rstate})
    p3 = PlannerPolicy.load(tmp_path / "both.pt")
    for p in (p2, p3):
        ps = p.reset(Task("point", plan(), goal_xy=np.array([5.0, 1.0])))
        np.testing.assert_allclose(p.sample(ps, rgb, depth, pose, 5, torch.Generator().manual_seed(0)), a, atol=1e-6)
    with pytest.raises(FloverseError, match="does not exist"):
        PlannerPolicy.load(ck, refiner=tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(FloverseError, match="not a readable planner or refiner"):
        load_refiner(tmp_path / "junk.pt")


def test_safest_aggregation_reads_the_real_policys_sdf():
    """LearnedAgent with aggregation "safest" on a PlannerPolicy (its sdf() is a LocalSDF, not a function)."""
    from floverse_lite.evaluation.agent import Task as EvalTask
    from floverse_lite.evaluation.learned import LearnedAgent, _sdf_function
    from floverse_lite.evaluation.protocol import ProtocolConfig

    torch.manual_seed(0)
    pol = PlannerPolicy(ThreeDiffPlanner(PlannerConfig.lite(**TINY)),
                        refiner=TrajectoryRefiner(RefinerConfig(down_dims=(8, 16), embed_dim=16)))
    agent = LearnedAgent(pol, ProtocolConfig(n_samples=6, aggregation="safest"))
    agent.seed(3)
    agent.reset(EvalTask("point", plan(), goal_xy=np.array([5.0, 1.0])))
    obs = {"rgb": np.zeros((96, 96, 3), np.uint8), "depth": wall_depth(), "pose": np.array([1.0, 1.0, 0.0])}
    traj = agent.act(obs)
    assert traj.shape[1] == 2 and np.isfinite(traj).all()
    # the read-out is the frame's SDF: 0 on the wall 1.03 m ahead, 1 m at the agent
    read = _sdf_function(pol, agent.state)
    np.testing.assert_allclose(read(np.array([[1.05, 0.0], [0.05, 0.0]])), [0.0, 1.0], atol=1e-5)
