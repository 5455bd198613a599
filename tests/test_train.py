"""Training the planner: log, checkpoint with config, resume, clear errors, DDP with 2 CPU processes (§5.3)."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from floverse_lite.models.checkpoint import CheckpointError, load_checkpoint
from floverse_lite.models.planner import PlannerConfig
from floverse_lite.models.policy import PlannerPolicy
from floverse_lite.sim.episode import Task
from floverse_lite.samples import SAMPLES_DIR
from floverse_lite.train.trainer import TrainConfig, read_log, train

DATA = SAMPLES_DIR / "dataset"
TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = PlannerConfig.lite(**TINY)
    tc = TrainConfig(steps=2, batch_size=8, eval_every=1, max_episodes=4, heldout_samples=8, lr=1e-3)
    first = train(DATA, out, cfg, tc, progress=False)
    return out, cfg, tc, first


def test_log_checkpoint_and_resume(run):
    out, cfg, tc, first = run
    rows = read_log(out / "log.csv")
    assert [r["step"] for r in rows] == [1, 2] and first["step"] == 2
    assert all(np.isfinite([r["loss"], r["heldout_loss"], r["heldout_cosine"]]).all() for r in rows)
    assert all(-1 <= r["heldout_cosine"] <= 1 for r in rows)
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["config"] == cfg.to_dict() and state["step"] == 2
    # the same command with more steps resumes from step 2
    again = train(DATA, out, cfg, TrainConfig(**{**tc.__dict__, "steps": 3}), progress=False)
    assert again["step"] == 3 and [r["step"] for r in read_log(out / "log.csv")] == [1, 2, 3]
    # and a trained checkpoint drives the policy
    pol = PlannerPolicy.load(out / "checkpoint.pt")
    from floverse_lite.geometry.floorplan import FloorPlan

    plan = FloorPlan.load(DATA / "scenes" / "apartment_0000" / "floorplan_0.png")
    st = pol.reset(Task("point", plan, goal_xy=plan.pixel_to_world(np.array(plan.image.shape) / 2)))
    w = pol.sample(st, np.zeros((96, 96, 3), np.uint8), np.ones((96, 96), np.float32),
                   np.array([*plan.pixel_to_world(np.array(plan.image.shape) / 3), 0.0]), 4,
                   torch.Generator().manual_seed(0))
    assert w.shape == (4, 16, 2) and np.isfinite(w).all()


def test_checkpoint_errors(run, tmp_path):
    out, cfg, tc, _ = run
    good = (out / "checkpoint.pt").read_bytes()
    (tmp_path / "half.pt").write_bytes(good[: len(good) // 2])
    with pytest.raises(CheckpointError, match="truncated"):
        PlannerPolicy.load(tmp_path / "half.pt")
    (tmp_path / "text.pt").write_text("not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_checkpoint(tmp_path / "text.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a floverse-lite planner checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    # a run folder holding a checkpoint of another configuration is refused, naming the difference
    with pytest.raises(CheckpointError, match="plan_view"):
        train(DATA, out, PlannerConfig.lite(**{**TINY, "plan_view": "none"}), tc, progress=False)


def test_ddp_two_cpu_processes_match_one(tmp_path):
    """torchrun with 2 gloo processes gives the same loss curve as one process, within noise, in the planner
    stage and in the joint stage with the refiner (`--refiner`)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    args = ["-m", "floverse_lite", "train", "--data", str(DATA), "--steps", "6", "--batch-size", "16",
            "--eval-every", "3", "--max-episodes", "4", "--lr", "1e-3", "--threads", "1", "--refiner",
            "--refiner-steps", "2"]
    one = subprocess.run([sys.executable, *args, "--out", str(tmp_path / "one")], env=env, capture_output=True,
                         text=True, timeout=600)
    assert one.returncode == 0, one.stderr[-2000:]
    two = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
                          "29571", *args, "--out", str(tmp_path / "two")], env=env, capture_output=True, text=True,
                         timeout=600)
    assert two.returncode == 0, two.stderr[-3000:]
    a, b = read_log(tmp_path / "one" / "log.csv"), read_log(tmp_path / "two" / "log.csv")
    assert [r["step"] for r in a] == [r["step"] for r in b] == [3, 6, 8]
    for ra, rb in zip(a, b):
        assert abs(ra["loss"] - rb["loss"]) < 0.3, (a, b)
    assert abs(a[-1]["refiner_noise"] - b[-1]["refiner_noise"]) < 0.3, (a, b)
    assert abs(a[-1]["refiner_collision"] - b[-1]["refiner_collision"]) < 0.3, (a, b)
    state = load_checkpoint(tmp_path / "two" / "checkpoint.pt")
    assert state["step"] == 6 and state["joint"]["step"] == 2 and state["refiner"]["step"] == 2
    assert "2 joint steps with the refiner" in two.stdout


def test_a_run_resumed_from_its_checkpoint_ends_with_the_weights_of_one_never_stopped(tmp_path):
    """A run stopped after its step-3 checkpoint and resumed trains to the same weights, bit for bit (on one
    machine), as the same run never stopped: the checkpoint holds the optimiser, schedule, EMA and generator."""
    import shutil

    cfg = PlannerConfig.lite(**TINY)
    tc = TrainConfig(steps=6, batch_size=8, eval_every=3, keep_every=3, max_episodes=4, heldout_samples=8, lr=1e-3,
                     threads=1)
    train(DATA, tmp_path / "whole", cfg, tc, progress=False)
    stopped = tmp_path / "stopped"                      # what the run left at its step-3 checkpoint
    stopped.mkdir()
    shutil.copy(tmp_path / "whole" / "checkpoint_3.pt", stopped / "checkpoint.pt")
    shutil.copy(tmp_path / "whole" / "run.json", stopped / "run.json")
    rows = (tmp_path / "whole" / "log.csv").read_text().splitlines()
    (stopped / "log.csv").write_text("\n".join(rows[:2]) + "\n")
    assert load_checkpoint(stopped / "checkpoint.pt")["step"] == 3
    train(DATA, stopped, cfg, tc, progress=False)
    a, b = load_checkpoint(tmp_path / "whole" / "checkpoint.pt"), load_checkpoint(stopped / "checkpoint.pt")
    assert a["step"] == b["step"] == 6
    assert all(torch.equal(a["ema"][k], b["ema"][k]) for k in a["ema"])
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    losses = [[r["loss"] for r in read_log(run / "log.csv")] for run in (tmp_path / "whole", stopped)]
    assert losses[0] == losses[1] and len(losses[0]) == 2
