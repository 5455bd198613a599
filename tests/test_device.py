"""--device auto|cpu|cuda: `models.device.resolve_device`, the commands that take it, a policy step and a training
step on an explicit device, and (where a CUDA GPU is visible) CUDA against the CPU within fp32 rounding."""
import argparse
import json

import numpy as np
import pytest
import torch

from floverse_lite.cli import build_parser
from floverse_lite.experiments.commands import EvalRun, TrainRun, evaluate_argv, train_argv
from floverse_lite.experiments.reproduction import ReproduceConfig, full_jobs, quick_jobs
from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.models.checkpoint import load_checkpoint
from floverse_lite.models.device import resolve_device, to_cpu
from floverse_lite.models.planner import PlannerConfig
from floverse_lite.models.policy import PlannerPolicy, Task
from floverse_lite.samples import REFINER_CHECKPOINT, SAMPLES_DIR, THREEDIFF_CHECKPOINT
from floverse_lite.train.trainer import TrainConfig, read_log, train

DATA = SAMPLES_DIR / "dataset"
TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


# ---------------------------------------------------------------------------------------------- resolve_device
def test_auto_picks_cuda_when_torch_sees_a_gpu_and_the_cpu_otherwise(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device("cuda") == torch.device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")


def test_cuda_without_a_gpu_and_unknown_names_are_refused_clearly(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match=r"--device cuda: no CUDA GPU is visible to torch "
                                         r"\(torch.cuda.is_available\(\) is False\); use --device cpu or auto"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match="no CUDA GPU"):
        resolve_device("cuda:0")
    with pytest.raises(ValueError, match=r"--device must be one of 'auto', 'cpu', 'cuda', not 'gpu'"):
        resolve_device("gpu")


def test_to_cpu_moves_nested_state():
    s = {"a": torch.ones(2), "b": [torch.zeros(1), (torch.ones(1), 3)], "c": "x"}
    out = to_cpu(s)
    assert out["b"][1][1] == 3 and out["c"] == "x" and all(t.device.type == "cpu" for t in (out["a"], out["b"][0]))


# ---------------------------------------------------------------------------------------------- the commands
def _commands() -> dict:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("name", ["train", "develop", "dagger", "evaluate", "reproduce"])
def test_every_command_that_runs_a_network_has_device(name):
    p = _commands()[name]
    a = next(a for a in p._actions if "--device" in a.option_strings)
    assert a.default == "auto" and tuple(a.choices) == ("auto", "cpu", "cuda")
    assert "default" in a.help and "CPU" in a.help


@pytest.mark.parametrize("bench", ["planner", "evaluate"])
def test_the_benches_take_device(bench, capsys):
    import importlib

    mod = importlib.import_module(f"floverse_lite.bench.{bench}")
    with pytest.raises(SystemExit):
        mod.main(["--help"])
    assert "--device {auto,cpu,cuda}" in capsys.readouterr().out


def test_device_is_passed_on_to_the_jobs_and_left_off_at_its_default(tmp_path):
    assert "--device" not in train_argv(TrainRun("d", "o"))
    assert "cuda" == (lambda a: a[a.index("--device") + 1])(train_argv(TrainRun("d", "o", device="cuda")))
    assert "cpu" == (lambda a: a[a.index("--device") + 1])(evaluate_argv(EvalRun("x.pt", "s", "o", device="cpu")))
    rc = ReproduceConfig(eval_scenes=4, episodes=8, episodes_other=4, device="cpu")
    jobs = full_jobs(rc, tmp_path)
    command = {j.name: j.argv[j.argv.index("-m") + 2] for j in jobs}
    with_device = {j.name for j in jobs if "--device" in j.argv}
    assert with_device == {n for n, c in command.items() if c in ("train", "dagger")} | {
        j.name for j in jobs if command[j.name] == "evaluate" and j.argv[j.argv.index("--agent") + 1].endswith(".pt")}
    assert any(c == "dagger" for n, c in command.items() if n in with_device)
    assert not any("--device" in j.argv for j in full_jobs(ReproduceConfig(eval_scenes=4, episodes=8,
                                                                           episodes_other=4), tmp_path))
    assert any("--device" in j.argv for j in quick_jobs(tmp_path / "q", "cpu"))
    with pytest.raises(ValueError, match="device must be one of 'auto', 'cpu', 'cuda', not 'gpu'"):
        ReproduceConfig(device="gpu")


# ---------------------------------------------------------------------------------------------- a policy step
@pytest.fixture(scope="module")
def plan():
    return FloorPlan.load(SAMPLES_DIR / "dataset" / "scenes" / "apartment_0000" / "floorplan_0.png")


def _bundled(device):
    """The bundled ThreeDiff with the bundled refiner, on `device`."""
    return PlannerPolicy.load(THREEDIFF_CHECKPOINT, refiner=REFINER_CHECKPOINT, device=device)


def _step(policy, plan, B=2, n=4):
    """B episodes' first step: (B, n, 16, 2) float64 from the same frames and seeds."""
    goal = plan.pixel_to_world(np.array(plan.image.shape) / 2)
    pose = np.array([goal[0] - 2.0, goal[1], 0.0])
    rng = np.random.default_rng(0)
    frames = [(rng.integers(0, 255, (96, 96, 3), dtype=np.uint8), rng.uniform(0.3, 5.0, (96, 96)).astype(np.float32),
               pose) for _ in range(B)]
    states = [policy.reset(Task("point", plan, goal_xy=goal)) for _ in range(B)]
    return policy.sample_batch(states, frames, n, [torch.Generator().manual_seed(b) for b in range(B)]), states


def test_a_policy_step_on_an_explicit_cpu_device(plan):
    policy = _bundled("cpu")
    assert policy.device == torch.device("cpu") and policy.refiner is not None
    out, states = _step(policy, plan)
    assert out.dtype == np.float64 and out.shape == (2, 4, 16, 2) and np.isfinite(out).all()
    assert policy.sdf(states[0]).values.device.type == "cpu"
    same, _ = _step(_bundled("auto" if not torch.cuda.is_available() else "cpu"), plan)
    np.testing.assert_array_equal(out, same)


def test_the_denoising_passes_run_on_another_device_with_cpu_noise():
    """The U-Net passes of planner and refiner on the "meta" device (shapes only, no numbers): every tensor they
    make follows the condition's device, the noise is drawn by the CPU generators and moved."""
    policy = _bundled("meta")
    cond = torch.zeros(2, policy.config.cond_dim, device="meta")                      # (B, C)
    gens = [torch.Generator().manual_seed(b) for b in range(2)]
    out = policy.model.sample_actions_batch(cond, 4, gens)                              # (B, n, 16, 2)
    assert out.device.type == "meta" and out.shape == (2, 4, 16, 2)
    depth = np.random.default_rng(0).uniform(0.3, 5.0, (2, 96, 96)).astype(np.float32)
    sdfs = policy.refiner.sdf_from_depth(depth)                                         # numpy depth: on the CPU
    assert sdfs.device.type == "cpu"
    refined = policy.refiner.refine_batch(out, sdfs.to(out.device), gens)
    assert refined.device.type == "meta" and refined.shape == out.shape
    assert gens[0].device.type == "cpu"


@pytest.fixture
def no_tf32(monkeypatch):
    """Plain fp32 on CUDA (torch lets cuDNN convolutions use TF32 by default, ~1e-3 relative)."""
    monkeypatch.setattr(torch.backends.cudnn, "allow_tf32", False)
    monkeypatch.setattr(torch.backends.cuda.matmul, "allow_tf32", False)


@needs_cuda
def test_a_policy_step_on_cuda_equals_the_cpu_within_fp32_rounding(plan, no_tf32):
    cpu, _ = _step(_bundled("cpu"), plan)
    gpu_policy = _bundled("cuda")
    assert next(gpu_policy.model.parameters()).is_cuda and next(gpu_policy.refiner.parameters()).is_cuda
    gpu, states = _step(gpu_policy, plan)
    assert gpu.dtype == np.float64
    assert gpu_policy.sdf(states[0]).values.device.type == "cpu"
    # the same CPU-drawn noise and weights; only the kernels' rounding differs (metres)
    np.testing.assert_allclose(gpu, cpu, atol=1e-4, rtol=1e-4)


# ---------------------------------------------------------------------------------------------- a training step
def _train(tmp_path, device, **more):
    cfg = PlannerConfig.lite(**TINY)
    tc = TrainConfig(steps=1, batch_size=8, eval_every=1, max_episodes=4, heldout_samples=8, lr=1e-3, **more)
    return train(DATA, tmp_path, cfg, tc, progress=False, device=device), cfg


def test_a_training_step_on_an_explicit_cpu_device_saves_cpu_tensors(tmp_path):
    r, _ = _train(tmp_path, "cpu")
    state = load_checkpoint(r["checkpoint"])
    tensors = [v for v in state["model"].values()] + [v for v in state["ema"].values()]
    assert r["step"] == 1 and tensors and all(t.device.type == "cpu" for t in tensors)
    run = json.loads((tmp_path / "run.json").read_text())
    assert "device" not in run and "device" not in run["train"]      # not a setting of the run


@needs_cuda
def test_a_training_step_on_cuda(tmp_path, no_tf32):
    r, cfg = _train(tmp_path / "gpu", "cuda", refiner_steps=1, refiner_standin=0.5)
    state = torch.load(r["checkpoint"], map_location="cpu", weights_only=True)
    assert all(t.device.type == "cpu" for t in state["model"].values())
    assert all(t.device.type == "cpu" for s in state["optimizer"]["state"].values() for t in s.values()
               if torch.is_tensor(t))
    c, _ = _train(tmp_path / "cpu", "cpu", refiner_steps=1, refiner_standin=0.5)
    # the same start and draws (CPU-initialised weights, CPU generator): the first step's loss agrees within
    # fp32 rounding. Nothing after AdamW's first update is compared: it moves each weight by about +-lr whatever
    # the gradient's size, so a gradient near 0 may step either way on the two devices.
    gpu_log, cpu_log = read_log(r["log"]), read_log(c["log"])
    assert len(gpu_log) == len(cpu_log) == 2 and np.isfinite(gpu_log[1]["refiner_noise"])
    np.testing.assert_allclose(gpu_log[0]["loss"], cpu_log[0]["loss"], rtol=1e-4)
    PlannerPolicy.load(r["checkpoint"], device="cpu")   # a CUDA run's checkpoint loads on the CPU
