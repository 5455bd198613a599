"""Experiments as data: variants and runs as typed configs, the command lines made from them, the resolved
config a run folder keeps and takes back, and `reproduce`'s job graph in the library."""
import argparse
import json
import math
import sys
from dataclasses import asdict, replace
from pathlib import Path

import pytest

from floverse_lite.cli import COMMANDS, main
from floverse_lite.cli.evaluate import config_from_args
from floverse_lite.cli.train import train_run
from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.evaluation.runner import RUN_FORMAT, EvalConfig
from floverse_lite.evaluation.variants import (CHAIN, EXTRA_ROWS, JOINT, RECIPE, ROWS, VARIANTS, Recipe, Row, Variant,
                                              goal_types)
from floverse_lite.cli.collect import collect_config_from_args
from floverse_lite.cli.dagger import dagger_run
from floverse_lite.cli.develop import options_from_config_file, train_options
from floverse_lite.experiments.commands import EvalRun, TrainRun, command_argv, evaluate_argv, train_argv
from floverse_lite.experiments.configs import (load_collect_config, load_dagger_run, load_eval_config, load_train_run,
                                               save_train_config)
from floverse_lite.experiments.reproduction import SHIPPED, ReproduceConfig, full_jobs, quick_jobs
from floverse_lite.models.planner import PlannerConfig
from floverse_lite.samples import SAMPLES_DIR, sample_scene_dir
from floverse_lite.train.trainer import TrainConfig, read_log

REPO = Path(__file__).resolve().parents[1]
GRAPH = Path(__file__).parent / "data" / "reproduce_graph.json"   # the graph as built before it was data


def _parse(argv: list) -> argparse.Namespace:
    """A command line made for a job (python -m floverse_lite COMMAND ...) parsed by the kit's own parser."""
    assert argv[:3] == [sys.executable, "-m", "floverse_lite"]
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    for command in COMMANDS:
        command.register(sub)
    return parser.parse_args([str(a) for a in argv[3:]])


def _shard(v) -> str:
    return v if isinstance(v, str) else f"{v[0]}/{v[1]}"


def _settings(argv: list, rel) -> dict:
    """What a job's command line asks for, in the form tests/data/reproduce_graph.json records."""
    args = _parse(argv)
    if args.command == "train":
        r = train_run(args)
        return {"data": rel(r.data), "out": rel(r.out), "planner": r.planner.to_dict(), "train": asdict(r.train)}
    if args.command == "evaluate":
        return {"agent": rel(args.agent), "scenes": rel(args.scenes), "out": rel(args.out), "workers": args.workers,
                "batch": args.batch, "shard": _shard(args.shard), "refine": not args.no_refiner,
                "config": config_from_args(args).to_json()}
    given = {k: v for k, v in vars(args).items() if k not in ("func", "command")}
    return {k: _shard(v) if k == "shard" else rel(v) if isinstance(v, str) else v for k, v in given.items()}


@pytest.mark.parametrize("graph", ["full", "quick"])
def test_reproduce_graph_is_the_one_recorded_before_it_was_data(graph, tmp_path):
    """The same jobs, names, stages, dependencies and cores as the graph built from argv strings, and each job's
    command line asks for the same settings (parsed by the command's own parser)."""
    recorded = json.loads(GRAPH.read_text())
    out = tmp_path / "OUT"
    jobs = full_jobs(ReproduceConfig(**recorded["full_args"]), out) if graph == "full" else quick_jobs(out)

    def rel(s):
        return str(s).replace(str(out), "OUT").replace(str(REPO), "ROOT")

    want = recorded[graph]
    # the refiner stage joined the full run after the recording (test_the_refiner_stage_trains_behind_threediff)
    jobs = [j for j in jobs if j.stage != "refiner"]
    # and the jobs after ThreeDiff's and w/o F's training read their shipped file (recorded: the training
    # checkpoint), written by the job's `before` (test_every_job_after_a_shipped_planner_reads_the_shipped_file)
    ship = {str(out / "checkpoints" / n / f"{n}.pt"): str(out / "checkpoints" / n / "checkpoint.pt")
            for n in SHIPPED} if graph == "full" else {}
    assert [j.name for j in jobs] == [w["name"] for w in want]
    for j, w in zip(jobs, want):
        reads = any(str(a) in ship for a in j.argv)
        assert (j.stage, list(j.after), j.cores, j.before is not None, j.argv[3]) == \
            (w["stage"], w["after"], w["cores"], w["before"] or reads, w["command"]), j.name
        got = _settings([ship.get(str(a), a) for a in j.argv], rel)
        if w["command"] == "evaluate":         # protocol fields added after the recording: at their defaults
            proto, base = got["config"]["protocol"], ProtocolConfig().to_json()
            for k in set(proto) - set(w["settings"]["config"]["protocol"]):
                assert proto.pop(k) == base[k], (j.name, k)
            # the full run's learned rows sample the paper's 30 (ReproduceConfig.samples); the quick run and the
            # classical agents, which sample nothing, the kit's default (recorded at the default of the time)
            learned = graph == "full" and got["agent"].endswith(".pt")
            assert proto["n_samples"] == (ReproduceConfig().samples if learned else base["n_samples"]), j.name
            proto["n_samples"] = w["settings"]["config"]["protocol"]["n_samples"]
        if w["command"] == "train":            # training fields added after the recording: at their defaults
            fresh = asdict(TrainConfig())
            for k in set(got["train"]) - set(w["settings"]["train"]):
                assert got["train"].pop(k) == fresh[k], (j.name, k)
        assert {k: got[k] for k in w["settings"]} == w["settings"], j.name
        assert set(got) == set(w["settings"]) or w["command"] not in ("train", "evaluate"), j.name


def test_the_refiner_stage_trains_behind_threediff_and_evaluates_it_refined(tmp_path):
    """The refiner stage: a DAgger round of ThreeDiff's own states at the paper's 30 samples, train-refiner behind
    the frozen ThreeDiff on rounds 1-3, then ThreeDiff with the kept snapshot inside on ThreeDiff's episodes; the
    planner file its evaluations read is written by the job's `before`, from the two checkpoints."""
    import shutil

    from floverse_lite.evaluation.variants import FRAME
    from floverse_lite.experiments import reproduction as rp
    from floverse_lite.models.checkpoint import load
    from floverse_lite.samples import THREEDIFF_CHECKPOINT, THREEDIFF_REFINER_CHECKPOINT

    out = tmp_path / "OUT"
    jobs = full_jobs(ReproduceConfig(samples=30), out)
    names = [j.name for j in jobs]
    stage = [j for j in jobs if j.stage == "refiner"]
    assert [j.name for j in stage] == ["dagger/3/0", "dagger/3/1", f"train/{FRAME}",
                                       *(f"eval/{g}/{FRAME}" for g in ("point", "image", "object"))]
    assert names.index("dagger/3/0") == names.index("eval/object/threediff-seen") + 1   # next after ThreeDiff's rows
    by = {j.name: j for j in stage}
    d = _parse(by["dagger/3/1"].argv)
    assert (d.command, d.round, d.per_episode, d.samples, d.shard) == ("dagger", 3, 12, 30, (1, 2))
    assert Path(d.checkpoint) == out / "checkpoints" / "threediff" / "threediff.pt"       # the shipped file
    t = _parse(by[f"train/{FRAME}"].argv)
    assert (t.command, t.planner, t.dagger, t.steps, t.snapshot_every, t.sdf, t.coarse) == \
        ("train-refiner", d.checkpoint, 3, 6000, 1500, "frame", "sample")
    assert by[f"train/{FRAME}"].after == ("dagger/3/0", "dagger/3/1")
    ev = by[f"eval/image/{FRAME}"]
    e = _parse(ev.argv)
    assert Path(e.agent) == out / "checkpoints" / FRAME / "planner.pt" and not e.no_refiner
    assert config_from_args(e).protocol.n_samples == 30 and config_from_args(e).episodes_per_scene == 5
    assert _parse(by["dagger/3/0"].argv).samples == _parse([j for j in jobs if j.name == "dagger/1/0"][0].argv).samples
    # the kept snapshot, put beside ThreeDiff's checkpoint where the jobs leave them: the file holds both
    ck = out / "checkpoints"
    (ck / "threediff").mkdir(parents=True)
    (ck / FRAME).mkdir()
    shutil.copy(THREEDIFF_CHECKPOINT, ck / "threediff" / "checkpoint.pt")
    with pytest.raises(Exception, match="refiner_4500"):
        ev.before()                                       # the snapshot is not there yet: nothing written
    assert not (ck / FRAME / "planner.pt").exists()
    shutil.copy(THREEDIFF_REFINER_CHECKPOINT, ck / FRAME / f"refiner_{rp.REFINER_SNAPSHOT}.pt")
    ev.before()
    state = load(ck / FRAME / "planner.pt")
    assert isinstance(state.get("refiner"), dict) and state["config"] == load(THREEDIFF_CHECKPOINT)["config"]
    with pytest.raises(ValueError, match="samples"):
        ReproduceConfig(samples=0)
    # the quick run evaluates the bundled ThreeDiff with the bundled refiner inside as the same row
    quick = [j for j in quick_jobs(tmp_path / "Q") if j.stage == "refiner"]
    assert [j.name for j in quick] == [f"eval/point/{FRAME}"]
    quick[0].before()
    assert isinstance(load(tmp_path / "Q" / "checkpoints" / FRAME / "planner.pt").get("refiner"), dict)


def test_every_job_after_a_shipped_planner_reads_the_shipped_file(tmp_path):
    """After ThreeDiff's and w/o F's training, no job but a training one reads their training checkpoints: every
    evaluation, sweep, sequence and refiner-stage job reads <name>.pt, the fp16 file data_samples/ ships, which
    the job's `before` writes once from the run's checkpoint (the EMA weights, halved)."""
    import shutil

    import torch

    from floverse_lite.experiments import reproduction as rp
    from floverse_lite.models.checkpoint import load
    from floverse_lite.samples import THREEDIFF_CHECKPOINT

    out = tmp_path / "OUT"
    ck = out / "checkpoints"
    jobs = full_jobs(ReproduceConfig(), out)
    for n in SHIPPED:
        fp32, ship = str(ck / n / "checkpoint.pt"), str(ck / n / f"{n}.pt")
        assert all(j.argv[3] == "train" for j in jobs if fp32 in map(str, j.argv)), n
        readers = [j for j in jobs if ship in map(str, j.argv)]
        assert all(j.before is not None for j in readers), n
        kinds = {j.name.split("/")[0] for j in readers}
        assert kinds == ({"eval", "sweep", "sequences", "dagger", "train"} if n == "threediff" else
                         {"eval", "sequences"}), (n, kinds)
        assert {f"eval/{g}/{n}" for g in ("point", "object", "image")} <= {j.name for j in readers}
    # the joint stage continues ThreeDiff's own (fp32) run
    joint = next(j for j in jobs if j.name == f"train/{JOINT}")
    assert not any(str(a).endswith(".pt") for a in joint.argv)
    # a reader's `before` writes the shipped file once, from the training checkpoint
    (ck / "threediff").mkdir(parents=True)
    state = load(THREEDIFF_CHECKPOINT)
    torch.save({**state, "ema": {k: v.float() for k, v in state["ema"].items()}}, ck / "threediff" / "checkpoint.pt")
    first = next(j for j in jobs if j.name == "eval/point/threediff")
    first.before()
    got = load(ck / "threediff" / "threediff.pt")
    assert got["config"] == state["config"] and all(v.dtype == torch.float16 for v in got["ema"].values()
                                                    if v.is_floating_point())
    assert all(torch.equal(got["ema"][k], v) for k, v in state["ema"].items())
    (ck / "threediff" / "checkpoint.pt").unlink()         # written once: a later reader does not need the run's
    next(j for j in jobs if j.name == "sequences/threediff").before()
    shutil.rmtree(ck / "threediff")
    with pytest.raises(Exception, match="checkpoint.pt"):
        first.before()                                    # neither file: the error names the missing checkpoint


def test_plan_rooms_gives_every_egocentric_planner_the_rooms_channel(tmp_path):
    """ReproduceConfig(plan_rooms=True): the planners that read the egocentric crop (the chain's round 1, ThreeDiff,
    its single-modality, egocentric and joint runs) train with the rooms channel; w/o F, the global view and the
    route-view round 0 cannot and do not; off, no planner has it."""
    on = {j.name: j for j in full_jobs(ReproduceConfig(plan_rooms=True), tmp_path) if j.argv[3] == "train"}
    off = [j for j in full_jobs(ReproduceConfig(), tmp_path) if j.argv[3] == "train"]
    rooms = {n for n, j in on.items() if train_run(_parse(j.argv)).planner.plan_rooms}
    assert rooms == {"train/round1", "train/threediff", "train/point_only", "train/image_only", "train/object_only",
                     "train/threediff_egocentric", f"train/{JOINT}"}
    assert set(on) - rooms == {"train/round0", "train/threediff_wo_f", "train/threediff_global"}
    assert not any(train_run(_parse(j.argv)).planner.plan_rooms for j in off)
    for name in rooms:          # only the channel differs from the run without it
        run = train_run(_parse(on[name].argv))
        ref = train_run(_parse(next(j for j in off if j.name == name).argv))
        assert replace(run.planner, plan_rooms=False) == ref.planner and run.train == ref.train
    with pytest.raises(ValueError, match="plan_rooms must be True or False"):
        ReproduceConfig(plan_rooms=1)


def test_table7_shows_the_refiner_trained_behind_the_frozen_planner():
    """paper_tables: the full run's `threediff_frame_refiner` rows (its refiner stage) give Table 7 its row beside
    ThreeDiff trained without a refiner, and `frontpage.frame_claim` reads the pair and the failures the 16th
    collision ends."""
    from floverse_lite.evaluation.metrics import summarize
    from floverse_lite.evaluation.runner import folder_records
    from floverse_lite.evaluation.tables import paper_tables, rows_from_folder
    from floverse_lite.evaluation.variants import FRAME, title
    from floverse_lite.experiments.frontpage import frame_claim

    ev = SAMPLES_DIR / "results" / "full" / "eval"
    table7 = paper_tables(rows_from_folder(ev))["table7"]
    line = next(x for x in table7.splitlines() if x.startswith(f"| {title(FRAME)} |"))
    sr = summarize(folder_records(ev / "point" / FRAME))["sr"]
    assert line.split("|")[2].strip().startswith(f"{100 * sr:.1f} [")
    plain = summarize(folder_records(ev / "point" / "threediff"))["sr"]
    alone = next(x for x in table7.splitlines() if x.startswith("| w/o refiner |"))   # ThreeDiff, trained without one
    assert alone.split("|")[2].strip().startswith(f"{100 * plain:.1f} [")
    assert not any(x.startswith("| ThreeDiff |") for x in table7.splitlines())
    # the README's claim of the same rows: SR with and without, and the failures the 16th collision ends
    claim = frame_claim(ev)
    with_, without = (folder_records(ev / "point" / x) for x in (FRAME, "threediff"))
    ends = [sum(not r["success"] and r["failure"] == "collisions" for r in x) for x in (with_, without)]
    assert f"PointNav {100 * sr:.1f} against {100 * plain:.1f} on the same {len(with_)} " in claim
    assert f"PointNav {ends[0]} of {sum(not r['success'] for r in with_)} against {ends[1]} of " in claim

def _train_round_trip(run: TrainRun) -> TrainRun:
    return train_run(_parse(train_argv(run)))


def test_every_variant_config_makes_a_train_line_that_parses_back_to_it():
    for v in [*VARIANTS.values(), *CHAIN.values()]:
        run = TrainRun("ds", f"ck/{v.name}", v.planner_config(RECIPE), v.train_config(RECIPE, steps=2500, dagger=2))
        assert _train_round_trip(run) == run, v.name
    # every option: the paper preset, fields off their defaults of every kind (int, float, bool, tuple, None)
    odd = TrainRun("data dir", "out", PlannerConfig.paper(plan_view="egocentric", modalities=("image", "point"),
                                                          obs_rgb=False, ego_resolution=0.125, down_dims=(8, 16)),
                   TrainConfig(steps=7, batch_size=3, lr=3.3e-4, eval_every=2, max_episodes=5, seed=11, threads=2,
                               recovery=True, dagger=3, dagger_path="none", refiner_steps=40, refiner_standin=0.25))
    assert _train_round_trip(odd) == odd
    assert "--size" in train_argv(odd) and train_argv(odd)[train_argv(odd).index("--size") + 1] == "paper"
    with pytest.raises(ValueError, match="TrainConfig.clip=0.5 has no `train` option"):
        train_argv(replace(odd, train=replace(odd.train, clip=0.5)))


def test_an_evaluation_config_makes_an_evaluate_line_that_parses_back_to_it():
    import random

    r = random.Random(0)
    for _ in range(20):      # angles (radians of a degree value) go through degrees on the line and come back exactly
        protocol = ProtocolConfig(n_samples=r.randint(1, 40), aggregation=r.choice(["mean", "safest", "seen"]),
                                  safety=r.random() < 0.5, oracle_recovery=r.random() < 0.5,
                                  goal_position_given=r.random() < 0.5, pose_noise_xy=r.uniform(0, 1),
                                  pose_noise_yaw=math.radians(r.uniform(0, 30)))
        config = EvalConfig(goal_types=("object", "point"), episodes_per_scene=r.randint(1, 9), seed=r.randint(0, 99),
                            resolution=64, protocol=protocol, plan=r.choice(["kit", "paper"]),
                            plan_shift=r.uniform(-1, 1), plan_rotate=math.radians(r.uniform(-20, 20)),
                            plan_scale=r.uniform(0.9, 1.1))
        run = EvalRun("ck.pt", "scenes", "out", config, sweep=("pose_xy", 0.5) if r.random() < 0.5 else None,
                      refine=r.random() < 0.5, workers=2, batch=3, shard=(1, 4))
        args = _parse(evaluate_argv(run))
        assert config_from_args(args) == run.resolved()
        assert (args.agent, args.scenes, args.out, args.workers, args.batch, _shard(args.shard), not args.no_refiner) \
            == (run.agent, run.scenes, run.out, 2, 3, "1/4", run.refine)
    assert config_from_args(_parse(evaluate_argv(EvalRun("straight", "s", "o")))) == EvalConfig()
    with pytest.raises(ValueError, match="EvalConfig.chunk=3 has no `evaluate` option"):
        evaluate_argv(EvalRun("straight", "s", "o", EvalConfig(chunk=3)))
    with pytest.raises(ValueError, match="no option for"):
        command_argv("scenes", count=3)


def test_every_variant_builds_its_jobs_and_a_bad_variant_is_refused(tmp_path):
    jobs = {j.name: j for j in full_jobs(ReproduceConfig(eval_scenes=4, episodes=8, episodes_other=4), tmp_path)}
    for name, v in [*VARIANTS.items(), (JOINT, VARIANTS["threediff"])]:
        run = train_run(_parse(jobs[f"train/{name}"].argv))
        assert run.planner == v.planner_config(RECIPE) and run.train.steps == 2500 and run.train.dagger == 2
        assert (run.train.refiner_steps > 0) == (name == JOINT)
        for goal in goal_types(name):
            assert config_from_args(_parse(jobs[f"eval/{goal}/{name}"].argv)).goal_types == (goal,)
    assert run.planner.history == 1 and run.planner.down_dims == (32, 64, 128) and run.train.lr == 1e-3
    with pytest.raises(ValueError, match=r"\['plan_veiw'\] are not PlannerConfig fields; the fields are"):
        Variant("typo", "Typo", planner={"plan_veiw": "global"})
    for row in ROWS.values():         # a row under other evaluation settings: its jobs run its variant with them
        assert row.name in EXTRA_ROWS and row.variant in VARIANTS
    seen = _parse(jobs["eval/object/threediff_wo_f-seen"].argv)
    assert config_from_args(seen).protocol == ProtocolConfig(aggregation="seen", n_samples=30)   # the paper's
    assert seen.agent == str(tmp_path / "checkpoints" / "threediff_wo_f" / "threediff_wo_f.pt")   # as shipped
    with pytest.raises(ValueError, match=r"\['aggregate'\] are not ProtocolConfig fields"):
        Row("x-seen", "threediff", {"aggregate": "seen"})
    with pytest.raises(ValueError, match="goals must be some of"):
        Variant("pointnav", "PointNav", goals=("pointnav",))
    with pytest.raises(ValueError, match="size must be one of"):
        Recipe("big", size="huge")
    with pytest.raises(ValueError, match="whole numbers >= 1"):
        ReproduceConfig(workers=0)


TINY = ["--set", "width=4", "--set", "feat_dim=16", "--set", "d_model=16", "--set", "attn_layers=1", "--set",
        "cond_dim=32", "--set", "down_dims=8,16", "--set", "image_size=16", "--set", "plan_size=16"]


def test_train_saves_its_config_and_trains_the_same_run_from_it(tmp_path):
    """`train` writes RUN/run.json; `train --config RUN/run.json --out NEW` trains the same run again (the
    same settings and losses), and the options given override the file."""
    first = tmp_path / "first"
    assert main(["train", "--data", str(SAMPLES_DIR / "dataset"), "--out", str(first), "--steps", "2", "--batch-size",
                 "8", "--eval-every", "1", "--max-episodes", "4", "--lr", "1e-3", "--threads", "1", *TINY]) == 0
    saved = json.loads((first / "run.json").read_text())
    assert saved["format"] == "floverse-lite-training/1" and saved["train"]["steps"] == 2
    assert saved["model"]["width"] == 4 and saved["data"] == str((SAMPLES_DIR / "dataset").resolve())
    again = tmp_path / "again"
    assert main(["train", "--config", str(first / "run.json"), "--out", str(again)]) == 0
    assert json.loads((again / "run.json").read_text()) == saved
    logs = [[(r["step"], r["loss"], r["heldout_loss"]) for r in read_log(d / "log.csv")] for d in (first, again)]
    assert logs[0] == logs[1] and len(logs[0]) == 2
    args = _parse([sys.executable, "-m", "floverse_lite", "train", "--config", str(first / "run.json"), "--out",
                   "o", "--steps", "5", "--set", "width=8"])
    run = train_run(args)
    assert run.train == replace(load_train_run(first / "run.json").train, steps=5)
    assert run.planner.width == 8 and run.planner.feat_dim == 16 and run.data == saved["data"]


def test_evaluate_takes_its_run_json_back(tmp_path, capsys):
    """`evaluate --config RUN/run.json` evaluates with the saved EvalConfig (into the same folder: nothing to
    redo, the settings are the same), and options given override it."""
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    (scenes / "apartment_0003").symlink_to(sample_scene_dir("apartment_0003"), target_is_directory=True)
    out = tmp_path / "eval"
    assert main(["evaluate", "--agent", "straight", "--scenes", str(scenes), "--out", str(out), "--episodes-per-scene",
                 "1", "--seed", "4", "--plan-rotate", "3", "--samples", "5"]) == 0
    cfg = load_eval_config(out / "run.json")
    assert cfg.seed == 4 and cfg.episodes_per_scene == 1 and cfg.plan_rotate == math.radians(3)
    assert cfg.protocol.n_samples == 5
    records = (out / "episodes.jsonl").read_text()
    assert main(["evaluate", "--agent", "straight", "--scenes", str(scenes), "--out", str(out), "--config",
                 str(out / "run.json")]) == 0
    assert (out / "episodes.jsonl").read_text() == records               # accepted as the same run: nothing new
    args = _parse([sys.executable, "-m", "floverse_lite", "evaluate", "--agent", "a", "--scenes", "s", "--out", "o",
                   "--config", str(out / "run.json"), "--seed", "9", "--no-safety"])
    assert config_from_args(args) == replace(cfg, seed=9, protocol=replace(cfg.protocol, safety=False))


def test_a_config_file_with_an_unknown_field_or_of_another_command_is_refused(tmp_path, capsys):
    run = TrainRun(str((tmp_path / "ds").resolve()), str(tmp_path / "run"), PlannerConfig.lite(), TrainConfig(steps=3))
    path = save_train_config(run)
    assert load_train_run(path) == run
    d = json.loads(path.read_text())
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**d, "train": {**d["train"], "stepz": 4}}))
    with pytest.raises(ValueError, match=r"'train' has unknown fields \['stepz'\]; the fields are \[.*'steps'"):
        load_train_run(bad)
    bad.write_text(json.dumps({**d, "model": {**d["model"], "widht": 4}}))
    with pytest.raises(ValueError, match=r"'model' has unknown fields \['widht'\]"):
        load_train_run(bad)
    evaluation = tmp_path / "run.json"
    evaluation.write_text(json.dumps({"format": RUN_FORMAT, "agent": "straight",
                                      "config": {**EvalConfig().to_json(), "episodes": 3}}))
    with pytest.raises(ValueError, match=r"has unknown fields \['episodes'\]; the fields are"):
        load_eval_config(evaluation)
    for argv, says in ((["train", "--config", str(evaluation), "--out", str(tmp_path / "o")],
                        "is a file of `evaluate` (an evaluation folder's run.json); train --config takes"),
                       (["evaluate", "--agent", "straight", "--scenes", "s", "--out", str(tmp_path / "o"), "--config",
                         str(path)], "is a file of `train` (a training run folder's run.json); evaluate --config takes"),
                       (["train", "--config", str(path), "--size", "paper", "--out", str(tmp_path / "o")],
                        "--size paper sets every model size at once, and")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "o").exists()
    same = [sys.executable, "-m", "floverse_lite", "train", "--config", str(path), "--size", "lite", "--out", "o"]
    assert train_run(_parse(same)) == replace(run, out="o")          # the size it holds is no change


def _one_error_line(argv, says, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def _tree(root: Path) -> dict:
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*")) if f.is_file()}


def test_collect_takes_its_dataset_json_back(tmp_path, capsys):
    """`collect --config DATA/dataset.json` into a fresh folder collects the same dataset, file for file; the
    options given override the file, and a file of another command is refused."""
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    (scenes / "apartment_0003").symlink_to(sample_scene_dir("apartment_0003"), target_is_directory=True)
    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["collect", "--scenes", str(scenes), "--out", str(first), "--episodes-per-scene", "1",
                 "--resolution", "32", "--goal-types", "point", "--seed", "5", "--margin", "0.05"]) == 0
    cfg = load_collect_config(first / "dataset.json")
    assert (cfg.episodes_per_scene, cfg.resolution, cfg.goal_types, cfg.seed, cfg.episode.margin) == \
        (1, 32, ("point",), 5, 0.05)
    assert main(["collect", "--scenes", str(scenes), "--out", str(again), "--config", str(first / "dataset.json")]) == 0
    files = _tree(first)
    assert any(k.endswith(".npz") for k in files) and _tree(again) == files
    args = _parse([sys.executable, "-m", "floverse_lite", "collect", "--scenes", "s", "--out", "o", "--config",
                   str(first / "dataset.json"), "--episodes-per-scene", "3", "--margin", "0"])
    assert collect_config_from_args(args) == replace(cfg, episodes_per_scene=3, episode=replace(cfg.episode, margin=0.0))
    capsys.readouterr()
    _one_error_line(["collect", "--scenes", str(scenes), "--out", str(tmp_path / "o")],
                    "collect needs --episodes-per-scene N (or --config FILE", capsys)
    save_train_config(TrainRun("ds", str(tmp_path / "run")))
    _one_error_line(["collect", "--scenes", str(scenes), "--out", str(tmp_path / "o"), "--config",
                     str(tmp_path / "run" / "run.json")], "is a file of `train` (a training run folder's run.json); "
                    "collect --config takes a dataset folder's dataset.json", capsys)
    assert not (tmp_path / "o").exists()
    bad = tmp_path / "bad.json"
    meta = json.loads((first / "dataset.json").read_text())
    bad.write_text(json.dumps({**meta, "config": {**meta["config"], "episode": {"margn": 0.1}}}))
    with pytest.raises(ValueError, match=r"'config.episode' has unknown fields \['margn'\]; the fields are"):
        load_collect_config(bad)


def test_dagger_takes_its_round_json_back(tmp_path, cut_bundled_dataset, capsys):
    """`dagger --config DATA/dagger_K.json` runs the round with its settings (into a fresh copy of the dataset:
    the same round file); the options given override it, and a file of another command is refused."""
    scenes, planner = SAMPLES_DIR / "scenes", SAMPLES_DIR / "threediff.pt"
    first, again = cut_bundled_dataset(tmp_path / "first"), cut_bundled_dataset(tmp_path / "again")
    how = ["--scenes", str(scenes), "--batch", "2", "--episodes-per-scene", "1"]
    assert main(["dagger", "--data", str(first), "--checkpoint", str(planner), "--round", "1", "--per-episode", "3",
                 "--contact-share", "0.25", "--samples", "4", "--max-steps", "30", "--seed", "2", *how]) == 0
    saved = load_dagger_run(first / "dagger_1.json")
    assert (saved.data, saved.checkpoint, saved.round, saved.per_episode, saved.contact_share, saved.seed) == \
        (str(first), str(planner.resolve()), 1, 3, 0.25, 2)
    assert saved.protocol == ProtocolConfig(n_samples=4, max_steps=30)
    assert main(["dagger", "--config", str(first / "dagger_1.json"), "--data", str(again), *how]) == 0
    written = json.loads((first / "dagger_1.json").read_text())
    assert written["episodes"] == 1 and json.loads((again / "dagger_1.json").read_text()) == written
    args = _parse([sys.executable, "-m", "floverse_lite", "dagger", "--config", str(first / "dagger_1.json"),
                   "--scenes", "s", "--round", "2", "--per-episode", "5", "--samples", "7"])
    assert dagger_run(args) == replace(saved, round=2, per_episode=5, protocol=replace(saved.protocol, n_samples=7))
    capsys.readouterr()
    _one_error_line(["dagger", "--config", str(first / "dataset.json"), *how],
                    "is a file of `collect` (a dataset folder's dataset.json); dagger --config takes a dataset "
                    "folder's dagger_<K>.json", capsys)
    _one_error_line(["collect", "--config", str(first / "dagger_1.json"), "--scenes", str(scenes), "--out",
                     str(tmp_path / "o")], "is a file of `dagger` (a dataset folder's dagger_<K>.json); collect "
                    "--config takes", capsys)
    _one_error_line(["dagger", "--data", str(first), *how], "dagger needs --checkpoint (or --config FILE", capsys)
    bad = tmp_path / "bad" / "dagger_1.json"
    bad.parent.mkdir()
    bad.write_text(json.dumps({**written, "fingerprint": {**written["fingerprint"], "sha256": "0" * 64}}))
    _one_error_line(["dagger", "--config", str(bad), *how], "holds other weights than the round was made with "
                    "(sha256 000000000000 -> ", capsys)                 # a checkpoint retrained in place
    assert dagger_run(_parse([sys.executable, "-m", "floverse_lite", "dagger", "--config", str(bad), "--scenes", "s",
                              "--checkpoint", "other.pt"])).checkpoint == "other.pt"
    assert not (tmp_path / "o").exists() and not (first / "dagger_2.json").exists()


def test_develop_takes_its_develop_train_json_back(tmp_path, capsys):
    """`develop --config RUN/develop_train.json` trains with the options it records (the same training run, and
    the same develop_train.json in the new folder); options given override it; another command's file is
    refused before anything is written."""
    def develop(*argv):
        args = _parse([sys.executable, "-m", "floverse_lite", "develop", *map(str, argv)])
        options_from_config_file(args)
        return args

    first = develop("--data", "ds", "--out", tmp_path / "first", "--steps", "7", "--recovery", *TINY)
    saved = tmp_path / "first" / "develop_train.json"
    saved.parent.mkdir()
    saved.write_text(json.dumps(train_options(first), indent=1))       # as `develop` writes it
    again = develop("--config", saved, "--out", tmp_path / "again")
    assert train_options(again) == json.loads(saved.read_text())
    assert train_run(again) == replace(train_run(first), out=str(tmp_path / "again"))
    changed = train_run(develop("--config", saved, "--out", "o", "--steps", "9", "--set", "width=8"))
    assert changed.train == replace(train_run(first).train, steps=9) and changed.planner.width == 8
    meta = tmp_path / "ds" / "dataset.json"
    meta.parent.mkdir()
    meta.write_text(json.dumps({"format": "floverse-lite-dataset/1", "config": {}}))
    _one_error_line(["develop", "--config", str(meta), "--out", str(tmp_path / "o")],
                    "is a file of `collect` (a dataset folder's dataset.json); develop --config takes a development "
                    "run folder's develop_train.json or a training run folder's run.json", capsys)
    assert not (tmp_path / "o").exists()


def test_bundle_run_copies_the_records_without_positions_and_never_a_checkpoint(tmp_path):
    """bundle_run: every evaluation folder of eval/, sweeps/ and sequences/ (walked positions dropped, gzipped),
    stages.md and the training logs, no checkpoint; a folder without records is refused by name."""
    import gzip

    from floverse_lite.errors import FloverseError
    from floverse_lite.evaluation.runner import folder_records
    from floverse_lite.experiments.results import bundle_run

    src, dst = tmp_path / "run", tmp_path / "bundle"
    rec = {"episode_id": "e0", "goal_type": "point", "success": True, "positions": [[0.0, 0.0], [0.1, 0.0]]}
    for where in ("eval/point/threediff", "sweeps/threediff/pose_xy/0.25", "sequences/threediff"):
        (src / where).mkdir(parents=True)
        (src / where / "episodes.jsonl").write_text(json.dumps(rec) + "\n")
        (src / where / "summary.json").write_text("{}")
    (src / "eval" / "point" / "threediff" / "not_made.jsonl").write_text('{"episode_id": "e9"}\n')
    # the agents' checkpoint paths: one of the run's own, one elsewhere on this machine
    ck = src / "checkpoints" / "threediff" / "checkpoint.pt"
    for where, path in (("eval/point/threediff", ck), ("sequences/threediff", tmp_path / "elsewhere" / "mine.pt")):
        (src / where / "run.json").write_text(json.dumps({"agent": "threediff", "fingerprint": {"path": str(path)}}))
    (src / "eval" / "point" / "empty").mkdir()                    # an evaluation that never ran
    (src / "checkpoints" / "threediff").mkdir(parents=True)
    (src / "checkpoints" / "threediff" / "log.csv").write_text("step,loss\n1,0.5\n")
    (src / "checkpoints" / "threediff" / "checkpoint.pt").write_bytes(b"weights")
    (src / "stages.md").write_text("| stage |\n")
    made = bundle_run(src, dst)
    assert [p.relative_to(dst).as_posix() for p in made] == ["eval/point/threediff", "sweeps/threediff/pose_xy/0.25",
                                                              "sequences/threediff"]
    for p in made:
        assert folder_records(p) == [{k: v for k, v in rec.items() if k != "positions"}]
        assert not (p / "episodes.jsonl").exists() and gzip.decompress((p / "episodes.jsonl.gz").read_bytes())
    assert (dst / "checkpoints" / "threediff" / "log.csv").read_text() == "step,loss\n1,0.5\n"
    assert not (dst / "checkpoints" / "threediff" / "checkpoint.pt").exists() and (dst / "stages.md").is_file()
    assert not (dst / "eval" / "point" / "empty").exists()
    assert (dst / "eval" / "point" / "threediff" / "not_made.jsonl").read_text() == '{"episode_id": "e9"}\n'
    # no machine's absolute path is bundled: the run's own checkpoint relative to the run, another by its name
    paths = [json.loads((dst / w / "run.json").read_text())["fingerprint"]["path"]
             for w in ("eval/point/threediff", "sequences/threediff")]
    assert paths == ["checkpoints/threediff/checkpoint.pt", "mine.pt"]
    with pytest.raises(FloverseError, match="holds no evaluation records"):
        bundle_run(tmp_path / "nothing", tmp_path / "b2")


def test_ship_planners_copies_the_files_the_jobs_read_or_refuses_before_writing(tmp_path):
    """ship_planners: ThreeDiff's and w/o F's shipped files and logs, and the refiner stage's kept snapshot, into a
    samples folder byte for byte; a run missing one of them writes nothing and names every missing file."""
    from floverse_lite.errors import FloverseError
    from floverse_lite.evaluation.variants import FRAME
    from floverse_lite.experiments.reproduction import REFINER_SNAPSHOT
    from floverse_lite.experiments.results import ship_planners

    src, samples = tmp_path / "run", tmp_path / "samples"
    ck = src / "checkpoints"
    files = {ck / n / f"{n}.pt": samples / f"{n}.pt" for n in SHIPPED}
    files.update({ck / n / "log.csv": samples / f"{n}_log.csv" for n in SHIPPED})
    files[ck / FRAME / f"refiner_{REFINER_SNAPSHOT}.pt"] = samples / "checkpoints" / "threediff_refiner.pt"
    for i, a in enumerate(files):
        a.parent.mkdir(parents=True, exist_ok=True)
        a.write_bytes(f"file {i}".encode())
    (ck / "threediff" / "checkpoint.pt").write_bytes(b"the fp32 run")        # never shipped
    keep = sorted(files)[0]
    gone = keep.read_bytes()
    keep.unlink()
    with pytest.raises(FloverseError, match=str(keep)):
        ship_planners(src, samples)
    assert not samples.exists()                                  # nothing written
    keep.write_bytes(gone)
    assert sorted(ship_planners(src, samples)) == sorted(files.values())
    assert all(b.read_bytes() == a.read_bytes() for a, b in files.items())
    assert sorted(p.name for p in samples.rglob("*") if p.is_file()) == sorted(b.name for b in files.values())
