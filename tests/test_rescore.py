"""Re-scoring recorded evaluations with the kit's SPL (evaluation.rescore)."""
import json
import shutil

import pytest

from floverse_lite.errors import FloverseError
from floverse_lite.evaluation.metrics import spl
from floverse_lite.evaluation.rescore import main, rescore
from floverse_lite.evaluation.runner import EvalConfig, evaluate, read_records
from floverse_lite.samples import sample_scene_dir


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """One sample apartment, three PointNav episodes of the oracle (it succeeds, so SPL is not 0)."""
    root = tmp_path_factory.mktemp("rescore")
    shutil.copytree(sample_scene_dir("apartment_0003"), root / "scenes" / "apartment_0003")
    evaluate("astar-oracle", root / "scenes", root / "eval" / "oracle", EvalConfig(episodes_per_scene=3, resolution=32),
             progress=False)
    return root


def test_rescore_gives_back_what_the_evaluator_wrote_from_records_with_the_old_spl(evaluated, tmp_path):
    work = tmp_path / "eval"
    shutil.copytree(evaluated / "eval", work)
    folder = work / "oracle"
    fresh = read_records(folder / "episodes.jsonl")
    assert all(r["success"] for r in fresh) and all(r["spl_reference"] < r["geodesic"] - 0.9 for r in fresh)
    # the records as the old evaluator wrote them: l = the geodesic to the goal point, so SPL 1.0
    old = [{**r, "spl_reference": r["geodesic"], "spl": spl(r["success"], r["geodesic"], r["path_length"])}
           for r in fresh]
    assert all(r["spl"] == 1.0 for r in old)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in old))
    res = rescore([work], evaluated / "scenes", progress=False)
    assert res["records"] == 3 and res["changed"] == 3
    again = read_records(folder / "episodes.jsonl")
    for a, b in zip(again, fresh):
        assert a["spl_reference"] == b["spl_reference"] and a["spl"] == pytest.approx(b["spl"], abs=1e-4)
        assert {k: v for k, v in a.items() if k not in ("spl", "spl_reference")} == \
               {k: v for k, v in b.items() if k not in ("spl", "spl_reference")}
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["by_goal_type"]["point"]["spl"] == pytest.approx(sum(r["spl"] for r in again) / 3)
    assert summary["by_goal_type"]["point"]["spl"] < 1.0 and summary["agent"] == "astar-oracle"
    before = (folder / "episodes.jsonl").read_text()
    assert rescore([work], evaluated / "scenes", progress=False)["changed"] == 0     # rerunnable: same files
    assert (folder / "episodes.jsonl").read_text() == before


def test_rescore_refuses_other_scenes_and_writes_nothing(evaluated, tmp_path, capsys):
    work = tmp_path / "eval"
    shutil.copytree(evaluated / "eval", work)
    before = (work / "oracle" / "episodes.jsonl").read_text()
    wrong = tmp_path / "wrong"
    shutil.copytree(sample_scene_dir("apartment_0000"), wrong / "apartment_0003")   # another apartment, same name
    with pytest.raises(FloverseError, match="not the scenes it ran in"):
        rescore([work], wrong, progress=False)
    assert (work / "oracle" / "episodes.jsonl").read_text() == before
    assert main([str(work), "--scenes", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: no scene folder")
