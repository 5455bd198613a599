"""`develop`: a variant against the bundled planner on the development apartments, never the evaluation set."""
import json
import shutil

import pytest

from floverse_lite.errors import FloverseError

from floverse_lite.cli import main
from floverse_lite.samples import SAMPLES_DIR, THREEDIFF_CHECKPOINT, sample_scene_dir

# one development apartment, one episode per goal type, 5 waypoints of small images: the loop, not the figures
SMALL = ["--dev-n", "1", "--episodes-per-scene", "1", "--resolution", "32", "--max-steps", "5", "--samples", "2",
         "--batch", "1"]
TINY = ["--checkpoint", str(THREEDIFF_CHECKPOINT), "--goal-types", "point,object", *SMALL]


def test_develop_reports_the_variant_against_the_baseline_on_the_same_episodes(tmp_path, capsys):
    data = str(SAMPLES_DIR / "dataset")
    run = tmp_path / "variant"
    assert main(["develop", "--data", data, "--out", str(run), *TINY]) == 0
    # the development apartment was generated beside the run, with its own seed
    meta = json.loads((tmp_path / "dev_scenes" / "apartment_70000" / "scene.json").read_text())["meta"]
    assert meta["seed"] == 70000 and meta["config"]["storeys"] == 1
    report = (run / "dev_report.md").read_text()
    assert report in capsys.readouterr().out
    for goal in ("PointNav", "ObjectNav"):
        assert f"## {goal}" in report and f"**{goal}, on the same episodes**" in report
    assert "## ImageNav" not in report
    assert "| variant (2 samples) | 1 |" in report and "| threediff (2 samples) | 1 |" in report   # both, labelled
    paired = [line for line in report.splitlines() if line.startswith("| variant | threediff | 1 |")]
    assert len(paired) == 2                                                               # one per goal type
    # the same checkpoint on the same episodes: the same outcome, so no discordant episode and p = 1
    assert all(line.endswith("| 0 | 0 | p = 1.00 |") for line in paired)
    # the baseline ran once, cached beside the run, and both ran the same episode ids
    [cache] = (tmp_path / "dev_eval").iterdir()
    assert cache.name.startswith("threediff_")
    for goal in ("point", "object"):
        ids = [{json.loads(s)["episode_id"] for s in open(d / goal / "episodes.jsonl")}
               for d in (run / "dev_eval", cache)]
        assert ids[0] == ids[1] and len(ids[0]) == 1
    # a second variant reuses the baseline's records (its episodes file is not appended to)
    before = (cache / "point" / "episodes.jsonl").read_text()
    assert main(["develop", "--data", data, "--out", str(tmp_path / "other"), *TINY]) == 0
    assert (cache / "point" / "episodes.jsonl").read_text() == before
    assert len(list((tmp_path / "dev_eval").iterdir())) == 1


def test_develop_refuses_the_evaluation_apartments(tmp_path, capsys):
    data = str(SAMPLES_DIR / "dataset")
    named = tmp_path / "by_name"
    shutil.copytree(sample_scene_dir("apartment_0000"), named / "apartment_50003")
    seeded = tmp_path / "by_seed"
    shutil.copytree(sample_scene_dir("apartment_0000"), seeded / "apartment_0000")
    path = seeded / "apartment_0000" / "scene.json"
    scene = json.loads(path.read_text())
    scene["meta"]["seed"] = 50039
    path.write_text(json.dumps(scene))
    for folder in (named, seeded):
        assert main(["develop", "--data", data, "--out", str(tmp_path / "run"), "--dev-scenes", str(folder),
                     *TINY]) == 2
        assert "is an evaluation apartment" in capsys.readouterr().err
    assert not (tmp_path / "run" / "dev_report.md").exists()


def test_develop_trains_with_train_options_then_skips_a_finished_run(tmp_path, capsys):
    import torch

    run = tmp_path / "short"
    argv = ["develop", "--data", str(SAMPLES_DIR / "dataset"), "--out", str(run), "--steps", "2", "--batch-size",
            "4", "--eval-every", "2", "--threads", "1", "--goal-types", "point", *SMALL]
    assert main(argv) == 0
    assert "2 steps on" in capsys.readouterr().out
    assert torch.load(run / "checkpoint.pt", weights_only=True)["step"] == 2
    assert json.loads((run / "develop_train.json").read_text())["steps"] == 2
    stamp = (run / "checkpoint.pt").stat().st_mtime_ns
    assert main(argv) == 0                               # finished with the same options: no training again
    out = capsys.readouterr().out
    assert "steps on" not in out and "| short | threediff | 1 |" in out
    assert (run / "checkpoint.pt").stat().st_mtime_ns == stamp


def _run_folder(root, name, outcomes, seconds=None):
    """A develop run folder with PointNav records: outcomes a string of s (success) / c (collisions) / t (steps)."""
    import json

    folder = root / name
    (folder / "dev_eval" / "point").mkdir(parents=True)
    lines = [json.dumps({"episode_id": f"e{i}", "goal_type": "point", "success": o == "s", "spl": 0.9 * (o == "s"),
                         "collisions": {"s": 1, "c": 16, "t": 3}[o],
                         "steps": 50, "failure": {"s": "", "c": "collisions", "t": "steps"}[o]})
             for i, o in enumerate(outcomes)]
    (folder / "dev_eval" / "point" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    if seconds is not None:
        (folder / "log.csv").write_text(f"step,loss,seconds\n100,0.1,{seconds / 2}\n200,0.1,{seconds}\n")
    return folder


def test_the_recipe_table_reads_runs_and_tests_each_against_its_reference(tmp_path):
    from floverse_lite.evaluation.development import recipe_row, recipe_table

    base = recipe_row(_run_folder(tmp_path, "base", "sccccctsss"))
    new = recipe_row(_run_folder(tmp_path, "new", "ssssssscss", seconds=600))
    assert base["train_minutes"] is None and new["train_minutes"] == 10.0
    table = recipe_table([("base", "bundled", base, None), ("new", "depth only", new, "base")])
    lines = table.splitlines()
    assert lines[0].startswith("| variant | change | train min | PointNav SR / SPL (n) | collisions / ep")
    assert lines[2] == "| base | bundled | - | 40.0 / 36.0 (10) | 8.7 | 5 of 6 | - | - |"
    # new solves e1-e6 where base failed, base e7 where new failed: exact McNemar p = 2 * (1 + 7) / 2**7 = 0.125
    assert lines[3] == "| new | depth only | 10 | 90.0 / 81.0 (10) | 2.5 | 1 of 1 | base | PointNav 6/1, p = 0.12 |"
    with pytest.raises(ValueError, match="not a row"):
        recipe_table([("new", "x", new, "nobody")])
    with pytest.raises(FloverseError, match="no development records"):
        recipe_row(tmp_path / "empty")


def test_two_runs_checkpoints_as_baselines_get_caches_of_their_own(tmp_path):
    """RUN/checkpoint.pt files are named by their run folder: one run's cached records are never another's."""
    from floverse_lite.evaluation.development import run_development
    from floverse_lite.evaluation.runner import EvalConfig

    scenes = tmp_path / "dev_scenes"
    shutil.copytree(sample_scene_dir("apartment_0003"), scenes / "apartment_0003")
    cfg = EvalConfig(goal_types=("point",), episodes_per_scene=1, resolution=32)
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        shutil.copy(THREEDIFF_CHECKPOINT, tmp_path / run / "checkpoint.pt")
    out = run_development(tmp_path / "a" / "checkpoint.pt", tmp_path / "b" / "checkpoint.pt", scenes,
                          tmp_path / "a" / "dev_eval", tmp_path / "cache", cfg, variant_name="a", progress=False)
    assert out["baseline"][0] == "b" and [p.name.split("_")[0] for p in (tmp_path / "cache").iterdir()] == ["b"]


def test_the_docs_say_what_the_visited_channel_gives():
    """docs/threediff.md reads the visited-channel rows of the recipe table in words: each claim checked against
    the bundled records (results/development/threediff_6*, threediff_visited*)."""
    from floverse_lite.evaluation.development import recipe_row
    from floverse_lite.evaluation.metrics import paired

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    dev = SAMPLES_DIR / "results" / "development"
    rows = {n: recipe_row(dev / n)["records"] for n in
            ("threediff", "threediff_6", "threediff_visited", "threediff_6_seen", "threediff_visited_seen")}

    def pair(a, b, g):
        return paired([r for r in rows[a] if r["goal_type"] == g], [r for r in rows[b] if r["goal_type"] == g])

    def ends(name, g, why):
        return sum(r["failure"] == why for r in rows[name] if r["goal_type"] == g and not r["success"])

    assert ("it is level on object and image goals and below on PointNav, within noise on every goal type"
            in page)
    for g in ("point", "object", "image"):
        t = pair("threediff_6", "threediff_visited", g)
        assert t["n"] == 120 and t["p"] > 0.05
        assert (t["sr_b"] < t["sr_a"]) if g == "point" else abs(t["sr_b"] - t["sr_a"]) <= 0.05
    assert "end less often at the 16th collision and more often at the 500th step" in page
    for g in ("object", "image"):
        assert ends("threediff_visited", g, "collisions") < ends("threediff_6", g, "collisions")
        assert ends("threediff_visited", g, "steps") > ends("threediff_6", g, "steps")
    assert "(`threediff_visited_seen` against `threediff_6_seen`), it is again no better on any goal type" in page
    assert all(pair("threediff_6_seen", "threediff_visited_seen", g)["sr_b"] <= pair(
        "threediff_6_seen", "threediff_visited_seen", g)["sr_a"] for g in ("point", "object", "image"))
    # the fp16 file and the fp32 run of the same planner on the episodes they share
    assert "the two differ on only a few" in page
    for g in ("point", "object", "image"):
        t = pair("threediff", "threediff_6", g)
        assert t["n"] == 40 and t["only_a"] + t["only_b"] <= 6


def test_the_docs_say_what_the_rooms_channel_gives():
    """docs/threediff.md reads the rooms-channel rows of the recipe table in words: each claim checked against
    the bundled records (results/development/threediff_rooms*, rooms_control*)."""
    from floverse_lite.evaluation.development import recipe_row
    from floverse_lite.evaluation.metrics import paired

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    dev = SAMPLES_DIR / "results" / "development"
    names = ("threediff_6", "rooms_control", "threediff_rooms", "rooms_control_s1", "threediff_rooms_s1",
             "rooms_control_seen", "threediff_rooms_seen")
    rows = {n: recipe_row(dev / n)["records"] for n in names}

    def pair(a, b, g):
        t = paired([r for r in rows[a] if r["goal_type"] == g], [r for r in rows[b] if r["goal_type"] == g])
        assert t["n"] == 120
        return t

    from floverse_lite.evaluation.metrics import across_runs

    for n in ("rooms_control_s2", "threediff_rooms_s2", *(f"{a}_s{k}_seen" for a in ("rooms_control", "threediff_rooms")
                                                           for k in (1, 2))):
        rows[n] = recipe_row(dev / n)["records"]
    seeds = ("", "_s1", "_s2")

    def over(g, sfx=""):
        return across_runs([([r for r in rows[f"rooms_control{s}{sfx}"] if r["goal_type"] == g],
                             [r for r in rows[f"threediff_rooms{s}{sfx}"] if r["goal_type"] == g]) for s in seeds])

    assert "the `_s1` and `_s2` rows repeat both with training seeds 1 and 2" in page
    assert "The two controls differ" not in page and "the controls of seeds 0 and 1 differ from each other" in page
    assert all(pair("rooms_control", "rooms_control_s1", g)["p"] < 0.05 for g in ("point", "object", "image"))
    assert "seed 0's is below the bundled planner on point and object goals, significantly" in page
    for g in ("point", "object"):
        t = pair("threediff_6", "rooms_control", g)
        assert t["sr_b"] < t["sr_a"] and t["p"] < 0.05
    assert "With every seed it is above its control on object goals, significantly with seeds 0 and 2" in page
    for s, sig in zip(seeds, (True, False, True)):
        t = pair(f"rooms_control{s}", f"threediff_rooms{s}", "object")
        assert t["sr_b"] > t["sr_a"] and (t["p"] < 0.05) == sig
    assert ("the gain is significant on the pooled episodes, not with the seeds as the unit"
            in page)
    r = over("object")
    assert r["k"] == 3 and r["p_pooled"] < 0.05 < r["p"]
    assert ("With the seen check it is above its control on object goals with every seed, and there the gain is "
            "significant with the seeds as the unit too") in page
    r = over("object", "_seen")
    assert all(x > 0 for x in r["gains"]) and r["p"] < 0.05
    assert ("The object-goal gain lies in the categories the prior counts; on the few episodes of unseen "
            "categories, whose channel reads zeros, it gains nothing") in page
    for sfx in ("", "_seen"):
        by = {w: across_runs([([r for r in rows[f"rooms_control{s}{sfx}"] if r["goal_type"] == "object"
                                and r["category_seen"] is w],
                               [r for r in rows[f"threediff_rooms{s}{sfx}"] if r["goal_type"] == "object"
                                and r["category_seen"] is w]) for s in seeds]) for w in (True, False)}
        assert all(x > 0 for x in by[True]["gains"]) and by[True]["p_pooled"] < 0.05
        assert by[False]["mean"] <= 0 and by[False]["only_b"] <= by[False]["only_a"]
    assert "Image goals, whose channel reads zeros, gain with every seed as well, within noise with the seeds" in page
    r = over("image")
    assert all(x > 0 for x in r["gains"]) and r["p"] > 0.05
    assert "point goals neither gain nor lose" in page
    r = over("point")
    assert r["p"] > 0.05 and r["p_pooled"] > 0.05
    assert "emptying its prior at evaluation, so that the channel reads zeros (`_zeroed`), costs it object goals" in page
    assert "with both seeds tried, significantly with seed 0" in page
    for n, zeroed, sig in (("threediff_rooms", "threediff_rooms_zeroed", True),
                           ("threediff_rooms_s1", "threediff_rooms_s1_zeroed", False)):
        rows[zeroed] = recipe_row(dev / zeroed)["records"]
        t = pair(n, zeroed, "object")
        assert t["sr_b"] < t["sr_a"] and (t["p"] < 0.05) == sig
    assert ("it is above its control on object goals and below on image and point goals, each within noise"
            in page)
    for g, above in (("object", True), ("image", False), ("point", False)):
        t = pair("rooms_control_seen", "threediff_rooms_seen", g)
        assert (t["sr_b"] > t["sr_a"]) == above and t["p"] > 0.05


def test_the_docs_say_what_the_image_rooms_variant_gives():
    """docs/threediff.md reads the image-rooms study (results/development/*image_rooms*, `frontpage.
    IMAGE_ROOMS_SEEDS`) in words: each claim checked against the bundled records."""
    from floverse_lite.evaluation.development import recipe_row
    from floverse_lite.evaluation.metrics import across_runs, paired

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    dev = SAMPLES_DIR / "results" / "development"

    def recs(name, g):
        return [r for r in recipe_row(dev / name)["records"] if r["goal_type"] == g]

    seen = [(recs(f"image_rooms_control{s}_seen", "image"), recs(f"threediff_image_rooms{s}_seen", "image"))
            for s in ("", "_s1", "_s2")]
    assert "Image goals fail the seen check by searching (they run out of the 500 steps)" in page
    for rs in (seen[0][0], seen[0][1]):
        fails = [r["failure"] for r in rs if not r["success"]]
        assert fails.count("steps") > 0.8 * len(fails)
    assert ("With the seen check the variant finds more image goals** with every seed, significantly with seeds 0 "
            "and 1; over the seeds the gain is significant on the pooled episodes, not with the seeds as the unit, "
            "whose gains spread widely (seed 2's is small)") in page
    tests = [paired(a, b) for a, b in seen]
    assert all(t["n"] == 120 and t["sr_b"] > t["sr_a"] for t in tests)
    assert [t["p"] < 0.05 for t in tests] == [True, True, False]
    r = across_runs(seen)
    assert r["p_pooled"] < 0.05 < r["p"] and min(r["gains"]) < r["mean"] / 2
    assert ("With the paper's mean of 30 (seed 0) it is level with its control on every goal type**, within noise: "
            "the shading costs point and object goals nothing, and does not lift image goals without the seen "
            "check") in page
    for g in ("point", "object", "image"):
        t = paired(recs("image_rooms_control", g), recs("threediff_image_rooms", g))
        assert t["n"] == 120 and t["p"] > 0.05 and t["sr_b"] >= t["sr_a"] - 0.02
    assert "where both rows of a seed ran it (seed 0 only)" in page
    assert not (dev / "threediff_image_rooms_s1").is_dir() and not (dev / "image_rooms_control_s1").is_dir()
