"""Dataset collection on disk: layout, resume after a kill, shards, bad input (§3.3)."""
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from floverse_lite.data.collect import CollectConfig, collect, load_episode_npz
from floverse_lite.data.episodes import EpisodeConfig
from floverse_lite.errors import EpisodeError
from floverse_lite.sim.episode import Episode


def _files(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_layout_and_contents(small_dataset):
    scenes, out, summary = small_dataset
    assert summary["episodes"] == 6 and summary["failed"] == 0
    assert summary["by_type"] == {"point": 2, "object": 2, "image": 2}
    meta = json.loads((out / "dataset.json").read_text())
    assert set(meta["splits"].values()) == {"train", "eval"} and meta["margin"] == pytest.approx(0.10)
    for name in ("apartment_0003", "apartment_0012"):
        d = out / "scenes" / name
        for f in ("floorplan_0.png", "floorplan_0.json", "navmap_0.png", "navmap_0.json", "objects_0.json",
                  "rooms_0.json", "episodes.jsonl", "report.json"):
            assert (d / f).is_file(), f
        eps = [Episode.from_json(json.loads(line)) for line in (d / "episodes.jsonl").read_text().splitlines()]
        assert len(eps) == 3 and all(e.split == meta["splits"][name] for e in eps)
        for e in eps:
            a = load_episode_npz(d / "episodes" / f"{e.episode_id}.npz")
            n = e.n_waypoints
            assert a["rgb"].shape == (n, 32, 32, 3) and a["rgb"].dtype == np.uint8
            assert a["depth"].shape == (n, 32, 32) and a["depth"].dtype == np.uint16
            assert a["poses"].shape == (n, 3) and a["poses"].dtype == np.float32
            assert 50 < np.median(a["depth"]) < 10000          # millimetres, indoors
            assert ("goal_rgb" in a) == (e.goal_type != "point")
            assert a["rgb"].std() > 5                           # real pictures, not blank frames


def test_killed_run_resumes_to_the_same_files(tmp_path, small_dataset):
    scenes, reference, _ = small_dataset
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "floverse_lite", "collect", "--scenes", str(scenes), "--episodes-per-scene", "3",
           "--out", str(out), "--resolution", "32"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob("scenes/*/episodes/*.npz")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)   # killed mid-run, after its first episode file
    proc.wait()
    assert not (out / "scenes" / "apartment_0003" / "report.json").exists()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _files(out) == _files(reference)


def test_shards_split_the_scenes(tmp_path, small_dataset):
    scenes, reference, _ = small_dataset
    cfg = CollectConfig(episodes_per_scene=3, resolution=32)
    a = collect(scenes, tmp_path / "ds", cfg, shard=(0, 2), progress=False)
    b = collect(scenes, tmp_path / "ds", cfg, shard=(1, 2), progress=False)
    assert a["scenes"] == b["scenes"] == 1
    assert _files(tmp_path / "ds") == _files(reference)
    with pytest.raises(ValueError, match="shard"):
        collect(scenes, tmp_path / "x", cfg, shard=(2, 2))


def test_bad_scenes_and_impossible_episodes_are_reported(tmp_path, small_dataset):
    scenes, _, _ = small_dataset
    src = tmp_path / "in"
    shutil.copytree(scenes / "apartment_0003", src / "apartment_0003")
    (src / "broken").mkdir()
    (src / "broken" / "scene.json").write_text("{ corrupt")
    cfg = CollectConfig(episodes_per_scene=2, resolution=32, episode=EpisodeConfig(min_geodesic=60.0, max_tries=2))
    s = collect(src, tmp_path / "ds", cfg, progress=False)
    assert s["episodes"] == 0 and s["failed"] == 4
    assert any("broken" in e and "not valid JSON" in e for e in s["errors"])
    rep = json.loads((tmp_path / "ds" / "scenes" / "apartment_0003" / "report.json").read_text())
    assert len(rep["failures"]) == 2 and "60.0 m" in rep["failures"][0]["reason"]
    with pytest.raises(EpisodeError, match="does not exist"):
        collect(tmp_path / "nowhere", tmp_path / "ds2", cfg)
    with pytest.raises(EpisodeError, match="no scene folders"):
        (tmp_path / "empty").mkdir()
        collect(tmp_path / "empty", tmp_path / "ds3", cfg)


def test_truncated_episode_file_is_named(tmp_path, small_dataset):
    _, out, _ = small_dataset
    f = next((out / "scenes").glob("*/episodes/*.npz"))
    bad = tmp_path / f.name
    bad.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(EpisodeError, match="truncated or corrupt"):
        load_episode_npz(bad)
    with pytest.raises(EpisodeError, match="does not exist"):
        load_episode_npz(tmp_path / "missing.npz")


def test_floorplan_command_writes_the_maps_collect_and_evaluate_use(tmp_path, small_dataset):
    """`floorplan` on a scene folder writes byte for byte the plan, navigable map and object goals that `collect`
    stores, and those are the maps the evaluator builds (`LevelMaps.build`)."""
    from floverse_lite.cli import main
    from floverse_lite.data.episodes import LevelMaps
    from floverse_lite.geometry.sceneio import load_scene

    scenes, root, _ = small_dataset
    assert main(["floorplan", str(scenes / "apartment_0003"), "--out", str(tmp_path)]) == 0
    stored = root / "scenes" / "apartment_0003"
    names = ["floorplan_0.png", "floorplan_0.json", "navmap_0.png", "navmap_0.json", "navmap_0_raw.png",
             "navmap_0_raw.json", "objects_0.json", "rooms_0.json"]
    for n in names:
        assert (tmp_path / n).read_bytes() == (stored / n).read_bytes(), n
    m = LevelMaps.build(load_scene(scenes / "apartment_0003"), 0)             # as evaluation.runner builds them
    m.navmap.save(tmp_path / "eval" / "navmap_0.png")
    m.floor_plan.save(tmp_path / "eval" / "floorplan_0.png")
    for n in names[:6]:
        assert (tmp_path / "eval" / n).read_bytes() == (stored / n).read_bytes(), n
