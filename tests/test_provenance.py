"""Runs that know what made them: run folders store their settings and the agent's fingerprint, a changed
rerun is refused naming the change, `overwrite` starts afresh, a failed first run never blocks the next."""
import functools
import importlib
import json
import shutil
import sys

import pytest

from floverse_lite import provenance
from floverse_lite.errors import FloverseError
from floverse_lite.evaluation.learned import learned_factory
from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.evaluation.runner import EvalConfig, evaluate, read_records, write_summary
from floverse_lite.provenance import RunMismatch
from floverse_lite.samples import SAMPLES_DIR, THREEDIFF_CHECKPOINT, THREEDIFF_WO_F_CHECKPOINT

ROUTE, NONE = THREEDIFF_CHECKPOINT, THREEDIFF_WO_F_CHECKPOINT    # two planners of different sizes (plan view, none)
CFG = EvalConfig(episodes_per_scene=1, resolution=32)                       # one episode per scene
LEARNED = EvalConfig(episodes_per_scene=1, resolution=32, protocol=ProtocolConfig(n_samples=2, max_steps=5))
FULL = SAMPLES_DIR / "results" / "full" / "eval"

AGENT_SOURCE = '''
from floverse_lite.evaluation.baselines import StraightAgent


class MyAgent(StraightAgent):
    """A user's agent: the straight line, under its own name."""

    name = "mine"


def factory(maps, camera, config):
    return MyAgent()
'''


@pytest.fixture()
def scenes(tmp_path):
    root = tmp_path / "scenes"
    shutil.copytree(SAMPLES_DIR / "scenes" / "apartment_0003", root / "apartment_0003")
    return root


@pytest.fixture()
def user_agent(tmp_path, monkeypatch):
    """A user's agent module in tmp_path (importable as `my_agent`); returns (module, its source file)."""
    src = tmp_path / "user" / "my_agent.py"
    src.parent.mkdir()
    src.write_text(AGENT_SOURCE)
    monkeypatch.syspath_prepend(str(src.parent))
    sys.modules.pop("my_agent", None)
    yield importlib.import_module("my_agent"), src
    sys.modules.pop("my_agent", None)


def _positions(out):
    return {r["episode_id"]: r["positions"] for r in read_records(out / "episodes.jsonl")}


# ----------------------------------------------------------------------------- the module


def test_differences_name_each_field_and_let_growing_fields_grow():
    old = {"agent": "a", "config": {"seed": 0, "episodes_per_scene": 5, "protocol": {"n_samples": 30}},
           "batch": 8, "fingerprint": {"sha256": "0" * 64}}
    new = {"agent": "a", "config": {"seed": 1, "episodes_per_scene": 6, "protocol": {"n_samples": 4}},
           "batch": 1, "fingerprint": {"sha256": "f" * 64}, "added": True}
    diff = provenance.differences(old, new, ignore=("batch",), grows=("config.episodes_per_scene",))
    assert diff == ["config.seed: 0 -> 1", "config.protocol.n_samples: 30 -> 4",
                    f"fingerprint.sha256: '{'0' * 12}...' -> '{'f' * 12}...'"]
    shrink = provenance.differences(old, {**old, "config": {**old["config"], "episodes_per_scene": 4}},
                                    grows=("config.episodes_per_scene",))
    assert shrink == ["config.episodes_per_scene: 5 -> 4 (it may grow, not shrink)"]
    assert provenance.differences(old, old) == []


def test_file_hash_is_the_content_and_fingerprints_name_what_made_them(tmp_path, user_agent):
    a = tmp_path / "a.bin"
    a.write_bytes(b"x" * (provenance.HASH_CHUNK + 3))                     # more than one chunk
    import hashlib

    assert provenance.file_sha256(a) == hashlib.sha256(a.read_bytes()).hexdigest()
    fp = provenance.checkpoint_fingerprint(a)
    assert fp["bytes"] == provenance.HASH_CHUNK + 3 and fp["sha256"] == provenance.file_sha256(a)
    with pytest.raises(FloverseError, match="does not exist"):
        provenance.checkpoint_fingerprint(tmp_path / "missing.pt")
    module, src = user_agent
    code = provenance.code_fingerprint(module.factory)
    assert code["name"] == "my_agent.factory" and code["sha256"] == provenance.file_sha256(src)
    assert provenance.code_fingerprint(module.MyAgent())["name"] == "my_agent.MyAgent"      # an instance: its class
    assert provenance.code_fingerprint(functools.partial(module.factory))["name"] == "my_agent.factory"


def test_a_trained_run_is_named_by_its_folder(tmp_path):
    for generic in ("checkpoint.pt", "ckpt.pt", "model.pt", "last.pt"):
        assert provenance.run_name(tmp_path / "abl_no_plan" / generic) == "abl_no_plan"
        assert learned_factory(tmp_path / "abl_no_plan" / generic).label == "abl_no_plan"
    assert provenance.run_name(SAMPLES_DIR / "threediff.pt") == "threediff"
    assert learned_factory(tmp_path / "abl" / "checkpoint.pt", refine=False).label == "abl-no-refiner"
    assert learned_factory(ROUTE, label="mine").label == "mine"


# ----------------------------------------------------------------------------- evaluate


def test_changed_agent_source_is_refused_and_a_fresh_folder_runs(tmp_path, scenes, user_agent):
    module, src = user_agent
    out = tmp_path / "out"
    evaluate(module.factory, scenes, out, CFG, progress=False, label="mine")
    run = json.loads((out / "run.json").read_text())
    assert run["fingerprint"]["name"] == "my_agent.factory" and run["kit"] == provenance.kit_version()
    assert evaluate(module.factory, scenes, out, CFG, progress=False, label="mine")["episodes"] == 1   # unchanged
    src.write_text(AGENT_SOURCE + "\n# the agent changed\n")
    with pytest.raises(RunMismatch, match=r"other settings: fingerprint\.sha256: '[0-9a-f]{12}\.\.\.' -> ") as e:
        evaluate(module.factory, scenes, out, CFG, progress=False, label="mine")
    assert "another output folder" in str(e.value) and "--overwrite" in str(e.value)
    assert evaluate(module.factory, scenes, tmp_path / "fresh", CFG, progress=False, label="mine")["episodes"] == 1
    # overwrite clears the folder's records first, says so, and runs
    again = evaluate(module.factory, scenes, out, CFG, progress=False, label="mine", overwrite=True)
    assert again["episodes"] == 1 and len(read_records(out / "episodes.jsonl")) == 1
    assert json.loads((out / "run.json").read_text())["fingerprint"]["sha256"] == provenance.file_sha256(src)


def test_changed_settings_are_refused_field_by_field_more_episodes_extend(tmp_path, scenes, capsys):
    out = tmp_path / "out"
    evaluate("straight", scenes, out, CFG, progress=False)
    with pytest.raises(RunMismatch, match=r"config\.seed: 0 -> 1; config\.resolution: 32 -> 48"):
        evaluate("straight", scenes, out, EvalConfig(episodes_per_scene=1, resolution=48, seed=1), progress=False)
    with pytest.raises(RunMismatch, match=r"agent: 'straight' -> 'astar-plan'"):
        evaluate("astar-plan", scenes, out, CFG, progress=False)
    first = _positions(out)
    more = evaluate("straight", scenes, out, EvalConfig(episodes_per_scene=2, resolution=32), progress=False)
    assert more["episodes"] == 2 and set(first) < set(_positions(out))
    with pytest.raises(RunMismatch, match="may grow, not shrink"):
        evaluate("straight", scenes, out, CFG, progress=False)
    # overwrite: the earlier records are gone (said on stderr), the new settings' records are written
    capsys.readouterr()
    s = evaluate("straight", scenes, out, EvalConfig(episodes_per_scene=1, resolution=32, seed=1), progress=False,
                 overwrite=True)
    assert s["episodes"] == 1 and "overwrite: cleared" in capsys.readouterr().err
    assert json.loads((out / "run.json").read_text())["config"]["seed"] == 1
    with pytest.raises(ValueError, match="other shards"):
        evaluate("straight", scenes, out, CFG, progress=False, overwrite=True, shard=(0, 2))


def test_changed_checkpoint_bytes_are_refused_batch_size_does_not_matter(tmp_path, scenes):
    ckpt = tmp_path / "abl_route" / "checkpoint.pt"
    ckpt.parent.mkdir()
    shutil.copy(ROUTE, ckpt)
    out = tmp_path / "out"
    s = evaluate(learned_factory(ckpt), scenes, out, LEARNED, progress=False, batch=1)
    assert s["agent"] == "abl_route" and read_records(out / "episodes.jsonl")[0]["agent"] == "abl_route"
    fp = json.loads((out / "run.json").read_text())["fingerprint"]
    assert fp["sha256"] == provenance.file_sha256(ROUTE) and fp["bytes"] == ROUTE.stat().st_size
    # the batch size only says how it ran; more episodes extend; a moved copy of the same file is the same agent
    more = EvalConfig(episodes_per_scene=2, resolution=32, protocol=LEARNED.protocol)
    assert evaluate(learned_factory(ckpt), scenes, out, more, progress=False, batch=2)["episodes"] == 2
    moved = tmp_path / "elsewhere" / "checkpoint.pt"
    moved.parent.mkdir()
    shutil.copy(ckpt, moved)
    assert evaluate(learned_factory(moved, label="abl_route"), scenes, out, more, progress=False)["episodes"] == 2
    shutil.copy(NONE, ckpt)                                                   # retrained in place
    with pytest.raises(RunMismatch, match=r"fingerprint\.sha256: .* -> .*; fingerprint\.bytes: "
                                          f"{ROUTE.stat().st_size} -> {NONE.stat().st_size}"):
        evaluate(learned_factory(ckpt), scenes, out, more, progress=False)


def test_a_failed_first_run_does_not_block_the_corrected_one(tmp_path, scenes):
    out = tmp_path / "out"
    with pytest.raises(FloverseError, match="does not exist"):                # a wrong checkpoint path
        evaluate(learned_factory(tmp_path / "no_such.pt"), scenes, out, LEARNED, progress=False)
    assert not (out / "run.json").exists()
    bad = tmp_path / "bad" / "checkpoint.pt"                                  # a file that is no checkpoint
    bad.parent.mkdir()
    bad.write_text("not a checkpoint")
    with pytest.raises(FloverseError, match="not a readable"):                 # refused before OUT is touched
        evaluate(learned_factory(bad), scenes, out, LEARNED, progress=False)
    assert not (out / "run.json").exists() and not read_records(out / "episodes.jsonl")
    # the corrected command: another file, other settings, another agent name; all run
    s = evaluate(learned_factory(ROUTE), scenes, out, EvalConfig(episodes_per_scene=1, resolution=32, seed=3,
                                                                 protocol=LEARNED.protocol), progress=False)
    assert s["episodes"] == 1 and s["agent"] == "threediff"


def test_retraining_into_the_same_file_is_evaluated_with_the_new_weights(tmp_path, scenes):
    import torch

    from floverse_lite.models.checkpoint import load_checkpoint, save_checkpoint

    ckpt = tmp_path / "run" / "checkpoint.pt"
    ckpt.parent.mkdir()
    shutil.copy(ROUTE, ckpt)
    factory = learned_factory(ckpt)
    evaluate(factory, scenes, tmp_path / "before", LEARNED, progress=False)
    old_policy = factory(None, None, LEARNED).policy
    assert factory(None, None, LEARNED).policy is old_policy                   # loaded once while unchanged
    # "retrain": the same architecture, other weights, the same file (same size), in this process
    state = load_checkpoint(ckpt)
    state["ema"] = {k: v + 0.05 * torch.randn(v.shape, generator=torch.Generator().manual_seed(1))
                    if v.is_floating_point() else v for k, v in state["ema"].items()}
    save_checkpoint(ckpt, state)
    new_policy = factory(None, None, LEARNED).policy
    assert new_policy is not old_policy
    key = next(k for k, v in state["ema"].items() if v.is_floating_point() and v.numel() > 1)
    net = dict(new_policy.model.named_parameters()) | dict(new_policy.model.named_buffers())
    assert torch.allclose(net[key].float(), state["ema"][key].float())
    # an evaluation of the retrained file is the evaluation of a copy of it made in a fresh name
    shutil.copy(ckpt, tmp_path / "copy.pt")
    evaluate(factory, scenes, tmp_path / "after", LEARNED, progress=False)
    evaluate(learned_factory(tmp_path / "copy.pt"), scenes, tmp_path / "copy", LEARNED, progress=False)
    assert _positions(tmp_path / "after") == _positions(tmp_path / "copy")
    assert _positions(tmp_path / "after") != _positions(tmp_path / "before")


def test_bundled_run_folders_still_read_and_old_manifests_still_compare(tmp_path):
    from floverse_lite.evaluation import runner
    from floverse_lite.evaluation.tables import rows_from_folder

    first = SAMPLES_DIR / "results" / "full_norooms" / "eval"     # the first full run: an older run.json format
    src = first / "point" / "threediff"
    copy = tmp_path / "threediff"
    shutil.copytree(src, copy)
    assert write_summary(copy) == json.loads((src / "summary.json").read_text())
    rows = rows_from_folder(first)
    assert rows["threediff"]["by_goal_type"]["point"] == json.loads((src / "summary.json").read_text())[
        "by_goal_type"]["point"]
    # a run.json without a fingerprint (an older format) is compared on what it has
    run = json.loads((copy / "run.json").read_text())
    assert "fingerprint" not in run
    new = {**run, "fingerprint": {"kind": "checkpoint", "sha256": "0" * 64}, "batch": 1}
    runner._check_run(copy / "run.json", new)                                  # the same settings: accepted
    with pytest.raises(RunMismatch, match=r"config\.seed: 0 -> 7"):
        runner._check_run(copy / "run.json", {**new, "config": {**run["config"], "seed": 7}})
    # its agent was labelled "checkpoint" (a run's generic file stem): it goes on under the run's name
    assert run["agent"] == "checkpoint"
    runner._check_run(copy / "run.json", {**new, "agent": "threediff"})
    provenance.write_manifest(copy / "run.json", {**run, "agent": "threediff"})    # a name of its own
    with pytest.raises(RunMismatch, match=r"agent: 'threediff' -> 'other'"):
        runner._check_run(copy / "run.json", {**new, "agent": "other"})


# ----------------------------------------------------------------------------- the other run folders


def test_a_dagger_round_compares_its_checkpoint_by_content(tmp_path):
    from floverse_lite.evaluation.dagger import _check_round

    root = tmp_path / "ds"
    (root / "scenes" / "s" / "dagger_1").mkdir(parents=True)
    fp = learned_factory(ROUTE).fingerprint()
    settings = {"checkpoint": "/old/place.pt", "seed": 0, "fingerprint": fp, "episodes": 3}
    provenance.write_manifest(root / "dagger_1.json", settings)
    _check_round(root / "dagger_1.json", {**settings, "seed": 5})             # no files yet: fresh
    (root / "scenes" / "s" / "dagger_1" / "e.npz").write_bytes(b"")
    _check_round(root / "dagger_1.json", {**settings, "checkpoint": "/new/place.pt", "episodes": 0})   # moved
    with pytest.raises(FloverseError, match=r"other settings: fingerprint\.sha256"):
        _check_round(root / "dagger_1.json", {**settings, "fingerprint": learned_factory(NONE).fingerprint()})


def test_overwrite_is_refused_for_one_shard_of_several(tmp_path):
    from floverse_lite.data.collect import collect
    from floverse_lite.evaluation.dagger import dagger_round

    with pytest.raises(ValueError, match="other shards"):
        dagger_round(tmp_path, tmp_path, ROUTE, 1, shard=(1, 2), overwrite=True)
    with pytest.raises(ValueError, match="other shards"):
        collect(SAMPLES_DIR / "scenes", tmp_path / "ds", shard=(0, 3), overwrite=True)
    assert not (tmp_path / "ds").exists()


def test_collect_refuses_another_expert_and_overwrite_starts_afresh(tmp_path, capsys):
    from floverse_lite.data import collect as collect_mod
    from floverse_lite.errors import EpisodeError

    scenes = tmp_path / "scenes"
    shutil.copytree(SAMPLES_DIR / "scenes" / "apartment_0003", scenes / "apartment_0003")
    out = tmp_path / "ds"
    cfg = collect_mod.CollectConfig(episodes_per_scene=1, resolution=16, goal_types=("point",))
    collect_mod.collect(scenes, out, cfg, progress=False)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["fingerprint"] == collect_mod.expert_fingerprint() and meta["fingerprint"]["name"] == "expert"
    with pytest.raises(EpisodeError, match=r"config\.seed: 0 -> 2"):
        collect_mod.collect(scenes, out, collect_mod.CollectConfig(episodes_per_scene=1, resolution=16,
                                                                   goal_types=("point",), seed=2), progress=False)
    meta["fingerprint"]["sha256"] = "0" * 64                                  # as if the expert's code changed
    (out / "dataset.json").write_text(json.dumps(meta))
    with pytest.raises(EpisodeError, match=r"fingerprint\.sha256"):
        collect_mod.collect(scenes, out, cfg, progress=False)
    assert collect_mod.collect(scenes, out, cfg, progress=False, overwrite=True)["episodes"] == 1
    assert "overwrite: cleared" in capsys.readouterr().err
    assert json.loads((out / "dataset.json").read_text())["fingerprint"] == collect_mod.expert_fingerprint()


def test_train_refuses_changed_settings_extends_with_more_steps_and_overwrites(tmp_path):
    from floverse_lite.models.checkpoint import CheckpointError, load_checkpoint
    from floverse_lite.models.planner import PlannerConfig
    from floverse_lite.train.trainer import TrainConfig, read_log, train

    tiny = PlannerConfig.lite(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32,
                              down_dims=(8, 16), image_size=16, plan_size=16)
    tc = TrainConfig(steps=1, batch_size=4, eval_every=1, max_episodes=2, heldout_samples=4, lr=1e-3)
    out = tmp_path / "run"
    train(SAMPLES_DIR / "dataset", out, tiny, tc, progress=False)
    run = json.loads((out / "run.json").read_text())
    assert run["train"]["lr"] == 1e-3 and run["model"] == tiny.to_dict()
    with pytest.raises(CheckpointError, match=r"train\.lr: 0\.001 -> 0\.002"):
        train(SAMPLES_DIR / "dataset", out, tiny, TrainConfig(**{**tc.__dict__, "lr": 2e-3}), progress=False)
    more = TrainConfig(**{**tc.__dict__, "steps": 2, "threads": 1})           # extends; threads do not matter
    assert train(SAMPLES_DIR / "dataset", out, tiny, more, progress=False)["step"] == 2
    fresh = train(SAMPLES_DIR / "dataset", out, tiny, TrainConfig(**{**tc.__dict__, "lr": 2e-3}), progress=False,
                  overwrite=True)
    assert fresh["step"] == 1 and [r["step"] for r in read_log(out / "log.csv")] == [1]
    assert load_checkpoint(out / "checkpoint.pt")["train"]["lr"] == 2e-3


@pytest.mark.parametrize("command", ["evaluate", "collect", "train", "dagger", "develop"])
def test_every_run_command_takes_overwrite(command, capsys):
    from floverse_lite.cli import main

    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert "--overwrite" in capsys.readouterr().out


def test_the_command_line_names_the_change_and_overwrite_starts_afresh(tmp_path, scenes, capsys):
    from floverse_lite.cli import main

    argv = ["evaluate", "--agent", "straight", "--scenes", str(scenes), "--out", str(tmp_path / "out"),
            "--episodes-per-scene", "1", "--resolution", "32"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main([*argv, "--seed", "4"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "config.seed: 0 -> 4" in err and "--overwrite" in err
    assert main([*argv, "--seed", "4", "--overwrite"]) == 0
    assert "overwrite: cleared" in capsys.readouterr().err
    assert json.loads((tmp_path / "out" / "run.json").read_text())["config"]["seed"] == 4


# the records of planners no longer bundled at the path they name (its SHA-256 says which file made them), whose
# pages say which planner that is: the development history, and the first full run with the studies made on its
# ThreeDiff (the fp16 file's rows, the sampler grid, the samplings)
HISTORY = ("results/development/", "results/refiner/", "results/full_norooms/", "results/norooms_fp16/",
           "results/samplers/", "results/sampling/")


def test_every_bundled_record_that_names_a_bundled_file_was_made_by_it():
    """A record's fingerprint names the checkpoint that made it (path and SHA-256): where that path is a file of
    data_samples/, the file must be the one that made it, so that no bundled table reads a planner other than the
    one shipped (outside the HISTORY folders, which say in their pages which planner they ran)."""
    from floverse_lite.samples import SAMPLES_DIR

    root = SAMPLES_DIR.parent
    sha = {}
    stale = []
    for run in sorted(SAMPLES_DIR.glob("results/**/run.json")):
        fp = json.loads(run.read_text()).get("fingerprint") or {}
        where = root / fp.get("path", "")
        rel = run.relative_to(SAMPLES_DIR).as_posix()
        if fp.get("kind") != "checkpoint" or not where.is_file() or not where.is_relative_to(SAMPLES_DIR):
            continue
        if where not in sha:
            sha[where] = provenance.file_sha256(where)
        if sha[where] != fp["sha256"] and not rel.startswith(HISTORY):
            stale.append(f"{rel} names {fp['path']}")
    assert not stale, "records made by another file than the one bundled at their path:\n" + "\n".join(stale)


def test_the_full_run_evaluated_the_files_data_samples_ships(tmp_path):
    """Every record of the bundled full run made by ThreeDiff, its w/o F or ThreeDiff with the run's refiner inside
    names a file whose SHA-256 is that of the bundled threediff.pt, threediff_wo_f.pt, or the planner file
    `with_refiner(threediff.pt, checkpoints/threediff_refiner.pt)` writes: the run's rows are the shipped files' rows."""
    from floverse_lite.evaluation.variants import FRAME
    from floverse_lite.experiments.reproduction import SHIPPED
    from floverse_lite.models.checkpoint import with_refiner
    from floverse_lite.samples import THREEDIFF_REFINER_CHECKPOINT

    refined = with_refiner(THREEDIFF_CHECKPOINT, THREEDIFF_REFINER_CHECKPOINT, tmp_path / "planner.pt")
    want = {f"checkpoints/{n}/{n}.pt": provenance.file_sha256(SAMPLES_DIR / f"{n}.pt") for n in SHIPPED}
    want[f"checkpoints/{FRAME}/planner.pt"] = provenance.file_sha256(refined)
    seen = {k: 0 for k in want}
    for run in sorted((SAMPLES_DIR / "results" / "full").glob("**/run.json")):
        fp = json.loads(run.read_text()).get("fingerprint") or {}
        if fp.get("kind") != "checkpoint":
            continue
        rel = run.parent.relative_to(SAMPLES_DIR / "results" / "full").as_posix()
        assert fp["path"] not in {f"checkpoints/{n}/checkpoint.pt" for n in SHIPPED}, f"{rel} ran the fp32 weights"
        if fp["path"] in want:
            assert fp["sha256"] == want[fp["path"]], f"{rel} was made by another file than the bundled one"
            seen[fp["path"]] += 1
    assert all(seen.values()), f"rows of each shipped file are bundled: {seen}"
