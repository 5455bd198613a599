"""The sampler grid (experiments.samplers): its runs share episodes, its rows pair each setting with the preset."""
import gzip
import json

from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.evaluation.runner import EvalConfig, folder_records
from floverse_lite.experiments.commands import evaluate_argv
from floverse_lite.samples import THREEDIFF_CHECKPOINT
from floverse_lite.experiments.samplers import PRESET, bundle_records, grid_markdown, grid_rows, grid_runs, \
    grid_settings


def _record(i, success, goal="point"):
    return {"episode_id": f"apartment_70000_{i:04d}_{goal}", "goal_type": goal, "success": success,
            "spl": 0.8 if success else 0.0, "collisions": 0 if success else 16, "steps": 100, "inferences": 12,
            "failure": "" if success else "collisions", "positions": [[0.0, 0.0]] * 3}


def _write(folder, records):
    folder.mkdir(parents=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def test_settings_put_the_preset_first_and_cover_the_grid():
    s = grid_settings()
    assert s[0].key == PRESET and len(s) == 12 and len({x.key for x in s}) == 12
    assert "paper" in s[0].label and "paper" not in s[1].label


def test_runs_differ_only_in_the_sampling_protocol(tmp_path):
    base = EvalConfig(goal_types=("point", "object"), episodes_per_scene=4, seed=3)
    runs = grid_runs("ckpt.pt", "scenes", tmp_path, base)
    assert len(runs) == 24 and len({r.out for _, _, r in runs}) == 24
    for agg, s, run in runs:
        c = run.config
        assert (c.goal_types, c.episodes_per_scene, c.seed) == (base.goal_types, 4, 3)
        p = c.protocol
        assert (p.aggregation, p.sampler, p.n_samples) == (agg, s.sampler, s.n_samples)
        assert p.denoise_steps == (None if s.key == PRESET else s.steps)
        line = evaluate_argv(run)
        assert ("--samples" in line) == (s.n_samples != ProtocolConfig().n_samples)


def test_rows_pair_each_setting_with_the_preset(tmp_path):
    runs = grid_runs("ckpt.pt", "scenes", tmp_path, EvalConfig(), aggregations=("mean",))
    preset, fewer = runs[0][2], next(r for _, s, r in runs if s.key == ("ddim", 3, 30))
    _write(tmp_path / "mean" / "ddpm_10_n30", [_record(i, i < 6) for i in range(10)])
    _write(tmp_path / "mean" / "ddim_3_n30", [_record(i, i < 3 or i == 9) for i in range(10)])
    assert preset.out.endswith("ddpm_10_n30") and fewer.out.endswith("ddim_3_n30")
    rows = grid_rows(runs)
    assert [r["setting"].key for r in rows] == [PRESET, ("ddim", 3, 30)]
    assert rows[0]["paired"] is None and rows[0]["sr"] == 60.0 and rows[0]["collision_failures"] == 4
    c = rows[1]["paired"]
    assert (c["n"], c["only_a"], c["only_b"]) == (10, 1, 3) and rows[1]["sr"] == 40.0
    table = grid_markdown(rows)
    assert "-20.0 (1 won, 3 lost)" in table and "mean of N samples (paper)" in table


def test_bundled_records_keep_all_but_positions(tmp_path):
    runs = grid_runs("ckpt.pt", "scenes", tmp_path / "runs", EvalConfig(), aggregations=("seen",))
    _write(tmp_path / "runs" / "seen" / "ddpm_10_n30", [_record(i, i % 2 == 0) for i in range(4)])
    here = {"fingerprint": {"kind": "checkpoint", "path": str(THREEDIFF_CHECKPOINT)}, "batch": 8}
    (tmp_path / "runs" / "seen" / "ddpm_10_n30" / "run.json").write_text(json.dumps(here))
    written = bundle_records(runs, tmp_path / "bundle")
    assert [w.name for w in written] == ["ddpm_10_n30"]
    back = folder_records(written[0])
    assert len(back) == 4 and all("positions" not in r for r in back)
    assert [r["success"] for r in back] == [True, False, True, False]
    assert gzip.decompress((written[0] / "episodes.jsonl.gz").read_bytes()).count(b"\n") == 4
    run = json.loads((written[0] / "run.json").read_text())                 # no machine's absolute path
    assert run["fingerprint"]["path"] == "data_samples/threediff.pt" and run["batch"] == 8
