"""One input builder for training and inference: the condition of a training sample is
the one the policy computes in closed loop from the same frames, poses, history and goal."""
import json

import numpy as np
import pytest
import torch

from floverse_lite.data.collect import load_episode_npz
from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.models.policy import PlannerPolicy, Task
from floverse_lite.samples import SAMPLES_DIR
from floverse_lite.sim.episode import Episode
from floverse_lite.train.samples import STRIDE, PlannerSamples

DATA = SAMPLES_DIR / "dataset"


@pytest.fixture(scope="module")
def setup():
    """The lite planner of `PlannerConfig.lite()` (route view, a history of two RGB-D frames 8 waypoints apart,
    48 px), random weights: the inputs are what is compared, and every one of them reaches the condition."""
    from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner

    torch.manual_seed(0)
    policy = PlannerPolicy(ThreeDiffPlanner(PlannerConfig.lite()))
    assert (policy.config.plan_view, policy.config.history, policy.config.image_size) == ("route", 2, 48)
    line = (DATA / "scenes" / "apartment_0000" / "episodes.jsonl").read_text().splitlines()[0]
    ep = Episode.from_json(json.loads(line))
    samples = PlannerSamples(DATA, ["apartment_0000"], policy.config, max_episodes=1)
    return policy, ep, samples


def _condition_then_observe(policy, state, rgb, depth, pose):
    """The episode's condition (1, cond_dim) at this frame, then the frame recorded in its history (a step's
    inputs, as `PlannerPolicy.sample_batch` builds them, without the sampling)."""
    cond, feats = policy.conditions([state], [(rgb, depth, pose)])
    policy.observe(state, feats[0], pose, depth)
    return cond


@pytest.mark.parametrize("t_index", [0, 1, 5])
def test_a_training_samples_condition_is_the_policys_from_the_same_frames(setup, t_index):
    """t_index 0 and 1: the history starts before the episode (masked, padded); 5: a full history."""
    policy, ep, samples = setup
    c = policy.config
    i = t_index                                        # sample i is waypoint t = STRIDE * i of episode 0
    t = STRIDE * i
    mask = torch.tensor([[1.0, 0.0, 0.0]])             # the point goal, with the route given
    b = samples.batch(np.array([i]), mask, torch.tensor([True]))
    with torch.no_grad():
        trained = policy.model.condition_from_batch(b)

    a = load_episode_npz(DATA / "scenes" / ep.scene / "episodes" / f"{ep.episode_id}.npz")
    poses = a["poses"].astype(np.float64)
    plan = FloorPlan.load(DATA / "scenes" / ep.scene / f"floorplan_{ep.level}.png")
    hist = [h for h in t - c.history_stride * np.arange(c.history - 1, -1, -1) if h >= 0]

    def closed_loop(frame):
        state = policy.reset(Task("point", plan, ep.goal[:2]))
        for h in hist:                                 # the policy's history is its own past steps
            cond = _condition_then_observe(policy, state, *frame(h), poses[h])
        return cond

    # the frames as the sample stores them (48 x 48, depth in float16): the same numbers but for the
    # rounding of the encoders' matrix products over a batch of L frames instead of one (measured up to 8.5e-6
    # on conditions of about 1, on two instruction sets; 5e-5 leaves room for another CPU's sums)
    stored = closed_loop(lambda h: (samples.rgb[h // STRIDE], samples.depth[h // STRIDE].astype(np.float32)))
    np.testing.assert_allclose(stored.numpy(), trained.numpy(), rtol=0, atol=5e-5 * np.abs(trained.numpy()).max())
    # the full-size frames the evaluator would give: also their resizing is shared (float16 storage aside)
    full = closed_loop(lambda h: (a["rgb"][h], a["depth"][h].astype(np.float32) / 1000.0))
    np.testing.assert_allclose(full.numpy(), trained.numpy(), rtol=0, atol=5e-3)
    assert b["hist_mask"][0].tolist() == [k >= c.history - len(hist) for k in range(c.history)]


@pytest.mark.parametrize("t_index", [0, 1, 5])
def test_the_walked_path_input_is_the_same_in_training_and_closed_loop(t_index):
    """The depth-only, path-history recipe (`obs_rgb=False`, one frame, `path_points=8`): a policy called at
    every expert waypoint sees the path a training sample holds."""
    from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner

    torch.manual_seed(0)
    config = PlannerConfig.lite(history=1, obs_rgb=False, path_points=8, image_size=32)
    policy = PlannerPolicy(ThreeDiffPlanner(config))
    line = (DATA / "scenes" / "apartment_0000" / "episodes.jsonl").read_text().splitlines()[0]
    ep = Episode.from_json(json.loads(line))
    samples = PlannerSamples(DATA, ["apartment_0000"], config, max_episodes=1)
    i, t = t_index, STRIDE * t_index
    b = samples.batch(np.array([i]), torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([True]))
    a = load_episode_npz(DATA / "scenes" / ep.scene / "episodes" / f"{ep.episode_id}.npz")
    poses = a["poses"].astype(np.float64)
    plan = FloorPlan.load(DATA / "scenes" / ep.scene / f"floorplan_{ep.level}.png")
    state = policy.reset(Task("point", plan, ep.goal[:2]))
    for h in range(t + 1):
        cond = _condition_then_observe(policy, state, samples.rgb[h // STRIDE],
                                       samples.depth[h // STRIDE].astype(np.float32), poses[h])
    with torch.no_grad():
        trained = policy.model.condition_from_batch(b)
    np.testing.assert_allclose(cond.numpy(), trained.numpy(), rtol=0, atol=2e-5)
    if t_index == 5:                                   # 8 real points back: waypoints t-1 .. t-8, 10 cm apart
        gaps = np.linalg.norm(np.diff(b["path"][0].numpy(), axis=0), axis=1)
        assert np.allclose(gaps, 0.1, atol=0.02)
    else:                                              # the start repeats before the episode (t = 0 or 4)
        path = b["path"][0].numpy()
        assert np.allclose(path[max(t - 1, 0):], path[-1]) and (t == 0) == np.allclose(path, 0)


def test_path_input_reads_points_off_the_segments_between_calls_and_repeats_the_start():
    from floverse_lite.models.inputs import path_input

    # two calls 1 m apart along +x, the agent at (1, 0) facing +x: points 0.1 .. 1.0 m behind, then the start
    p = path_input(np.array([[0.0, 0.0], [1.0, 0.0]]), [1.0, 0.0, 0.0], 12)
    np.testing.assert_allclose(p[:, 0], -np.minimum(0.1 * np.arange(1, 13), 1.0), atol=1e-12)
    np.testing.assert_allclose(p[:, 1], 0.0, atol=1e-12)
    # an L-shaped walk, the agent facing +y at (1, 1): 0.5 m back is (1, 0.5), 1.5 m back (0.5, 0)
    q = path_input(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), [1.0, 1.0, np.pi / 2], 15)
    np.testing.assert_allclose(q[4], [-0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(q[14], [-1.0, 0.5], atol=1e-12)
    assert np.allclose(path_input(np.array([[2.0, 3.0]]), [2.0, 3.0, 1.0], 4), 0)
