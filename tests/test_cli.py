"""The command line, as the README and docs/reference.md use it."""
import json
from pathlib import Path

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
    assert "error: --shard must be I/N with 0 <= I < N, e.g. 0/2" in capsys.readouterr().err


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
    assert "| ThreeDiff w/o F | ThreeDiff | 4 | 25.0 | 75.0 | 0 | 2 | p = 0.50 |" in (tmp_path / "results.md").read_text()
    empty = tmp_path / "none"
    empty.mkdir()
    assert main(["reproduce", "--out", str(empty), "--tables-only"]) == 2
    assert "no evaluation summaries" in capsys.readouterr().err


def test_reproduce_jobs_wait_for_what_they_need_resume_and_stop_at_a_failure(tmp_path):
    """`reproduce`'s jobs run `workers` at a time once their `after` jobs are done; a rerun skips finished ones;
    a failure names its log; `stage_times` adds up each stage's wall and job time."""
    import subprocess
    import sys

    import pytest

    from floverse_lite.experiments.jobs import Job, _union, run_jobs, stage_times

    said = []
    # "b" writes the file "a" made: it can only succeed if it waited for "a"
    make = [sys.executable, "-c", f"import time; time.sleep(1); open({str(tmp_path / 'a.txt')!r}, 'w').write('a')"]
    read = [sys.executable, "-c", f"print(open({str(tmp_path / 'a.txt')!r}).read() + 'b')"]
    jobs = [Job("x/b", read, "second", after=("x/a",)), Job("x/a", make, "first"),
            Job("c", [sys.executable, "-c", "print('c')"], "first")]
    # "c" was started by an earlier run that was killed after 60 s: that attempt counts in its time
    import json
    import time

    (tmp_path / "jobs").mkdir()
    (tmp_path / "jobs" / "c.running").write_text(json.dumps({"stage": "first",
                                                             "attempts": [[time.time() - 100, time.time() - 40]]}))
    run_jobs(jobs, tmp_path / "jobs", 2, said.append)
    c = json.loads((tmp_path / "jobs" / "c.done").read_text())
    assert len(c["attempts"]) == 2 and c["seconds"] >= 60 and not (tmp_path / "jobs" / "c.running").exists()
    assert (tmp_path / "jobs" / "x" / "b.log").read_text() == "ab\n"
    assert said.index("start x/b") > said.index("start x/a") and sum(s.startswith("finished") for s in said) == 3
    times = stage_times(tmp_path / "jobs")
    assert times["first"]["jobs"] == 2 and times["second"]["jobs"] == 1 and times["all"]["jobs"] == 3
    assert 61.0 <= times["first"]["wall_min"] * 60 <= times["first"]["core_min"] * 60
    assert times["all"]["wall_min"] <= times["first"]["wall_min"] + times["second"]["wall_min"] + 1e-9
    said.clear()
    run_jobs(jobs, tmp_path / "jobs", 2, said.append)          # all done: nothing starts
    assert said == []
    assert _union([(0, 2), (1, 3), (5, 6)]) == 4
    # a two-core job that waits for a busy core is not overtaken by the one-core jobs listed after it
    said.clear()
    nap = [sys.executable, "-c", "import time; time.sleep(0.5)"]
    run_jobs([Job("n1", nap, "s"), Job("wide", nap, "s", cores=2), Job("n2", nap, "s"), Job("n3", nap, "s")],
             tmp_path / "wide", 2, said.append)
    assert said.index("start wide") < said.index("start n2")
    slow = [sys.executable, "-c", "import time; time.sleep(30)"]
    bad = [sys.executable, "-c", "raise SystemExit(3)"]
    with pytest.raises(subprocess.CalledProcessError, match="broken"):
        run_jobs([Job("slow", slow, "s"), Job("broken", bad, "s")], tmp_path / "jobs", 2, said.append)
    assert not (tmp_path / "jobs" / "broken.done").exists() and not (tmp_path / "jobs" / "slow.done").exists()
    with pytest.raises(ValueError, match="needs"):
        run_jobs([Job("d", bad, "s", after=("nowhere",))], tmp_path / "jobs", 1, said.append)


def test_reproduce_full_run_is_the_second_recipe_with_every_row():
    """The full run's graph: the DAgger chain in order, every variant after round 2, ThreeDiff's rows at
    --episodes per goal type (mean and seen), the others at --episodes-other, and no job without its inputs."""
    from pathlib import Path

    from floverse_lite.evaluation.variants import VARIANTS
    from floverse_lite.experiments.reproduction import ReproduceConfig, full_jobs

    a = ReproduceConfig(train_scenes=200, episodes_per_scene=6, eval_scenes=40, episodes=200, episodes_other=100,
                        train_steps=2500, refiner_steps=300, workers=2)
    order = [j.name for j in full_jobs(a, Path("/nowhere"))]
    assert order.index("train/threediff") < order.index("eval/point/threediff-seen") < order.index("train/point_only")
    jobs = {j.name: j for j in full_jobs(a, Path("/nowhere"))}
    assert jobs["dagger/1/0"].after == jobs["dagger/1/1"].after == ("train/round0",)
    assert jobs["train/round1"].after == ("dagger/1/0", "dagger/1/1") and "--shard" in jobs["dagger/1/1"].argv
    assert jobs["dagger/2/1"].after == ("train/round1",)
    assert all(jobs[f"train/{n}"].after == ("dagger/2/0", "dagger/2/1") for n in VARIANTS)
    assert "--dagger-path" in jobs["train/round1"].argv and "none" in jobs["train/round1"].argv
    per = {n: int(j.argv[j.argv.index("--episodes-per-scene") + 1]) for n, j in jobs.items() if n.startswith("eval")}
    shard = {n: j.argv[j.argv.index("--shard") + 1] if "--shard" in j.argv else "0/1" for n, j in jobs.items()
             if n.startswith("eval")}
    assert per["eval/object/threediff"] == per["eval/image/threediff-seen"] == 5        # 200 in 40 apartments
    assert shard["eval/object/threediff"] == shard["eval/point/astar-plan"] == "0/1"
    assert per["eval/point/point_only"] == per["eval/object/threediff_wo_f"] == 5       # 100: ThreeDiff's
    assert shard["eval/point/point_only"] == shard["eval/object/threediff_wo_f-seen"] == "0/2"   # in 20 apartments
    assert "eval/image/point_only" not in jobs and "eval/object/threediff_joint_refiner" in jobs
    assert all(a in jobs for j in jobs.values() for a in j.after)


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
    for extra, says in ((["--agent", "straight", "--shard", "abc"], "--shard must be I/N with 0 <= I < N"),
                        (["--agent", str(tmp_path / "nope.pt")], "is neither a baseline")):
        assert main(base + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and says in err[0], err
    assert not (tmp_path / "o").exists()                     # refused before anything was written


def test_evaluate_sweep_option_is_the_sweeps_module_setting():
    """`evaluate --sweep NAME VALUE` (what `reproduce` runs for each sweep point) is `sweeps.sweep_config`."""
    import argparse

    import pytest

    from floverse_lite.cli import evaluate as ev
    from floverse_lite.evaluation.sweeps import sweep_config

    sub = argparse.ArgumentParser().add_subparsers()
    ev.register(sub)
    parser = sub.choices["evaluate"]
    base = ev.config_from_args(parser.parse_args(["--agent", "straight", "--scenes", "s", "--out", "o"]))
    for name, value in (("pose_xy", "0.5"), ("plan_rotate", "5"), ("plan_shift", "1")):
        args = parser.parse_args(["--agent", "straight", "--scenes", "s", "--out", "o", "--sweep", name, value])
        assert ev.config_from_args(args) == sweep_config(base, name, float(value)) != base
    with pytest.raises(ValueError, match="unknown sweep"):
        ev.config_from_args(parser.parse_args(["--agent", "a", "--scenes", "s", "--out", "o", "--sweep", "x", "1"]))
    with pytest.raises(ValueError, match="needs a number"):
        ev.config_from_args(parser.parse_args(["--agent", "a", "--scenes", "s", "--out", "o", "--sweep", "pose_xy",
                                               "far"]))


def test_bundled_full_run_tables_regenerate_and_are_the_docs_results(tmp_path):
    """The bundled full reproduction: `reproduce --tables-only --page FILE` on its records (gzipped, as bundled)
    writes the tables of docs/results.md again, to FILE (tests/test_docs.py checks the whole page)."""
    import shutil

    from floverse_lite.samples import SAMPLES_DIR

    full = SAMPLES_DIR / "results" / "full"
    for part in ("eval", "sweeps", "sequences"):
        shutil.copytree(full / part, tmp_path / part)
    page = tmp_path / "page" / "r.md"
    (tmp_path / "page").write_text("a file where the page's folder should be")
    assert main(["reproduce", "--out", str(tmp_path), "--tables-only", "--page", str(page)]) == 2
    (tmp_path / "page").unlink()
    assert main(["reproduce", "--out", str(tmp_path), "--tables-only", "--page", str(page)]) == 0
    assert not (tmp_path / "results.md").exists()

    def tables(text):        # each Markdown table with its bold title: the blocks between blank lines
        blocks = [b.strip() for b in text.split("\n\n")]
        return [f"{t}\n\n{b}" for t, b in zip(blocks, blocks[1:]) if t.startswith("**") and b.startswith("| ")]

    docs = (Path(__file__).resolve().parents[1] / "docs" / "results.md").read_text()
    again, bundled = tables(page.read_text()), tables(docs)
    assert len(again) >= 14 and set(again) <= set(bundled)    # docs/results.md also has the stage times
    assert [t for t in bundled if t not in again] == [t for t in bundled if t.startswith("**Stage times**")]
    assert (tmp_path / "sweeps.png").stat().st_size > 10_000
