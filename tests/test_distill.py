"""A few-step student distilled from a planner: the teacher's DDIM states as targets, a student that gets
closer to them as it trains, a checkpoint that samples only in its own steps, and clear refusals."""
import numpy as np
import pytest
import torch

from floverse_lite.models.checkpoint import load, load_planner, save
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner
from floverse_lite.train.distill import DistillConfig, check_student_steps, distill, teacher_targets

TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    torch.manual_seed(0)
    model = ThreeDiffPlanner(PlannerConfig(**TINY)).eval()
    path = tmp_path_factory.mktemp("teacher") / "teacher.pt"
    save(path, {"config": model.config.to_dict(), "ema": model.state_dict(), "step": 7})
    return path, model


def test_teacher_targets_pass_through_the_teachers_ddim_run(teacher):
    _, model = teacher
    diff = model.diffusion
    cond = torch.randn(3, 32, generator=torch.Generator().manual_seed(1))
    noise = torch.cat([torch.randn((1, 16, 2), generator=torch.Generator().manual_seed(b)) for b in range(3)])
    t = teacher_targets(model.unet, diff, cond, noise, 2)
    assert t.shape == (3, 3, 16, 2) and torch.equal(t[0], noise)
    # the last entry is the teacher's own 10-step DDIM sample from the same noise (sample_groups draws it
    # from the same seed), row by row
    ts = diff.plan("ddim", 10)[0]
    for b in range(3):
        alone = diff.sample_groups(lambda x, i: model.unet(x, ts[i].expand(1), cond[b:b + 1]), 1,
                                   [torch.Generator().manual_seed(b)], "cpu", "ddim", 10)
        assert torch.allclose(alone[0], t[-1, b], atol=1e-3)     # rows of a batch of 3 round otherwise
    # every student's targets end at the same teacher result; a 5-step one's stop every 2 teacher steps
    five, one = (teacher_targets(model.unet, diff, cond, noise, k) for k in (5, 1))
    assert five.shape == (6, 3, 16, 2) and one.shape == (2, 3, 16, 2)
    assert torch.equal(five[-1], t[-1]) and torch.equal(one[-1], t[-1])
    assert not torch.allclose(five[1], t[1], atol=1e-3)


def test_student_steps_must_divide_the_trained_steps():
    for k in (1, 2, 5):
        check_student_steps(k, 10)
    for k in (0, 3, 4, 10, 11):
        with pytest.raises(ValueError, match=r"one of \[1, 2, 5\] DDIM steps"):
            check_student_steps(k, 10)
    with pytest.raises(ValueError, match="denoise_steps"):
        DistillConfig(denoise_steps=0)
    with pytest.raises(ValueError, match="held_out"):
        DistillConfig(held_out=0.9)


def test_distilling_brings_the_students_two_steps_to_the_teachers_ten(teacher, tmp_path):
    path, model = teacher
    conds = np.random.default_rng(0).standard_normal((40, 32)).astype(np.float32)
    cfg = DistillConfig(denoise_steps=2, noises=4, steps=60, batch_size=64, lr=3e-3, log_every=20, held_out=0.25)
    out = distill(path, conds, tmp_path / "student", cfg, progress=False)
    student, _ = load_planner(out["checkpoint"])
    log = (tmp_path / "student" / "log.csv").read_text().splitlines()
    assert log[0].startswith("step,loss,step_loss,chain_loss,held_rmse") and len(log) == 1 + 4
    assert log[1].startswith("0,,,,")                 # step 0: the teacher's own U-Net in 2 DDIM steps
    held = [float(row.split(",")[4]) for row in log[1:]]
    chain = [float(row.split(",")[3]) for row in log[2:]]
    # the held-out conditions' 2-step trajectories come closer to the teacher's 10-step ones, and so does the chain
    assert held[-1] < 0.9 * held[0] and chain[-1] < 0.95 * chain[0]
    assert out["held_rmse"] == held[-1]
    # the student is the teacher with another U-Net: every other weight is the teacher's
    s, t = load(out["checkpoint"])["ema"], load(path)["ema"]
    assert all(torch.equal(s[k], t[k]) for k in t if not k.startswith("unet."))
    assert any(not torch.equal(s[k], t[k]) for k in t if k.startswith("unet."))
    assert student.config.distilled_steps == 2
    with pytest.raises(ValueError, match="already a 2-step student"):
        distill(out["checkpoint"], conds, tmp_path / "again", cfg, progress=False)


def test_a_student_samples_only_in_its_own_steps(teacher):
    _, model = teacher
    from dataclasses import replace

    student = ThreeDiffPlanner(replace(model.config, distilled_steps=2)).eval()
    cond = torch.randn(2, 32)
    out = student.sample_actions_batch(cond, 3, [torch.Generator().manual_seed(i) for i in range(2)], "ddim", 2)
    assert out.shape == (2, 3, 16, 2)
    for sampler, k in (("ddpm", None), ("ddim", 5), ("ddim", None), ("dpm", 2)):
        with pytest.raises(ValueError, match="--sampler ddim --denoise-steps 2"):
            student.sample_actions_batch(cond, 3, [torch.Generator() for _ in range(2)], sampler, k)
        with pytest.raises(ValueError, match="distilled to sample in 2 DDIM steps"):
            student.sample_actions(cond[:1], 3, torch.Generator(), sampler=sampler, denoise_steps=k)
    # a planner that is not a student stores the config it always had, without the field
    assert "distilled_steps" not in model.config.to_dict()
    assert PlannerConfig.from_dict(student.config.to_dict()).distilled_steps == 2
    with pytest.raises(ValueError, match="distilled_steps"):
        PlannerConfig(distilled_steps=10)


def _one_scene(tmp_path, name="apartment_0000"):
    import os

    from floverse_lite.samples import SAMPLES_DIR

    folder = tmp_path / "scenes"
    folder.mkdir()
    os.symlink(SAMPLES_DIR / "scenes" / name, folder / name)
    return folder


def test_the_teachers_conditions_are_one_row_per_inference(tmp_path):
    from floverse_lite.evaluation.conditions import closed_loop_conditions
    from floverse_lite.evaluation.learned import learned_factory
    from floverse_lite.evaluation.protocol import ProtocolConfig
    from floverse_lite.evaluation.runner import EvalConfig, run_episodes
    from floverse_lite.samples import THREEDIFF_CHECKPOINT

    scenes = _one_scene(tmp_path)
    cfg = EvalConfig(goal_types=("point",), episodes_per_scene=1, protocol=ProtocolConfig(max_steps=60))
    conds = closed_loop_conditions(THREEDIFF_CHECKPOINT, scenes, cfg, progress=False)
    records = run_episodes(learned_factory(THREEDIFF_CHECKPOINT), scenes / "apartment_0000", [0], cfg)
    assert conds.dtype == np.float32 and conds.shape == (records[0]["inferences"], 256)
    assert np.isfinite(conds).all() and len(np.unique(conds[:, 0])) == len(conds)   # every inference its own state


def test_conditions_are_refused_in_development_and_evaluation_apartments(tmp_path):
    from floverse_lite.errors import FloverseError
    from floverse_lite.evaluation.conditions import check_training_scenes
    from floverse_lite.geometry.sceneio import save_scene
    from floverse_lite.geometry.scenes import generate_apartment

    check_training_scenes(_one_scene(tmp_path))                       # seed 0: a training apartment
    for seed, what in ((70003, "development apartment"), (50001, "evaluation apartment")):
        folder = tmp_path / f"s{seed}"
        save_scene(generate_apartment(seed), folder / "a")
        with pytest.raises(FloverseError, match=what):
            check_training_scenes(folder)


def test_the_distill_command_refuses_a_student_step_count_before_any_episode(tmp_path, capsys):
    from floverse_lite.cli import build_parser, main

    args = build_parser().parse_args(["distill", "--scenes", "s", "--out", "o"])
    d = DistillConfig()
    assert (args.denoise_steps, args.noises, args.steps, args.batch_size, args.lr, args.seed) == \
        (d.denoise_steps, d.noises, d.steps, d.batch_size, d.lr, d.seed)        # one set of defaults

    assert main(["distill", "--scenes", str(tmp_path), "--out", str(tmp_path / "o"), "--denoise-steps", "3"]) == 2
    assert "one of [1, 2, 5] DDIM steps" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_docs_say_what_the_bundled_students_records_give():
    """docs/measured.md §14 states the bundled student's distance to its teacher and its closed-loop gaps in prose:
    each is checked here against the log and the records."""
    import csv

    from floverse_lite.evaluation.metrics import paired
    from floverse_lite.evaluation.runner import folder_records
    from floverse_lite.models.checkpoint import load as load_ckpt
    from floverse_lite.samples import SAMPLES_DIR, THREEDIFF_2STEP_CHECKPOINT

    page = (SAMPLES_DIR.parent / "docs" / "measured.md").read_text()
    readme = (SAMPLES_DIR / "README.md").read_text()
    state = load_ckpt(THREEDIFF_2STEP_CHECKPOINT)
    assert state["config"]["distilled_steps"] == 2
    n = state["train"]["conditions"]
    assert f"{n:,} conditions" in page and f"{n:,} conditions" in readme
    log = list(csv.DictReader(open(SAMPLES_DIR / "threediff_2step_log.csv")))
    first, last = float(log[0]["held_rmse"]), float(log[-1]["held_rmse"])
    assert f"lie {last:.3f} m" in page and f"lies {first:.3f} m away" in page
    R = SAMPLES_DIR / "results"
    gap = {}
    for agg in ("mean", "seen"):
        for g in ("point", "object", "image"):
            t = paired(folder_records(R / "sampling" / "ddpm_10_n16" / agg / g),
                       folder_records(R / "distilled" / "eval" / agg / g))
            assert t["n"] == 200
            gap[agg, g] = (round(100 * (t["sr_b"] - t["sr_a"]), 1), t["p"])
    assert all(abs(d) <= 2.5 and p > 0.5 for (agg, _), (d, p) in gap.items() if agg == "mean")
    assert "within 2.5 points either\nway, every p above 0.5" in page
    (dp, _), (do, po), (di, pi) = gap["seen", "point"], gap["seen", "object"], gap["seen", "image"]
    assert f"{dp:.1f} points above on PointNav and {-do:.1f} and {-di:.1f} points below" in page.replace("\n", " ")
    assert f"(p = {po:.2f} and {pi:.2f})" in page
    assert min(d for d, _ in gap.values()) < -2.0          # so the kit's default stays the teacher's sampling


def test_an_evaluation_of_a_student_at_another_sampling_is_refused_before_its_folder_is_touched(tmp_path):
    from floverse_lite.evaluation.learned import learned_factory
    from floverse_lite.evaluation.protocol import ProtocolConfig
    from floverse_lite.evaluation.runner import EvalConfig, evaluate
    from floverse_lite.samples import THREEDIFF_2STEP_CHECKPOINT

    factory = learned_factory(THREEDIFF_2STEP_CHECKPOINT)
    with pytest.raises(ValueError, match="--sampler ddim --denoise-steps 2"):
        evaluate(factory, _one_scene(tmp_path), tmp_path / "out", EvalConfig(episodes_per_scene=1), progress=False)
    assert not (tmp_path / "out").exists()
    factory.check(EvalConfig(protocol=ProtocolConfig(sampler="ddim", denoise_steps=2)))     # its own sampling
    learned_factory(THREEDIFF_2STEP_CHECKPOINT.with_name("threediff.pt")).check(EvalConfig())  # any for a teacher
