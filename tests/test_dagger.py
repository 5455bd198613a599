"""DAgger: the planner's closed-loop states in the train split, labelled by the A* expert."""
import json

import numpy as np
import pytest

from floverse_lite.cli import main
from floverse_lite.data.recovery import (dataset_level_maps, expert_sample, load_recovery, recovery_path,
                                         scene_episodes, train_split)
from floverse_lite.errors import EpisodeError, FloverseError
from floverse_lite.evaluation.dagger import dagger_round
from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.geometry.sceneio import load_scene
from floverse_lite.models.planner import PlannerConfig
from floverse_lite.samples import SAMPLES_DIR, THREEDIFF_CHECKPOINT
from floverse_lite.sim.simulator import SimConfig, Simulator
from floverse_lite.train.samples import PlannerSamples

PLANNER = THREEDIFF_CHECKPOINT
SCENE = "apartment_0003"
FAST = dict(per_episode=4, contact_share=0.5, batch=2, protocol=ProtocolConfig(n_samples=4, max_steps=40),
            episodes_per_scene=2, progress=False)


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    """The lite all-goal planner (one depth frame and the walked path) with random weights (seed 0): it wanders
    and meets walls within 40 steps, so the round has states after a collision to label (the bundled ThreeDiff
    does not collide there)."""
    import torch

    from floverse_lite.models.checkpoint import save
    from floverse_lite.models.planner import ThreeDiffPlanner

    torch.manual_seed(0)
    cfg = PlannerConfig.lite(history=1, obs_rgb=False, path_points=8)
    return save(tmp_path_factory.mktemp("untrained") / "untrained.pt",
                {"config": cfg.to_dict(), "ema": ThreeDiffPlanner(cfg).state_dict(), "step": 0})


def _files(root):
    return {p.name: p.read_bytes() for p in sorted((root / "scenes" / SCENE / "dagger_1").glob("*.npz"))}


def test_dagger_round(tmp_path, cut_bundled_dataset, batch_invariant, untrained):
    """The resumed round (each episode alone) writes the uninterrupted one's files (two episodes in a batch) byte
    for byte on one machine only, one whose kernels round an episode's 4 rows of this planner's U-Net alone as
    among its mate's (`batch_invariant`); elsewhere the same file names."""
    # the bundled dataset cut to one train scene and its eval scene, twice
    a, b = cut_bundled_dataset(tmp_path / "a", SCENE), cut_bundled_dataset(tmp_path / "b", SCENE)
    # a: the other shard of two (the one train scene is the first's: nothing to do), then stopped after one
    # episode of shard 0/2, then resumed unsharded; b: in one go, through the command line
    assert dagger_round(a, SAMPLES_DIR / "scenes", untrained, 1, shard=(1, 2), **FAST)["episodes"] == 0
    assert _files(a) == {}
    first = dagger_round(a, SAMPLES_DIR / "scenes", untrained, 1, max_episodes=1, shard=(0, 2), **FAST)
    assert first["episodes"] == 1
    dagger_round(a, SAMPLES_DIR / "scenes", untrained, 1, **FAST)
    assert main(["dagger", "--data", str(b), "--scenes", str(SAMPLES_DIR / "scenes"), "--checkpoint", str(untrained),
                 "--round", "1", "--per-episode", "4", "--batch", "2", "--samples", "4", "--max-steps", "40",
                 "--episodes-per-scene", "2"]) == 0
    files = _files(a)
    assert len(files) == 2 and files.keys() == _files(b).keys()
    if batch_invariant(FAST["protocol"].n_samples, untrained):
        assert files == _files(b)                                        # resumed == uninterrupted, byte for byte
    assert not (a / "scenes" / "apartment_0012" / "dagger_1").exists()    # eval split: none
    summary = json.loads((a / "dagger_1.json").read_text())
    assert summary["episodes"] == 2 and summary["kept"] > 0 and summary["visited"] >= summary["kept"]

    # a rerun runs nothing and keeps the files
    stamps = {p: p.stat().st_mtime_ns for p in (a / "scenes" / SCENE / "dagger_1").glob("*.npz")}
    again = dagger_round(a, SAMPLES_DIR / "scenes", untrained, 1, **FAST)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps and _files(a) == files
    assert again["kept"] == summary["kept"]
    with pytest.raises(FloverseError, match="other settings"):                # a round is one planner's
        dagger_round(a, SAMPLES_DIR / "scenes", PLANNER, 1, **FAST)

    # states recorded where the agent was; labels are the expert's re-planned trajectory from there
    _, res, cfg, _ = train_split(a)
    scene = load_scene(SAMPLES_DIR / "scenes" / SCENE)
    maps = dataset_level_maps(a, scene, 0, cfg)
    sim = Simulator(scene, SimConfig(width=res, height=res, segmentation=False), level=0,
                    level_height=maps.navmap.level_height)
    eps = scene_episodes(a, SCENE)[:2]
    kept = contacts = 0
    try:
        for ep in eps:
            d = load_recovery(a, ep, "dagger_1")
            assert len(d["visited"]) >= 1 and np.allclose(d["visited"][0, :2], ep.start[:2], atol=1e-4)
            assert len(d["poses"]) <= 4 and set(d["source"]) <= set(range(len(d["visited"])))
            assert np.array_equal(d["poses"], d["visited"][d["source"]])
            assert np.array_equal(d["contact"], d["visited_contact"][d["source"]])
            assert d["visited_contact"].sum() <= int(d["collisions"])      # at most one per collision
            assert maps.navmap.is_free(d["poses"][:, :2].astype(float)).all()
            for pose, target, rgb in zip(d["poses"].astype(float), d["targets"], d["rgb"]):
                want = expert_sample(maps, sim, ep.goal[:2], pose[:2], float(pose[2]))
                assert want is not None
                np.testing.assert_allclose(target, np.asarray(want["targets"], np.float32), atol=1e-6)
                assert np.array_equal(rgb, want["rgb"])
            kept += len(d["poses"])
            contacts += int(d["contact"].sum())
    finally:
        sim.close()
    assert kept == summary["kept"] > 0 and contacts == summary["kept_contact"]
    assert summary["visited_contact"] > 0          # the untrained planner collides within 40 steps here
    assert contacts > 0                            # and states after a collision are among the labelled

    # the training-sample builder reads round 1
    pc = PlannerConfig.lite()
    plain = PlannerSamples(a, [SCENE], pc, max_episodes=2)
    more = PlannerSamples(a, [SCENE], pc, max_episodes=2, dagger=1)
    assert plain.n_dagger == 0 and more.n_dagger == kept == more.n_recovery
    assert len(more) == len(plain) + kept and not more.hist_mask[-1, 0] and more.hist_mask[-1, -1]
    with pytest.raises(EpisodeError, match="dagger_2"):
        PlannerSamples(a, [SCENE], pc, max_episodes=2, dagger=2)


def test_dagger_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="round"):
        dagger_round(SAMPLES_DIR / "dataset", SAMPLES_DIR / "scenes", PLANNER, 0)
    with pytest.raises(ValueError, match="contact_share"):
        dagger_round(SAMPLES_DIR / "dataset", SAMPLES_DIR / "scenes", PLANNER, 1, contact_share=2.0)
    with pytest.raises(ValueError, match="shard"):
        dagger_round(SAMPLES_DIR / "dataset", SAMPLES_DIR / "scenes", PLANNER, 1, shard=(2, 2))
    assert not recovery_path(SAMPLES_DIR / "dataset", scene_episodes(SAMPLES_DIR / "dataset", SCENE)[0],
                             "dagger_1").exists()


def test_a_point_only_planner_runs_object_and_image_episodes_as_point_goals(tmp_path, cut_bundled_dataset):
    """The recipe search trains point-only planners; their DAgger round uses every episode, to its goal position."""
    import torch

    from floverse_lite.models.checkpoint import save
    from floverse_lite.models.planner import ThreeDiffPlanner

    torch.manual_seed(0)
    cfg = PlannerConfig.lite(modalities=("point",), history=1, obs_rgb=False, path_points=8, width=4, feat_dim=16,
                             d_model=16, attn_layers=1, cond_dim=32, down_dims=(8, 16), image_size=16)
    net = ThreeDiffPlanner(cfg)
    ckpt = save(tmp_path / "point_only.pt", {"config": cfg.to_dict(), "ema": net.state_dict(), "step": 0})
    data = cut_bundled_dataset(tmp_path / "ds", SCENE)
    r = dagger_round(data, SAMPLES_DIR / "scenes", ckpt, 1, **{**FAST, "episodes_per_scene": 3})
    eps = scene_episodes(data, SCENE)[:3]
    assert [e.goal_type for e in eps] == ["point", "object", "image"] and r["episodes"] == 3
    for ep in eps:                                   # each ran (visited states) and was labelled towards its goal
        rec = load_recovery(data, ep, "dagger_1")
        assert rec is not None and len(rec["visited"]) >= 1 and len(rec["poses"]) >= 1, ep.episode_id
    # a DAgger sample's walked path is the agent's own: the poses of its inferences up to that state
    from floverse_lite.data.collect import load_episode_npz
    from floverse_lite.models.inputs import path_input

    samples = PlannerSamples(data, [SCENE], cfg, max_episodes=1, dagger=1)
    ep = samples.episodes[0]
    n = len(load_episode_npz(data / "scenes" / SCENE / "episodes" / f"{ep.episode_id}.npz")["poses"])
    first = len(range(0, max(n - 1, 1), 4))          # the expert's samples come first, then the round's
    rec = load_recovery(data, ep, "dagger_1")
    assert samples.n_dagger == len(rec["poses"]) == len(samples) - first
    for j, src in enumerate(rec["source"]):
        want = path_input(rec["visited"][:src + 1, :2], rec["poses"][j], cfg.path_points)
        np.testing.assert_allclose(samples.path[first + j], want, atol=1e-5)
    assert any(src > 0 for src in rec["source"])     # some state has a past, so the check above reads one
    # dagger_path="none": the current position repeated (zeros in the agent frame), as for recovery samples
    flat = PlannerSamples(data, [SCENE], cfg, max_episodes=1, dagger=1, dagger_path="none")
    assert np.allclose(flat.path[first:], 0, atol=1e-5) and np.array_equal(flat.path[:first], samples.path[:first])
    with pytest.raises(ValueError, match="dagger_path"):
        PlannerSamples(data, [SCENE], cfg, max_episodes=1, dagger=1, dagger_path="own")
