"""The joint stage of §5.3 (`train --refiner`): logs, resume in either stage, checkpoint with the refiner, gradients."""
import json
import math

import numpy as np
import pytest
import torch

from floverse_lite.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint, strip_checkpoint
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner
from floverse_lite.models.policy import PlannerPolicy
from floverse_lite.sim.episode import Task
from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner
from floverse_lite.provenance import file_sha256
from floverse_lite.samples import SAMPLES_DIR
from floverse_lite.train import trainer
from floverse_lite.train.joint import JointModel
from floverse_lite.train.samples import PlannerSamples, train_scenes
from floverse_lite.train.trainer import TrainConfig, draw_conditions, read_log, train

DATA = SAMPLES_DIR / "dataset"
TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)
CFG = PlannerConfig.lite(**TINY)
TC = TrainConfig(steps=2, batch_size=8, eval_every=2, max_episodes=4, heldout_samples=8, lr=1e-3, refiner_steps=4,
                 threads=1)


@pytest.fixture(scope="module")
def joint_run(tmp_path_factory):
    """2 planner steps then 4 joint steps, uninterrupted."""
    out = tmp_path_factory.mktemp("joint")
    return out, train(DATA, out, CFG, TC, progress=False)


def weights(path) -> dict:
    """Every tensor of a checkpoint that training changes: planner and its EMA, refiner and its EMA."""
    s = load_checkpoint(path)
    return {**{f"model.{k}": v for k, v in s["model"].items()}, **{f"ema.{k}": v for k, v in s["ema"].items()},
            **{f"refiner.{k}": v for k, v in s["joint"]["refiner"].items()},
            **{f"refiner_ema.{k}": v for k, v in s["refiner"]["state_dict"].items()}}


def assert_same_weights(a, b):
    wa, wb = weights(a), weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def rows_without_seconds(path):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in read_log(path)]


def test_joint_stage_logs_both_refiner_terms(joint_run):
    out, r = joint_run
    assert (r["step"], r["planner_step"], r["joint_step"]) == (6, 2, 4)
    rows = read_log(out / "log.csv")
    assert [r["step"] for r in rows] == [2, 4, 6]
    assert math.isnan(rows[0]["refiner_noise"]) and math.isnan(rows[0]["refiner_collision"])   # planner-only row
    for row in rows[1:]:
        assert row["refiner_noise"] > 0 and 0 < row["refiner_collision"] <= 1
        assert np.isfinite([row["loss"], row["heldout_loss"], row["heldout_cosine"]]).all()
    assert r["refiner_noise"] == rows[-1]["refiner_noise"]
    # the joint stage's planner lr is 0.1 of the refiner's, cosine over the 4 joint steps: halfway at step 4
    assert rows[1]["lr"] == pytest.approx(1e-4 * 0.5)
    s = load_checkpoint(out / "checkpoint.pt")
    assert s["step"] == 2 and s["joint"]["step"] == 4
    assert s["refiner"]["format"] == "floverse-lite-refiner/1" and s["refiner"]["step"] == 4
    assert [e["step"] for e in s["refiner"]["log"]] == [4, 6]


def test_resume_mid_joint_stage_gives_the_same_weights(joint_run, tmp_path, monkeypatch):
    """Killed right after the joint-stage row of step 4 is written, rerun: the same final weights, bit for bit,
    and the same log (seconds aside). Bit equality holds because every random draw comes from the generator
    stored in the checkpoint and the refiner is built from its own seed; it is the strongest check there is."""
    out, _ = joint_run
    real = trainer._write_log

    def crash_after_step_4(path, rows):
        real(path, rows)
        if rows[-1]["step"] == 4:
            raise KeyboardInterrupt("killed")

    monkeypatch.setattr(trainer, "_write_log", crash_after_step_4)
    with pytest.raises(KeyboardInterrupt):
        train(DATA, tmp_path, CFG, TC, progress=False)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["joint"]["step"] == 2
    monkeypatch.setattr(trainer, "_write_log", real)
    r = train(DATA, tmp_path, CFG, TC, progress=False)
    assert r["step"] == 6 and r["joint_step"] == 4
    assert_same_weights(tmp_path / "checkpoint.pt", out / "checkpoint.pt")
    assert rows_without_seconds(tmp_path / "log.csv") == rows_without_seconds(out / "log.csv")


def test_planner_only_run_continues_into_the_joint_stage(joint_run, tmp_path):
    """A finished planner-only run rerun with --refiner: its rows are kept as written, the planner is not
    retrained, and the result is the one of a run that did both stages at once."""
    out, _ = joint_run
    first = train(DATA, tmp_path, CFG, TrainConfig(**{**TC.__dict__, "refiner_steps": 0}), progress=False)
    assert first["step"] == 2 and first["joint_step"] == 0
    assert "refiner" not in load_checkpoint(tmp_path / "checkpoint.pt")
    planner_lines = (tmp_path / "log.csv").read_text().splitlines()
    assert len(planner_lines) == 2
    r = train(DATA, tmp_path, CFG, TC, progress=False)
    assert (r["planner_step"], r["joint_step"]) == (2, 4)
    assert (tmp_path / "log.csv").read_text().splitlines()[:2] == planner_lines
    assert_same_weights(tmp_path / "checkpoint.pt", out / "checkpoint.pt")
    # a joint-stage run asked for more planner steps is refused, naming the way out
    with pytest.raises(ValueError, match="joint stage after 2 planner steps"):
        train(DATA, tmp_path, CFG, TrainConfig(**{**TC.__dict__, "steps": 3}), progress=False)


def test_joint_stage_from_a_planner_file_keeps_its_checkpoints(joint_run, tmp_path):
    """`init` + steps 0: the joint stage starts from a planner file's EMA weights (the planner held still here by
    joint_planner_lr 0, so its weights stay the file's while the refiner learns), RUN/run.json names the file
    by its sha256, and `keep_every` keeps a copy of the checkpoint at every such step."""
    out, _ = joint_run
    start = strip_checkpoint(out / "checkpoint.pt", tmp_path / "start.pt", half=False)
    tc = TrainConfig(**{**TC.__dict__, "steps": 0, "init": str(start), "keep_every": 2, "joint_planner_lr": 0.0})
    r = train(DATA, tmp_path / "run", CFG, tc, progress=False)
    assert (r["planner_step"], r["joint_step"]) == (0, 4)
    assert [row["step"] for row in read_log(tmp_path / "run" / "log.csv")] == [2, 4]
    s, file = load_checkpoint(tmp_path / "run" / "checkpoint.pt"), load_checkpoint(start)
    for k, v in file["ema"].items():
        assert torch.equal(s["model"][k], v), k
    refiner = s["joint"]["refiner"]
    fresh = _joint_refiner_at_start(tc)
    assert any(not torch.equal(refiner[k], fresh[k]) for k in fresh)
    assert sorted(p.name for p in (tmp_path / "run").glob("checkpoint_*.pt")) == ["checkpoint_2.pt", "checkpoint_4.pt"]
    assert_same_weights(tmp_path / "run" / "checkpoint_4.pt", tmp_path / "run" / "checkpoint.pt")
    manifest = json.loads((tmp_path / "run" / "run.json").read_text())
    assert manifest["init"]["sha256"] == file_sha256(start)


def _joint_refiner_at_start(tc) -> dict:
    """The joint stage's new refiner, before any step (`trainer._joint_stage` seeds it)."""
    return trainer._joint_stage(ThreeDiffPlanner(CFG), tc, None)["refiner"].state_dict()


@pytest.mark.parametrize("encoder", ["small", "efficientnet"])
def test_a_planner_file_without_the_visited_channel_starts_a_planner_with_it_unchanged(tmp_path, encoder):
    """`init` into a config that adds `plan_visited`: the new channel's first-layer weights start at zero, so the
    planner's condition is the file's, whatever the visited channel holds (either plan encoder)."""
    from test_planner import batch

    torch.manual_seed(0)
    size = {"image_size": 32, "plan_size": 32}                   # EfficientNet needs more than 16 px
    ego = PlannerConfig.lite(**{**TINY, **size, "plan_view": "ego_route", "encoder": encoder})
    old = ThreeDiffPlanner(ego).eval()
    save_checkpoint(tmp_path / "old.pt", {"config": ego.to_dict(), "ema": old.state_dict(), "step": 1})
    wide = PlannerConfig.lite(**{**TINY, **size, "plan_view": "ego_route", "plan_visited": True, "encoder": encoder})
    new = ThreeDiffPlanner(wide)
    new.load_state_dict(trainer._init_weights(tmp_path / "old.pt", wide))
    b = {k: v[:2] for k, v in batch(ego).items()}
    band = torch.rand(2, 1, 32, 32, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        want = old.condition_from_batch(b)
        got = new.eval().condition_from_batch({**b, "plan": torch.cat([b["plan"], band], 1)})
    torch.testing.assert_close(got, want)


def test_planner_file_and_kept_checkpoints_are_checked(tmp_path):
    with pytest.raises(ValueError, match="steps"):
        TrainConfig(steps=0)                                   # no planner stage and no planner to start from
    with pytest.raises(ValueError, match="multiple of eval_every"):
        TrainConfig(eval_every=100, keep_every=150)
    other = tmp_path / "other.pt"
    torch.manual_seed(0)
    bigger = PlannerConfig.lite(**{**TINY, "cond_dim": 48})
    save_checkpoint(other, {"config": bigger.to_dict(), "ema": ThreeDiffPlanner(bigger).state_dict(), "step": 1})
    with pytest.raises(CheckpointError, match="cond_dim"):
        train(DATA, tmp_path / "run", CFG, TrainConfig(**{**TC.__dict__, "steps": 0, "init": str(other)}),
              progress=False)


def test_checkpoint_carries_the_refiner_into_the_policy(joint_run, tmp_path):
    out, _ = joint_run
    from floverse_lite.geometry.floorplan import FloorPlan

    plan = FloorPlan.load(DATA / "scenes" / "apartment_0000" / "floorplan_0.png")
    task = Task("point", plan, goal_xy=plan.pixel_to_world(np.array(plan.image.shape) / 2))
    rgb, depth = np.zeros((96, 96, 3), np.uint8), np.full((96, 96), 1.0, np.float32)
    pose = np.array([*plan.pixel_to_world(np.array(plan.image.shape) / 3), 0.0])
    stripped = strip_checkpoint(out / "checkpoint.pt", tmp_path / "shipped.pt")
    for path in (out / "checkpoint.pt", stripped):
        pol = PlannerPolicy.load(path)
        assert pol.refiner is not None and pol.refiner.config == RefinerConfig()
        a = pol.sample(pol.reset(task), rgb, depth, pose, 4, torch.Generator().manual_seed(0), refine=True)
        b = pol.sample(pol.reset(task), rgb, depth, pose, 4, torch.Generator().manual_seed(0), refine=False)
        assert a.shape == b.shape == (4, 16, 2) and np.isfinite(a).all()
        assert not np.allclose(a, b)


def tiny_models_and_batch():
    """A tiny planner and refiner (seeded) and a batch of 6 samples of the bundled dataset."""
    torch.manual_seed(0)
    planner = ThreeDiffPlanner(CFG)
    refiner = TrajectoryRefiner(RefinerConfig(down_dims=(8, 16), embed_dim=16))
    samples = PlannerSamples(DATA, train_scenes(DATA)[:1], CFG, max_episodes=2)
    g = torch.Generator().manual_seed(1)
    idx = np.arange(6)
    b = samples.batch(idx, *draw_conditions(samples, idx, CFG.modalities, g))
    return planner, refiner, b


def test_refiner_gradient_stays_out_of_the_planner_and_cond_gives_the_same_loss():
    planner, refiner, b = tiny_models_and_batch()

    # the planner's loss from a precomputed condition is loss(b), draw for draw
    cond = planner.condition_from_batch(b)
    plain = planner.loss(b, torch.Generator().manual_seed(7))
    assert torch.equal(planner.loss(b, torch.Generator().manual_seed(7), cond=cond), plain)

    joint = JointModel(planner, refiner)
    parts = joint(b, torch.Generator().manual_seed(7))
    assert torch.equal(parts["planner"], plain)             # the joint stage draws the planner's loss first
    assert torch.allclose(parts["loss"], parts["planner"] + parts["refiner"])
    parts["refiner"].backward()
    assert all(p.grad is None for p in planner.parameters())
    assert sum(float(p.grad.abs().sum()) for p in refiner.parameters() if p.grad is not None) > 0
    with pytest.raises(ValueError, match="horizon"):
        JointModel(planner, TrajectoryRefiner(RefinerConfig(horizon=8, down_dims=(8, 16), embed_dim=16)))


def test_standin_rows_change_the_refiners_input_only():
    """standin=1 refines every row from the stand-in plan: the planner term is unchanged, the refiner's is not."""
    planner, refiner, b = tiny_models_and_batch()
    paper = JointModel(planner, refiner)(b, torch.Generator().manual_seed(7))
    mixed = JointModel(planner, refiner, standin=1.0)(b, torch.Generator().manual_seed(7))
    assert torch.equal(paper["planner"], mixed["planner"])
    assert not torch.equal(paper["refiner"], mixed["refiner"])
    with pytest.raises(ValueError, match="standin"):
        JointModel(planner, refiner, standin=2.0)
