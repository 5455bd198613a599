"""Training samples of supp. D: history, targets and goals in the agent frame."""
import shutil

import numpy as np
import pytest
import torch

from floverse_lite.data.dataset import FloVerseDataset
from floverse_lite.errors import EpisodeError
from floverse_lite.geometry.frames import to_agent_frame


def test_agent_frame():
    here = np.array([1.0, 2.0, np.pi / 2])          # at (1, 2) facing +y
    pts = np.array([[1.0, 3.0, np.pi / 2], [0.0, 2.0, np.pi]])
    np.testing.assert_allclose(to_agent_frame(pts, here), [[1, 0, 0], [0, 1, np.pi / 2]], atol=1e-12)


def test_samples(small_dataset):
    _, out, _ = small_dataset
    ds = FloVerseDataset(out, split=None)
    assert len(ds.episodes) == 6
    assert len(ds) == sum(len(range(0, e.n_waypoints - 1, 4)) for e in ds.episodes)
    s = ds[3]
    assert s["rgb"].shape == (8, 3, 32, 32) and s["depth"].shape == (8, 1, 32, 32)
    assert s["target"].shape == (16, 2) and s["history_pose"].shape == (8, 3)
    assert s["floor_plan"].shape == (1, 96, 96) and 0 <= float(s["floor_plan"].min()) < 0.5
    assert torch.allclose(s["target"][0], torch.zeros(2))
    assert torch.allclose(s["history_pose"][-1], torch.zeros(3), atol=1e-6)
    steps = s["target"][1:][s["target_mask"][1:]] - s["target"][:-1][s["target_mask"][1:]]
    assert torch.all(steps.norm(dim=1) < 0.1 + 1e-5)
    assert float(s["depth"].max()) <= 10.0 and float(s["rgb"].max()) <= 1.0
    first = ds[0]
    assert first["history_mask"].sum() == 1              # t = 0: only the current state is real
    loader = torch.utils.data.DataLoader(ds, batch_size=5)
    b = next(iter(loader))
    assert b["rgb"].shape == (5, 8, 3, 32, 32) and len(b["goal_category"]) == 5


def test_goal_modalities(small_dataset):
    _, out, _ = small_dataset
    for goal_type, mask in (("point", [True, False, False]), ("object", [True, True, True]),
                            ("image", [True, True, True])):
        ds = FloVerseDataset(out, split=None, goal_types=[goal_type])
        s = ds[len(ds) - 1]
        assert s["goal_mask"].tolist() == mask
        assert (float(s["goal_image"].abs().sum()) > 0) == mask[2]
        # near the end of an episode the goal is close in the agent frame
        assert float(s["goal_point"].norm()) < 1.0


def test_splits_and_errors(tmp_path, small_dataset):
    _, out, _ = small_dataset
    train, ev = FloVerseDataset(out, "train"), FloVerseDataset(out, "eval")
    assert len(train.episodes) + len(ev.episodes) == 6
    assert {e.scene for e in train.episodes}.isdisjoint({e.scene for e in ev.episodes})
    with pytest.raises(EpisodeError, match="no dataset.json"):
        FloVerseDataset(tmp_path)
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    f = next((copy / "scenes").glob("*/episodes/*.npz"))
    f.write_bytes(f.read_bytes()[:100])
    ds = FloVerseDataset(copy, split=None)
    with pytest.raises(EpisodeError, match="truncated or corrupt"):
        for i in range(len(ds)):
            ds[i]
