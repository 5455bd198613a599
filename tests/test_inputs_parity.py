"""One input builder for training and inference (issue 19 item 4): the condition of a training sample is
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
    torch.manual_seed(0)
    policy = PlannerPolicy.load(SAMPLES_DIR / "planner_lite_route.pt")
    line = (DATA / "scenes" / "apartment_0000" / "episodes.jsonl").read_text().splitlines()[0]
    ep = Episode.from_json(json.loads(line))
    samples = PlannerSamples(DATA, ["apartment_0000"], policy.config, max_episodes=1)
    return policy, ep, samples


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
            cond = policy.condition(*frame(h), poses[h], state)
        return cond

    # the frames as the sample stores them (48 x 48, depth in float16): the same numbers but for the
    # rounding of the encoders' matrix products over a batch of L frames instead of one
    stored = closed_loop(lambda h: (samples.rgb[h // STRIDE], samples.depth[h // STRIDE].astype(np.float32)))
    np.testing.assert_allclose(stored.numpy(), trained.numpy(), rtol=0, atol=2e-5)
    # the full-size frames the evaluator would give: also their resizing is shared (float16 storage aside)
    full = closed_loop(lambda h: (a["rgb"][h], a["depth"][h].astype(np.float32) / 1000.0))
    np.testing.assert_allclose(full.numpy(), trained.numpy(), rtol=0, atol=5e-3)
    assert b["hist_mask"][0].tolist() == [k >= c.history - len(hist) for k in range(c.history)]
