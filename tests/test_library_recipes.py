"""Every recipe of docs/library.md runs as written: each ```python block, in a temporary working folder (the
temporary folder of `tempfile` there too), then a check that it made what its text says it makes."""
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "library.md"


def recipes() -> dict[str, str]:
    """{section heading: its one python block} for every "## " section of docs/library.md that holds code."""
    out = {}
    for section in re.split(r"^## ", DOC.read_text(), flags=re.M)[1:]:
        title = section.splitlines()[0].strip()
        blocks = re.findall(r"^```python\n(.*?)^```", section, flags=re.M | re.S)
        assert len(blocks) <= 1, f"recipe {title!r} holds {len(blocks)} python blocks; one per recipe"
        if blocks:
            out[title] = blocks[0]
    return out


def _fraction(x) -> bool:
    return isinstance(x, float) and 0.0 <= x <= 1.0


def check_astar(ns, tmp):
    path, way = ns["path"], ns["waypoints"]
    assert path.found and path.length > 5.0                               # westmost to eastmost: metres across
    gaps = np.linalg.norm(np.diff(way, axis=0), axis=1)
    assert len(way) == math.ceil(path.length / 0.10 - 1e-9) + 1           # every 10 cm of arc length
    assert (gaps <= 0.10 + 1e-9).all() and np.isclose(gaps, 0.10).mean() > 0.8   # chords: shorter at bends
    assert np.allclose(way[0], ns["start"]) and np.allclose(way[-1], ns["goal"])
    assert ns["maps"].navmap.is_free(way).mean() > 0.95                  # on navigable space (cell centres)
    png = ns["png"]
    assert png.parent == tmp and png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def check_env(ns, tmp):
    records, s = ns["records"], ns["s"]
    assert len(records) == s["n"] == 4 and len({r["episode_id"] for r in records}) == 4
    assert _fraction(s["sr"]) and _fraction(s["spl"]) and s["spl"] <= s["sr"]
    for r in records:
        assert _fraction(r["spl"]) and (r["spl"] > 0) == r["success"] and r["path_length"] > 0
        assert r["failure"] in ("", "collisions", "steps") and (r["failure"] == "") == r["success"]
        assert 1 <= r["steps"] <= 60                     # env steps: one action of 8 waypoints each
    assert s["sr"] >= 0.5                                # the oracle follows a true shortest path


def check_closed_loop(ns, tmp):
    results = ns["results"]
    assert list(results) == ["ThreeDiff, mean of 30 (paper)", "ThreeDiff + seen check (kit)"]
    ids = [sorted(r["episode_id"] for r in recs) for recs in results.values()]
    assert ids[0] == ids[1] and len(ids[0]) == 4                          # the same four episodes
    for recs in results.values():
        assert all(r["agent"] == "threediff" and r["goal_type"] == "point" for r in recs)
        s = ns["summarize"](recs)
        assert _fraction(s["sr"]) and _fraction(s["spl"]) and 0 < s["steps_mean"] <= 500
    assert not list(tmp.rglob("*.jsonl"))                                 # records in memory, no folder


def check_own_agent(ns, tmp):
    mine, base = ns["mine"], ns["base"]
    assert len(mine) == len(base) == 6
    assert {r["agent"] for r in mine} == {"plan-once"} and {r["agent"] for r in base} == {"astar-plan"}
    assert sorted(r["episode_id"] for r in mine) == sorted(r["episode_id"] for r in base)
    table = ns["paired_table"]([("plan-once (mine)", mine, "A* on the plan (kit)", base)], goal="point")
    row = table.strip().splitlines()[-1].split("|")[1:-1]
    n, sr_a, sr_b, only_a, only_b, p = (c.strip() for c in row[2:])
    assert p.startswith(("p = ", "p < ")) and 0 < float(p[4:]) <= 1                     # "p = 0.50", "p < 0.001"
    assert int(n) == 6 and 0 <= float(sr_a) <= 100 and 0 <= float(sr_b) <= 100
    assert float(sr_a) == pytest.approx(100 * np.mean([r["success"] for r in mine]), abs=0.05)


def check_training(ns, tmp):
    run, log, s = ns["run"], ns["log"], ns["s"]
    assert run["step"] == 40 and Path(run["checkpoint"]).is_file()
    assert Path(run["checkpoint"]).resolve().parent == (tmp / "my_run").resolve()
    assert [row["step"] for row in log] == [20, 40] and log[-1]["loss"] < log[0]["loss"]
    assert all(math.isfinite(row["heldout_loss"]) and -1 <= row["heldout_cosine"] <= 1 for row in log)
    assert s["n"] == 2 and _fraction(s["sr"]) and s["steps_mean"] > 0   # it walked


def check_import(ns, tmp):
    report, plan = ns["report"], ns["plan"]
    assert (tmp / "my_house" / "scene.json").is_file() and (tmp / "my_house" / "mesh.glb").is_file()
    assert len(report.levels) == 1 and report.levels[0].navigable_area > 50 and report.levels[0].n_kept > 10
    assert plan.resolution == pytest.approx(0.025) and (plan.image == 0).any()
    assert ns["png"].parent == tmp and ns["png"].is_file()


def check_sequence(ns, tmp):
    records, summary = ns["records"], ns["summary"]
    assert [r["goal_index"] for r in records] == [0, 1, 2] * 2
    assert [r.get("memory_kept") for r in records] == [None, True, True] * 2          # the explorer keeps its map
    assert [r["goal_type"] for r in records[:3]] == ["point", "object", "image"]
    assert summary["goals"]["all"]["n"] == 6 and summary["sequences"]["n"] == 2
    assert _fraction(summary["goals"]["all"]["sr"]) and _fraction(summary["sequences"]["all_reached"])


CHECKS = {"1.": check_astar, "2.": check_env, "3.": check_closed_loop, "4.": check_own_agent, "5.": check_training,
          "6.": check_import, "7.": check_sequence}


def test_every_recipe_has_a_check():
    titles = list(recipes())
    assert [t.split()[0] for t in titles] == list(CHECKS), titles


@pytest.mark.parametrize("title", list(recipes()), ids=lambda t: t.split()[0].rstrip("."))
def test_recipe_runs_and_makes_what_it_says(title, tmp_path, monkeypatch, capsys):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))        # the recipes' "temporary folder"
    ns = {"__name__": "recipe"}
    exec(compile(recipes()[title], f"docs/library.md: {title}", "exec"), ns)
    printed = capsys.readouterr().out
    assert printed.strip(), f"recipe {title!r} printed nothing"
    CHECKS[title.split()[0]](ns, tmp_path)
