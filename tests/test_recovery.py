"""Recovery samples: perturbed poses with the view rendered there and the A* expert re-planned."""
import json

import numpy as np
import pytest

from floverse_lite.data.recovery import add_recovery, load_recovery, recovery_path
from floverse_lite.models.planner import PlannerConfig
from floverse_lite.samples import SAMPLES_DIR
from floverse_lite.sim.episode import Episode
from floverse_lite.train.samples import PlannerSamples


@pytest.fixture(scope="module")
def small(tmp_path_factory, cut_bundled_dataset):
    """The bundled dataset cut to one train scene (apartment_0003) and its eval scene."""
    return cut_bundled_dataset(tmp_path_factory.mktemp("rec") / "ds")


def test_recovery_samples(small):
    r = add_recovery(small, SAMPLES_DIR / "scenes", per_episode=2, seed=0, progress=False)
    eps = [Episode.from_json(json.loads(line))
           for line in (small / "scenes" / "apartment_0003" / "episodes.jsonl").read_text().splitlines()]
    assert len(eps) <= r["samples"] <= 2 * len(eps)
    assert not (small / "scenes" / "apartment_0012" / "recovery").exists()          # eval split: none
    rec = load_recovery(small, eps[0])
    assert rec["rgb"].shape[1:] == (96, 96, 3) and rec["depth"].dtype == np.uint16
    for pose, target in zip(rec["poses"], rec["targets"]):
        assert target.shape == (16, 2)
        first = np.linalg.norm(target[0] - pose[:2])
        assert 0.0 < first <= 0.11                                  # the re-planned expert's first 10 cm step
        assert np.linalg.norm(target[-1] - eps[0].goal) < np.linalg.norm(pose[:2] - eps[0].goal) + 0.05
    # a rerun keeps what is there
    stamp = recovery_path(small, eps[0]).stat().st_mtime_ns
    add_recovery(small, SAMPLES_DIR / "scenes", per_episode=2, seed=0, progress=False)
    assert recovery_path(small, eps[0]).stat().st_mtime_ns == stamp
    # training samples with and without them
    cfg = PlannerConfig.lite()
    plain = PlannerSamples(small, ["apartment_0003"], cfg, max_episodes=3)
    more = PlannerSamples(small, ["apartment_0003"], cfg, max_episodes=3, recovery=True)
    assert plain.n_recovery == 0 and more.n_recovery == sum(len(load_recovery(small, e)["poses"]) for e in eps[:3])
    assert len(more) == len(plain) + more.n_recovery
    assert not more.hist_mask[-1, 0] and more.hist_mask[-1, -1]      # only the current frame
    with pytest.raises(ValueError, match="per_episode"):
        add_recovery(small, SAMPLES_DIR / "scenes", per_episode=0)


def test_recovery_bad_file(small, tmp_path):
    ep = Episode.from_json(json.loads((small / "scenes" / "apartment_0003" / "episodes.jsonl")
                                      .read_text().splitlines()[0]))
    p = recovery_path(small, ep)
    p.parent.mkdir(parents=True, exist_ok=True)
    keep = p.read_bytes() if p.exists() else None
    p.write_bytes(b"broken")
    from floverse_lite.errors import EpisodeError

    with pytest.raises(EpisodeError, match="truncated or corrupt"):
        load_recovery(small, ep)
    if keep is not None:
        p.write_bytes(keep)


def test_contact_poses_stop_just_short_of_an_obstacle():
    """`contact_pose` leaves the agent where a blocked move stops it: free, and 5 cm further collides."""
    from floverse_lite.data.recovery import contact_pose
    from floverse_lite.samples import load_sample_scene
    from floverse_lite.sim.simulator import SimConfig, Simulator

    scene = load_sample_scene("apartment_0003")
    ep = Episode.from_json(json.loads((SAMPLES_DIR / "dataset" / "scenes" / "apartment_0003" / "episodes.jsonl")
                                      .read_text().splitlines()[0]))
    sim = Simulator(scene, SimConfig(width=32, height=32, segmentation=False))
    try:
        rng = np.random.default_rng(0)
        got = [contact_pose(sim, ep.start[:2], ep.goal[:2], rng, reach=6.0) for _ in range(12)]
        got = [g for g in got if g is not None]
        assert len(got) >= 6
        for xy, yaw in got:
            assert not sim.collides(*xy)
            # the blocked direction: some direction within 6 cm of xy collides (the obstacle is right there)
            ring = [xy + 0.06 * np.array([np.cos(a), np.sin(a)]) for a in np.linspace(-np.pi, np.pi, 24, endpoint=False)]
            assert any(sim.collides(*q) for q in ring)
            assert np.isfinite(yaw)
    finally:
        sim.close()
    with pytest.raises(ValueError, match="contact_share"):
        add_recovery(SAMPLES_DIR / "dataset", SAMPLES_DIR / "scenes", contact_share=1.5)
