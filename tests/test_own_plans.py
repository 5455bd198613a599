"""The refiner behind a frozen planner (train.own_plans) and the episode's depth memory (models.memory)."""
import hashlib
import json

import numpy as np
import pytest
import torch

from floverse_lite.geometry.camera import Camera
from floverse_lite.models.bev import BEVGrid, occupancy
from floverse_lite.models.memory import DepthMemory
from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner
from floverse_lite.samples import SAMPLES_DIR, THREEDIFF_CHECKPOINT


def _wall_frame(camera: Camera, distance: float = 1.0) -> np.ndarray:
    """(H, W) metres: a wall `distance` m ahead filling the view (z-depth is the same on every pixel)."""
    return np.full((camera.height, camera.width), distance, np.float32)


def test_memory_keeps_what_the_frame_no_longer_shows():
    cam = Camera()
    grid = BEVGrid(30, 50, 0.1, x0=-1.0)
    mem = DepthMemory(cam)
    added = mem.add(_wall_frame(cam), [0.0, 0.0, 0.0])                 # a wall 1 m ahead of the origin
    assert added > 0 and mem.add(_wall_frame(cam), [0.0, 0.0, 0.0]) == 0   # the same frame adds nothing
    assert np.allclose(mem.points[:, 0], 1.0, atol=0.05)               # world x of the wall
    # seen from where it was taken, the memory's map is the frame's own map, but for the binning on 5 cm cells
    here = mem.occupancy([0.0, 0.0, 0.0], grid)[0].numpy() == 0
    frame = occupancy(_wall_frame(cam), grid, cam)[0].numpy() == 0
    assert (here & frame).sum() >= 0.8 * frame.sum() and (here & ~frame).sum() <= 0.2 * frame.sum()
    # walked 1.5 m on past it (through the wall, for the geometry's sake) and turned: the wall is behind
    moved = mem.occupancy([1.5, 0.0, 0.0], grid)[0].numpy() == 0
    rows = np.flatnonzero(moved.any(1))
    assert rows.size and np.allclose(grid.x0 + (rows + 0.5) * grid.cell, -0.5, atol=0.1)
    with pytest.raises(ValueError, match="depth"):
        mem.add(np.zeros(5, np.float32), [0, 0, 0])


def test_refiner_config_names_its_map_and_reads_as_stored():
    assert "sdf_source" not in RefinerConfig().to_dict()                # the paper's map: a stored config as it was
    m = RefinerConfig.memory()
    assert m.sdf_source == "memory" and m.grid.x0 == -1.0 and m.grid.x1 == pytest.approx(2.0)
    assert RefinerConfig.from_dict(m.to_dict()) == m
    with pytest.raises(ValueError, match="sdf_source"):
        RefinerConfig(sdf_source="lidar")
    with pytest.raises(ValueError, match="x0"):
        RefinerConfig(x0=0.5)


def test_policy_with_a_memory_refiner_remembers(tmp_path):
    from floverse_lite.models.checkpoint import save_refiner, with_refiner
    from floverse_lite.models.policy import PlannerPolicy
    from floverse_lite.sim.episode import Task
    from floverse_lite.geometry.floorplan import FloorPlan

    torch.manual_seed(0)
    ref = TrajectoryRefiner(RefinerConfig.memory())
    r = save_refiner(tmp_path / "ref.pt", ref, None, None, 0, [])
    both = with_refiner(THREEDIFF_CHECKPOINT, r, tmp_path / "both.pt")
    policy = PlannerPolicy.load(both)
    plan = FloorPlan.load(SAMPLES_DIR / "dataset" / "scenes" / "apartment_0003" / "floorplan_0.png")
    state = policy.reset(Task("point", plan, goal_xy=np.array([2.0, 1.0])))
    cam = policy.refiner.camera
    rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
    g = torch.Generator().manual_seed(0)
    out = policy.sample(state, rgb, _wall_frame(cam), [0.0, 0.0, 0.0], 3, g)
    assert out.shape == (3, 16, 2) and len(state.memory) > 0
    first = len(state.memory)
    far = np.full((cam.height, cam.width), cam.far, np.float32)        # a frame that sees nothing
    policy.sample(state, rgb, far, [1.5, 0.0, 0.0], 3, g)
    assert len(state.memory) == first                                   # the wall stays remembered
    behind = state.sdf.values.numpy()[:10]                              # rows x in [-1, 0): behind the agent
    assert (behind < 0.1).any()                                         # the wall, 0.5 m behind, is on the map


@pytest.fixture(scope="module")
def dagger_dataset(tmp_path_factory, cut_bundled_dataset):
    """The bundled dataset cut to one train scene, with a short DAgger round of an untrained planner (it collides)."""
    from floverse_lite.evaluation.dagger import dagger_round
    from floverse_lite.evaluation.protocol import ProtocolConfig
    from floverse_lite.models.checkpoint import save
    from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner

    root = cut_bundled_dataset(tmp_path_factory.mktemp("own") / "ds")
    torch.manual_seed(0)
    cfg = PlannerConfig.lite(history=1, obs_rgb=False, path_points=8)
    planner = save(root.parent / "untrained.pt", {"config": cfg.to_dict(), "ema": ThreeDiffPlanner(cfg).state_dict(),
                                                  "step": 0})
    dagger_round(root, SAMPLES_DIR / "scenes", planner, 1, per_episode=4, contact_share=0.5, batch=2,
                 protocol=ProtocolConfig(n_samples=4, max_steps=40), episodes_per_scene=2, progress=False)
    return root


def test_own_plans_frame_and_memory(dagger_dataset, tmp_path):
    from floverse_lite.train.own_plans import KINDS, own_plan_arrays, train_on_plans

    torch.set_num_threads(1)
    grid = dict(rows=30, x0=-1.0)
    frame = own_plan_arrays(dagger_dataset, SAMPLES_DIR / "scenes", THREEDIFF_CHECKPOINT, RefinerConfig(**grid),
                            tmp_path / "frame.npz", n=2, dagger=1, progress=False)
    mem = own_plan_arrays(dagger_dataset, SAMPLES_DIR / "scenes", THREEDIFF_CHECKPOINT, RefinerConfig.memory(),
                          tmp_path / "memory.npz", n=2, dagger=1, progress=False, reuse=frame)
    a, b = np.load(frame), np.load(mem)
    N = len(a["target"])
    assert a["coarse"].shape == (N, 2, 16, 2) and a["sdf"].shape == (N, 30, 50)
    assert np.array_equal(a["coarse"], b["coarse"]) and np.array_equal(a["kind"], b["kind"])
    assert set(np.unique(a["kind"])) >= {0, 1} and KINDS[0] == "expert"
    # the plans are the planner's: near the expert's path at its states, not copies of it
    err = np.linalg.norm(a["coarse"] - a["target"][:, None], axis=-1).mean()
    assert 0.005 < err < 1.0
    # the current frame never shows what is behind the agent; the memory does, for states past obstacles
    assert not (a["sdf"][:, :10] <= 0).any() and (b["sdf"][:, :10] <= 0).any()
    assert json.loads(str(b["config"]))["refiner"]["sdf_source"] == "memory"
    with pytest.raises(ValueError, match="another"):
        own_plan_arrays(dagger_dataset, SAMPLES_DIR / "scenes", THREEDIFF_CHECKPOINT, RefinerConfig(),
                        tmp_path / "other.npz", n=3, dagger=1, progress=False, reuse=frame)
    with pytest.raises(ValueError, match="another refiner config"):
        train_on_plans(mem, tmp_path / "run", RefinerConfig(), steps=2)
    saved = train_on_plans(mem, tmp_path / "run", RefinerConfig.memory(), steps=4, batch_size=8, snapshot_every=2,
                           log_every=2, progress=lambda *_: None)
    assert [p.name for p in saved] == ["refiner_2.pt", "refiner_4.pt"]
    stamp = saved[-1].stat().st_mtime_ns
    assert train_on_plans(mem, tmp_path / "run", RefinerConfig.memory(), steps=4, progress=lambda *_: None) == saved
    assert saved[-1].stat().st_mtime_ns == stamp                        # a finished folder is left as it is


def test_train_refiner_behind_a_planner_refuses_before_work(tmp_path, capsys):
    from floverse_lite.cli import main

    base = ["train-refiner", "--data", str(SAMPLES_DIR / "dataset"), "--out", str(tmp_path / "r")]
    for extra, names in ((["--sdf", "memory"], "--planner"),
                         (["--planner", str(THREEDIFF_CHECKPOINT), "--sdf", "memory", "--dagger", "1"], "--scenes"),
                         (["--planner", str(THREEDIFF_CHECKPOINT), "--plans", "0"], "--plans")):
        assert main(base + extra) != 0
        assert names in capsys.readouterr().err
    assert not (tmp_path / "r" / "plans.npz").exists()


def test_a_residual_refiner_denoises_the_correction():
    torch.manual_seed(0)
    plain, res = TrajectoryRefiner(RefinerConfig()), TrajectoryRefiner(RefinerConfig(residual=True))
    steps = torch.tensor([0.1, 0.02]).expand(16, 2)
    coarse = torch.cumsum(steps, 0)[None].repeat(3, 1, 1)                        # (3, 16, 2) m, a gentle curve
    target = coarse + torch.linspace(0, 0.2, 16)[None, :, None] * torch.tensor([0.0, 1.0])
    assert torch.allclose(res._clean(coarse, coarse), torch.zeros(3, 16, 2))     # no correction: zeros
    assert torch.allclose(res._positions(res._clean(target, coarse), coarse), target, atol=1e-6)
    assert torch.allclose(plain._positions(plain._clean(target, coarse), coarse), target, atol=1e-6)
    sdf = torch.full((3, 20, 50), 2.0)
    for r in (plain, res):                                                        # the same loss terms either way
        out = r.loss(target, coarse, sdf, torch.Generator().manual_seed(0))
        assert set(out) == {"loss", "noise", "collision"} and torch.isfinite(out["loss"])
    assert RefinerConfig.from_dict(RefinerConfig(residual=True, coarse="mean").to_dict()).residual
    with pytest.raises(ValueError, match="coarse"):
        RefinerConfig(coarse="median")


def test_train_refiner_behind_a_planner_end_to_end(dagger_dataset, tmp_path, capsys):
    from floverse_lite.cli import main
    from floverse_lite.models.checkpoint import load_refiner

    out = tmp_path / "mem"
    args = ["train-refiner", "--data", str(dagger_dataset), "--planner", str(THREEDIFF_CHECKPOINT), "--dagger", "1",
            "--sdf", "memory", "--scenes", str(SAMPLES_DIR / "scenes"), "--out", str(out), "--steps", "2",
            "--snapshot-every", "1", "--plans", "1", "--batch-size", "4", "--threads", "1"]
    assert main(args) == 0
    assert "2 snapshots" in capsys.readouterr().out
    refiner, ckpt = load_refiner(out / "refiner_2.pt")
    assert refiner.config == RefinerConfig.memory() and ckpt["step"] == 2 and ckpt["log"][-1]["step"] == 2
    assert (out / "plans.npz").is_file()


def test_the_docs_say_what_the_refiner_records_give():
    """docs/threediff.md reads the bundled refiner runs in words: each claim is checked here against the records
    (results/refiner/, behind the first full run's planner) and the bundled refiner's training record (the full run's
    refiner stage)."""
    from floverse_lite.evaluation.metrics import paired
    from floverse_lite.evaluation.runner import folder_records
    from floverse_lite.experiments.frontpage import refiner_runs
    from floverse_lite.models.checkpoint import load_refiner
    from floverse_lite.samples import THREEDIFF_REFINER_CHECKPOINT

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    goals = ("point", "object", "image")

    def sr(recs, g):
        return np.mean([r["success"] for r in recs if r["goal_type"] == g])

    runs = refiner_runs()
    base = runs[0][4]
    snaps = {(name, step): recs for name, _, step, recs, _ in runs}
    frame = {k: v for k, v in snaps.items() if k[0] in ("frame", "frame_6000", "frame_mean")}
    # "below the planner alone at 750 steps, above it on every goal type from 1,500 on"
    assert "below the planner alone at 750 steps, above it on every goal type from 1,500 on" in page
    assert sr(frame["frame", 750], "point") < sr(base, "point") and sr(frame["frame", 750], "object") < sr(base, "object")
    assert all(sr(v, g) > sr(base, g) for (_, step), v in frame.items() if step >= 1500 for g in goals)

    def collision_share(recs, g):
        fails = [r for r in recs if r["goal_type"] == g and not r["success"]]
        return sum(r["failure"] == "collisions" for r in fails) / len(fails)
    # "the 16th collision ends at most half of them with the refiner, nearly all without"
    assert "ends at most half of them with the refiner, nearly all without" in page
    assert all(collision_share(base, g) > 0.85 for g in ("object", "image"))
    assert all(collision_share(v, g) <= 0.5 for (_, step), v in frame.items() if step >= 1500 for g in ("object", "image"))
    # the memory variants: "never above the planner alone on PointNav or ObjectNav"
    assert "never above the planner alone on PointNav or ObjectNav" in page
    assert all(sr(v, g) <= sr(base, g) for (name, _), v in snaps.items() if name.startswith("memory")
               for g in ("point", "object"))
    # "with the kit's seen check the refiner costs: below the seen check alone on every goal type, on PointNav
    # significantly, and the failures it adds run out of the 500 steps"
    assert "below the seen check alone on every goal type, on PointNav significantly" in page
    seen = SAMPLES_DIR / "results" / "refiner" / "dev" / "seen"
    alone, refined = folder_records(seen / "none"), folder_records(seen / "frame")
    for g in goals:
        t = paired([r for r in alone if r["goal_type"] == g], [r for r in refined if r["goal_type"] == g])
        assert t["sr_b"] < t["sr_a"] and (t["p"] < 0.05 or g != "point")
    assert sum(r["failure"] == "steps" for r in refined) > sum(r["failure"] == "steps" for r in alone)
    assert sum(r["failure"] == "collisions" for r in refined) <= sum(r["failure"] == "collisions" for r in alone) + 1
    # the joint stage from the bundled planner: below the planner alone on PointNav at every checkpoint, far below at
    # first; its planner alone within noise of the one it started from; its refiner behind the frozen planner no
    # clear gain
    assert ("it is below the planner alone on PointNav at every checkpoint but the last, far below at first, and "
            "rises at every checkpoint until it comes level at the last; it is never clearly above the planner alone "
            "on any goal type") in page
    joint = sorted((step, v) for (name, step), v in snaps.items() if name == "joint")
    curve = [sr(v, "point") for _, v in joint]
    assert len(joint) >= 4 and all(x < sr(base, "point") for x in curve[:-1]) and curve[-1] >= sr(base, "point")
    assert all(b > a for a, b in zip(curve, curve[1:]))
    first = paired([r for r in base if r["goal_type"] == "point"], [r for r in joint[0][1] if r["goal_type"] == "point"])
    last = paired([r for r in base if r["goal_type"] == "point"], [r for r in joint[-1][1] if r["goal_type"] == "point"])
    assert first["p"] < 0.01 and last["p"] > 0.5
    for g in goals:
        for _, v in joint:
            t = paired([r for r in base if r["goal_type"] == g], [r for r in v if r["goal_type"] == g])
            assert not (t["sr_b"] > t["sr_a"] and t["p"] < 0.05)
    assert "within noise of the planner it started from on every goal type" in page
    planner_alone = [v for (name, _), v in snaps.items() if name == "joint_planner"]
    refiner_alone = [v for (name, _), v in snaps.items() if name == "joint_refiner"]
    assert len(planner_alone) >= 2 and len(refiner_alone) >= 2          # in the middle of the curve and at its end
    for v in planner_alone:
        for g in goals:
            assert paired([r for r in base if r["goal_type"] == g], [r for r in v if r["goal_type"] == g])["p"] > 0.3
    assert "gains nothing clear on PointNav either" in page
    for v in refiner_alone:
        t = paired([r for r in base if r["goal_type"] == "point"], [r for r in v if r["goal_type"] == "point"])
        assert t["p"] > 0.5
    # "a second DAgger round ... never above `frame` on PointNav at the same step"
    assert "never above `frame` on PointNav at the same step" in page
    twice = {step: v for (name, step), v in snaps.items() if name == "frame_dagger2"}
    shared = [step for (name, step) in snaps if name == "frame" and step in twice]
    assert shared and all(sr(twice[k], "point") <= sr(snaps["frame", k], "point") for k in shared)
    # the run's refiner stage: the recipe the page names, the snapshot the development study picked, and the bundled
    # refiner made by that recipe behind the bundled planner
    from floverse_lite.experiments import reproduction as rp
    assert (f"a DAgger round {rp.REFINER_ROUND} of its own states, {rp.REFINER_PER_EPISODE} per episode, half of them "
            "right after a collision") in page
    assert f"keeps the snapshot at {rp.REFINER_SNAPSHOT:,} of {rp.REFINER_SCHEDULE:,} steps" in page
    paper_refiner = {k: v for k, v in snaps.items() if k[0] in ("frame", "frame_6000", "frame_mean", "frame_dagger2")}
    best = max(paper_refiner, key=lambda k: np.mean([sr(paper_refiner[k], g) for g in goals]))
    assert best == ("frame_6000", rp.REFINER_SNAPSHOT)
    _, ckpt = load_refiner(THREEDIFF_REFINER_CHECKPOINT)
    t = ckpt["train"]
    assert (ckpt["step"], t["steps"], t["dagger"]) == (rp.REFINER_SNAPSHOT, rp.REFINER_SCHEDULE, rp.REFINER_ROUND)
    assert t["planner"] == hashlib.sha256(THREEDIFF_CHECKPOINT.read_bytes()).hexdigest()


def test_the_docs_say_what_the_runs_refiner_rows_give():
    """docs/threediff.md reads the full run's Table 7 rows (ThreeDiff with the refiner of the run's refiner stage
    inside, `variants.FRAME`, against ThreeDiff alone and against the kit's seen check, the paper's mean of 30) in
    words: each claim is checked here against the records."""
    from floverse_lite.evaluation.metrics import paired, summarize
    from floverse_lite.evaluation.runner import folder_records
    from floverse_lite.evaluation.tables import PAPER
    from floverse_lite.evaluation.variants import FRAME

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    ev = SAMPLES_DIR / "results" / "full" / "eval"
    t7 = PAPER["table7"]
    for phrase in ("above ThreeDiff alone on every goal type, significantly on each (paired on the same episodes), "
                   "and by more than the paper's gains", "collisions per episode fall by more than half on every "
                   "goal type", "ends few of the object and image failures with it (the rest run out of the 500 "
                   "steps, still searching)", "On PointNav few failures are left, and most of those still end at a "
                   "collision", "below the seen check on PointNav (significantly), within noise of it on ObjectNav "
                   "and ImageNav"):
        assert phrase in page, phrase

    def ends(recs):
        fails = [r for r in recs if not r["success"]]
        return sum(r["failure"] == "collisions" for r in fails) / len(fails), len(fails)
    for g in ("point", "object", "image"):
        alone, refined, seen = (folder_records(ev / g / n) for n in ("threediff", FRAME, "threediff-seen"))
        t = paired(alone, refined)
        assert t["n"] == 200 and t["p"] < 0.05 and t["sr_b"] - t["sr_a"] > (t7["ThreeDiff"][g][0] -
                                                                            t7["w/o refiner"][g][0]) / 100
        assert summarize(refined)["collisions_mean"] < summarize(alone)["collisions_mean"] / 2
        assert ends(alone)[0] > 0.85
        share, n = ends(refined)
        assert (share > 0.5 and n < 0.1 * 200) if g == "point" else share < 0.1
        s = paired(seen, refined)
        assert (s["p"] < 0.05 and s["sr_a"] > s["sr_b"]) if g == "point" else s["p"] > 0.05
    assert ("is below ThreeDiff alone on every goal type, significantly on PointNav and ImageNav, with more "
            "collisions per episode on every goal type, and the 16th collision ends every one of its PointNav "
            "failures") in page
    from floverse_lite.evaluation.variants import JOINT

    for g in ("point", "object", "image"):
        alone, joint = folder_records(ev / g / "threediff"), folder_records(ev / g / JOINT)
        t = paired(alone, joint)
        assert t["n"] == 100 and t["sr_a"] > t["sr_b"] and (t["p"] < 0.05) == (g != "object"), (g, t)
        ids = {r["episode_id"] for r in joint}
        assert summarize(joint)["collisions_mean"] > summarize([r for r in alone if r["episode_id"] in ids])[
            "collisions_mean"]
        if g == "point":
            assert all(r["failure"] == "collisions" for r in joint if not r["success"])


def test_the_docs_say_what_the_two_full_runs_rooms_rows_give():
    """docs/threediff.md reads the full run with the rooms channel against the first full run without it (the same
    episodes, `frontpage.rooms_full`) and against the development seeds (`frontpage.ROOMS_SEEDS`) in words: each
    claim is checked here against the records."""
    from floverse_lite.evaluation.development import recipe_row
    from floverse_lite.evaluation.metrics import across_runs, paired
    from floverse_lite.evaluation.runner import folder_records
    from floverse_lite.experiments.frontpage import NOROOMS, ROOMS_SEEDS

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    for phrase in ("With the paper's mean of 30 the run with the channel is above on every goal type, significantly "
                   "on PointNav only", "With the kit's seen check it is above on ObjectNav and ImageNav, "
                   "significantly on both**; on PointNav both runs are near the ceiling, and the gap is within noise",
                   "find the object-goal gain under both aggregations and none on point goals; under the mean of 30 "
                   "the full run gains on point goals and not significantly on object goals"):
        assert phrase in page, phrase
    res = SAMPLES_DIR / "results"
    gaps = {(agent, g): paired(*(folder_records(res / run / "eval" / g / agent) for run in (NOROOMS, "full")))
            for agent in ("threediff", "threediff-seen", "threediff_wo_f", "threediff_wo_f-seen")
            for g in ("point", "object", "image")}
    for agent in ("threediff", "threediff-seen"):
        for g in ("point", "object", "image"):
            t = gaps[agent, g]
            assert t["n"] == 200
            if agent == "threediff":
                assert t["sr_b"] > t["sr_a"] and (t["p"] < 0.05) == (g == "point"), (agent, g, t)
            elif g == "point":
                assert t["p"] > 0.05 and min(t["sr_a"], t["sr_b"]) > 0.9, t
            else:
                assert t["sr_b"] > t["sr_a"] and t["p"] < 0.05, (agent, g, t)
    assert ("w/o F, which reads no plan in either run, is within noise between the two runs on every goal type with "
            "both aggregations**, and each of its gaps is smaller than every significant ThreeDiff gap above") in page
    wof = [t for (agent, _), t in gaps.items() if agent.startswith("threediff_wo_f")]
    significant = [abs(t["sr_b"] - t["sr_a"]) for (agent, _), t in gaps.items()
                   if not agent.startswith("threediff_wo_f") and t["p"] < 0.05]
    assert all(t["n"] == 100 and t["p"] > 0.05 for t in wof) and significant
    assert max(abs(t["sr_b"] - t["sr_a"]) for t in wof) < min(significant)
    dev = res / "development"
    for label, goals, pairs in ROOMS_SEEDS:
        recs = {n: recipe_row(dev / n)["records"] for pair in pairs for n in pair}
        for g in goals:
            r = across_runs([([x for x in recs[a] if x["goal_type"] == g], [x for x in recs[b] if x["goal_type"] == g])
                             for a, b in pairs])
            if g == "object":
                assert r["mean"] > 0 and r["p_pooled"] < 0.05, (label, r)
            elif g == "point":
                assert r["p_pooled"] > 0.05, r


def test_no_page_or_notebook_holds_a_reading_still_to_write():
    """Every reading is written: no placeholder token (NAME_READING, READING_TO_WRITE) on a page or in a notebook."""
    import re

    root = SAMPLES_DIR.parent
    files = [root / "README.md", *(root / "docs").glob("*.md"), *(root / "notebooks").glob("*.ipynb")]
    left = [f.name for f in files if re.search(r"\b(READING_TO_WRITE|[A-Z]+_READING)\b", f.read_text())]
    assert not left, left


def test_the_docs_say_what_the_runs_plan_rows_give():
    """docs/threediff.md's reading of the full run's Table 2 and plan views: each claim checked against the
    records (ThreeDiff against w/o F with the mean and with the seen check; the paper's two views against w/o F)."""
    from floverse_lite.evaluation.tables import paired_in_folder

    page = " ".join((SAMPLES_DIR.parent / "docs" / "threediff.md").read_text().split())
    assert ("ThreeDiff is above its w/o F on PointNav with both aggregations, and on ObjectNav with the kit's seen "
            "check") in page and "on ImageNav it is above with neither" in page
    assert ("are not above no plan on any goal type, and the egocentric crop is below it on PointNav") in page
    ev = SAMPLES_DIR / "results" / "full" / "eval"
    for g in ("point", "object", "image"):
        for agent, wo in (("threediff", "threediff_wo_f"), ("threediff-seen", "threediff_wo_f-seen")):
            r = paired_in_folder(ev, g, agent, wo)
            up = r["sr_a"] > r["sr_b"] and r["p"] < 0.05
            assert up == (g == "point" or (g == "object" and agent == "threediff-seen")), (g, agent, r)
        for view in ("threediff_global", "threediff_egocentric"):
            r = paired_in_folder(ev, g, view, "threediff_wo_f")
            assert not (r["sr_a"] > r["sr_b"] and r["p"] < 0.05), (g, view, r)
            below = r["sr_a"] < r["sr_b"] and r["p"] < 0.05
            assert below == (g == "point" and view == "threediff_egocentric"), (g, view, r)
