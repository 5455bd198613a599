"""The command line, as the README uses it."""
import json

from floverse_lite.cli import main
from floverse_lite.geometry.sceneio import load_scene


def test_scenes_command(tmp_path, capsys):
    assert main(["scenes", "--n", "2", "--seed", "5", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["apartment_0005", "apartment_0006"]
    assert len(load_scene(tmp_path / "apartment_0006").rooms) >= 4
    assert "wrote 2 scenes" in capsys.readouterr().out


def test_floorplan_command_on_a_two_storey_scene(tmp_path):
    from floverse_lite.samples import sample_scene_dir

    assert main(["floorplan", str(sample_scene_dir("apartment_0002_2storey")), "--out", str(tmp_path)]) == 0
    for level in (0, 1):
        for name in ("floorplan", "navmap"):
            meta = json.loads((tmp_path / f"{name}_{level}.json").read_text())
            assert {"resolution", "origin"} <= set(meta) and "level_height" in meta
        assert (tmp_path / f"overview_{level}.png").stat().st_size > 1000
        assert json.loads((tmp_path / f"objects_{level}.json").read_text())["kept"]
    assert not (tmp_path / "floorplan_2.png").exists()


def test_floorplan_command_names_a_bad_mesh(tmp_path, capsys):
    bad = tmp_path / "junk.glb"
    bad.write_text("not a mesh")
    assert main(["floorplan", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "junk.glb could not be read" in capsys.readouterr().err


def test_demo_writes_its_pictures(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    for f in ("apartment_topdown.png", "apartment_3d.png", "floorplan_0.png", "navmap_0.png", "objects_0.json",
              "overview_0.png", "expert_episodes.png", "closed_loop_pointnav.png", "apartment_0000/scene.json"):
        assert (tmp_path / f).is_file(), f
    # the closed-loop episode: ThreeDiff (mean, then the seen check) and A* on plan + depth, each with its outcome
    lines = [s for s in capsys.readouterr().out.splitlines() if s.startswith("closed loop, ")]
    assert [s.split(":")[0] for s in lines] == ["closed loop, ThreeDiff", "closed loop, ThreeDiff, seen check",
                                                "closed loop, A* on plan + depth"]
    assert all(" SPL " in s and "shortest" in s for s in lines)


def test_collect_command_rejects_a_bad_shard(tmp_path, capsys):
    assert main(["collect", "--scenes", str(tmp_path), "--episodes-per-scene", "1", "--out", str(tmp_path / "o"),
                 "--shard", "first"]) == 2
    assert "error: --shard must look like i/N" in capsys.readouterr().err


def test_reproduce_tables_only_reads_eval_folders(tmp_path, capsys):
    """`reproduce --tables-only` builds Tables 2-6 from DIR/eval/<goal>/<agent>/summary.json and runs nothing."""
    def summary(sr, n):
        t = {"n": n, "sr": sr, "sr_ci95": [sr - 0.1, sr + 0.1], "spl": sr, "spl_ci95": [sr - 0.1, sr + 0.1],
             "collisions_mean": 1.0, "steps_mean": 50.0, "failures": {"collisions": n - round(sr * n)},
             "by_difficulty": {}}
        return {"labels": {}, "by_goal_type": {"point": t}}

    for agent, sr in (("threediff", 0.6), ("threediff-no-refiner", 0.3), ("threediff_wo_f", 0.2)):
        d = tmp_path / "eval" / "point" / agent
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(summary(sr, 50)))
    assert main(["reproduce", "--out", str(tmp_path), "--tables-only"]) == 0
    md = (tmp_path / "results.md").read_text()
    assert "| ThreeDiff | 60.0 [50-70] / 60.0 (n=50)" in md
    assert "| ThreeDiff w/o F | 20.0 [10-30] / 20.0 (n=50)" in md
    assert "| w/o refiner | 30.0 [20-40] / 30.0 (n=50)" in md
    assert not (tmp_path / "sweeps.png").exists()
    assert "on the same episodes" not in md              # no episode records here, so no paired table
    for agent, wins in (("threediff", {0, 1, 2}), ("threediff_wo_f", {0})):
        lines = [json.dumps({"episode_id": f"e{i}", "goal_type": "point", "success": i in wins}) for i in range(4)]
        (tmp_path / "eval" / "point" / agent / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    assert main(["reproduce", "--out", str(tmp_path), "--tables-only"]) == 0
    assert "| ThreeDiff w/o F | ThreeDiff | 4 | 25.0 | 75.0 | 0 | 2 | 0.50 |" in (tmp_path / "results.md").read_text()
    empty = tmp_path / "none"
    empty.mkdir()
    assert main(["reproduce", "--out", str(empty), "--tables-only"]) == 2
    assert "no evaluation summaries" in capsys.readouterr().err


def test_reproduce_runs_trainings_in_parallel_and_stops_at_a_failure(tmp_path):
    """`reproduce` trains its variants `--workers` at a time; a rerun skips finished ones; a failure names its log."""
    import subprocess
    import sys

    import pytest

    from floverse_lite.cli.reproduce import run_parallel

    said = []
    ok = {f"v{i}": [sys.executable, "-c", f"print('trained {i}')"] for i in range(3)}
    run_parallel(ok, tmp_path, 2, said.append)
    assert all((tmp_path / n / "done").is_file() for n in ok)
    assert (tmp_path / "v1" / "train.log").read_text() == "trained 1\n"
    assert sum(s.startswith("finished") for s in said) == 3
    slow = [sys.executable, "-c", "import time; time.sleep(30)"]
    bad = [sys.executable, "-c", "raise SystemExit(3)"]
    with pytest.raises(subprocess.CalledProcessError, match="broken"):
        run_parallel({"slow": slow, "broken": bad}, tmp_path, 2, said.append)
    assert not (tmp_path / "broken" / "done").exists() and not (tmp_path / "slow" / "done").exists()


def test_evaluate_console_shows_every_label_that_differs_from_its_default():
    from floverse_lite.cli.evaluate import shown_labels
    from floverse_lite.evaluation.protocol import ProtocolConfig

    defaults = {**ProtocolConfig().labels(), "privileged_map": False, "plan": "kit", "plan_shift": 0.0,
                "plan_rotate": 0.0, "plan_scale": 1.0}
    assert shown_labels(defaults) == {}
    # True == 1 == 1.0 in Python: each of these was hidden by `v not in (False, 0, 0.0, 1.0, ...)`
    for key, value in (("goal_position_given", True), ("oracle_recovery", True), ("privileged_map", True),
                       ("plan_shift", 1.0), ("plan_rotate", 1.0), ("pose_noise_xy", 1.0), ("plan_scale", 0.0),
                       ("aggregation", "safest"), ("plan", "paper")):
        assert shown_labels({**defaults, key: value}) == {key: value}, key


def test_evaluate_bad_shard_and_missing_agent_are_one_error_line_with_status_2(tmp_path, capsys):
    from floverse_lite.samples import sample_scene_dir

    base = ["evaluate", "--scenes", str(sample_scene_dir("apartment_0003").parent), "--out", str(tmp_path / "o")]
    for extra, says in ((["--agent", "straight", "--shard", "abc"], "--shard must look like i/N"),
                        (["--agent", str(tmp_path / "nope.pt")], "is neither a baseline")):
        assert main(base + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and says in err[0], err
    assert not (tmp_path / "o").exists()                     # refused before anything was written
