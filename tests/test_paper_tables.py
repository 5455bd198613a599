"""The paper's tables as notebooks 10 and 10b show them (evaluation.tables, KIT_ROW_LABELS and friends), on
small evaluation folders written here and on the full run's bundled records."""
import json

import pytest

from floverse_lite.evaluation.metrics import paired, summarize
from floverse_lite.evaluation.runner import folder_records
from floverse_lite.evaluation.tables import (KIT_ROW_LABELS, failure_causes_table, paired_in_folder, paired_phrase,
                                             reproduced_paper_table, spl_spread_table, two_folders_table)
from floverse_lite.samples import SAMPLES_DIR


def _record(i, success, goal="point", failure=None, collisions=0, spl=0.9):
    return {"episode_id": f"apt_{i:04d}_{goal}", "goal_type": goal, "success": success, "spl": spl if success else 0.0,
            "failure": "" if success else failure, "collisions": 0 if success else collisions, "steps": 100, "spl_reference": 5.0, "geodesic": 6.0}


def _write(folder, records):
    folder.mkdir(parents=True)
    with open(folder / "episodes.jsonl", "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    s = summarize(records)
    (folder / "summary.json").write_text(json.dumps({"labels": {}, "by_goal_type": {records[0]["goal_type"]: s}}))


@pytest.fixture
def evals(tmp_path):
    a = [_record(i, i % 2 == 0, failure="collisions", collisions=16) for i in range(10)]       # 5 of 10
    b = [_record(i, i < 8, failure="steps", collisions=1) for i in range(10)]                 # 8 of 10
    _write(tmp_path / "point" / "threediff", a)
    _write(tmp_path / "point" / "threediff-seen", b)
    return tmp_path


def test_reproduced_table_labels_rows_and_reads_summaries(evals):
    t4 = reproduced_paper_table(4, evals)
    assert "**Table 4: PointNav baselines (the paper's numbering)**" in t4
    assert f"| {KIT_ROW_LABELS['threediff']} | 50.0 [" in t4 and "(n=10) |" in t4
    assert f"| {KIT_ROW_LABELS['threediff-seen']} | 80.0 [" in t4
    assert "| *ThreeDiff, reported (paper, HM3D)* | *38.1 / 32.5* |" in t4
    assert "| Straight line to the goal (kit baseline) | - |" in t4          # not run: a dash
    assert "Table 7: the refiner" in reproduced_paper_table(7, evals)


def test_paired_helpers_count_discordant_episodes(evals):
    t = paired_in_folder(evals, "point", "threediff-seen", "threediff")
    assert (t["n"], t["only_a"], t["only_b"]) == (10, 4, 1)      # episodes 1, 3, 5, 7 only b; 8 only a
    phrase = paired_phrase(t)
    assert phrase.startswith("80.0 against 50.0 on the 10 episodes both ran (4 solved only by the first, 1 only")
    assert paired_phrase({**t, "p": 0.0004}).endswith("McNemar p < 0.001)")
    assert paired_phrase({**t, "p": 0.0042}).endswith("McNemar p = 0.004)")


def test_failure_and_spl_tables(evals):
    f = failure_causes_table(evals, ("threediff", "threediff-seen"), goals=("point",))
    assert f"| {KIT_ROW_LABELS['threediff']} | point | 10 | 5 | 5 | 0 | 8.00 |" in f
    assert f"| {KIT_ROW_LABELS['threediff-seen']} | point | 10 | 2 | 0 | 2 | 0.20 |" in f
    s = spl_spread_table(evals, ("threediff",))
    assert f"| {KIT_ROW_LABELS['threediff']} (PointNav) |" not in s and "| 5 | 0.900 | 0.900 | 0.900 | 0% |" in s


def test_two_folders_table_on_the_bundled_records():
    full, fp16 = SAMPLES_DIR / "results" / "full_norooms" / "eval", SAMPLES_DIR / "results" / "norooms_fp16" / "eval"
    if not (full / "point" / "threediff").is_dir():
        pytest.skip("no bundled full-run records")
    t = paired(folder_records(full / "point" / "threediff"), folder_records(fp16 / "point" / "threediff"))
    table = two_folders_table(full, fp16, "fp32", "fp16", ("threediff",), goals=("point",))
    assert (f"| {KIT_ROW_LABELS['threediff']} | point | {t['n']} | {100 * t['sr_a']:.1f} | {100 * t['sr_b']:.1f} | "
            f"{t['only_a']} | {t['only_b']} |") in table


def test_starts_facing_goal_keep_their_distance_and_face_the_goal():
    import numpy as np

    from floverse_lite.geometry.navmap import NavMap
    from floverse_lite.notebook import starts_facing_goal

    path = SAMPLES_DIR / "dataset" / "scenes" / "apartment_0012" / "navmap_0.png"
    if not path.is_file():
        pytest.skip("no bundled sample navmap")
    nav, goal = NavMap.load(path), np.array([6.96, 4.42])
    starts = starts_facing_goal(nav, goal, 6, 3.0, np.random.default_rng(0))
    assert starts.shape == (6, 3) and (np.linalg.norm(starts[:, :2] - goal, axis=1) > 3.0).all()
    heading = np.stack([np.cos(starts[:, 2]), np.sin(starts[:, 2])], 1)
    to_goal = (goal - starts[:, :2]) / np.linalg.norm(goal - starts[:, :2], axis=1, keepdims=True)
    assert np.allclose((heading * to_goal).sum(1), 1.0)
    cells = nav.frame.world_to_pixel(starts[:, :2]).astype(int)
    assert nav.free[cells[:, 0], cells[:, 1]].all()
