"""Training the refiner (§5.3): perturbed coarse plans head into obstacles, training logs both terms and resumes."""
import math

import numpy as np
import torch

from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner
from floverse_lite.models.sdf import read_sdf, signed_distance
from floverse_lite.train.refiner import (clearance_report, export_refiner, load_refiner, perturb_towards_obstacles,
                                        train_refiner)

SMALL = RefinerConfig(down_dims=(16, 32), embed_dim=32)


def test_perturbation_heads_into_the_nearby_obstacle_and_keeps_step_lengths():
    r = TrajectoryRefiner(SMALL)
    occ = np.ones((8, 20, 50), np.float32)
    occ[:, 12:15, 17:21] = 0                       # a box ahead and to the left (y ~ +0.45 .. +0.8 m)
    sdf = signed_distance(occ, r.grid)
    x = 0.1 * torch.arange(1, 17, dtype=torch.float32)
    target = torch.stack([x, torch.zeros(16)], -1).expand(8, 16, 2).clone()
    coarse = perturb_towards_obstacles(target, sdf, r, torch.Generator().manual_seed(0), p_towards=1.0, noise_m=0.0)
    assert (coarse[:, -1, 1] > 0.2).all()          # turned left, into the box
    assert (read_sdf(sdf, coarse, r.grid).amin(-1) < read_sdf(sdf, target, r.grid).amin(-1)).all()
    steps = torch.diff(coarse, dim=1).norm(dim=-1)
    torch.testing.assert_close(steps, torch.full_like(steps, 0.1))
    # no obstacle near: only small random turns
    free = signed_distance(np.ones((8, 20, 50), np.float32), r.grid)
    c2 = perturb_towards_obstacles(target, free, r, torch.Generator().manual_seed(0), p_towards=1.0, noise_m=0.0)
    ang = torch.atan2(c2[:, -1, 1], c2[:, -1, 0]).abs()
    assert ang.max() < math.radians(30)


def test_train_refiner_logs_both_terms_and_resumes(small_dataset, tmp_path):
    _, root, _ = small_dataset
    out = tmp_path / "refiner.pt"
    msgs = []
    train_refiner(root, out, steps=4, batch_size=8, config=SMALL, save_every=2, log_every=2, progress=msgs.append)
    r, ckpt = load_refiner(out)
    assert ckpt["step"] == 4 and [e["step"] for e in ckpt["log"]] == [2, 4]
    assert all(e["noise"] > 0 and 0 < e["collision"] <= 1 for e in ckpt["log"])
    train_refiner(root, out, steps=6, batch_size=8, config=SMALL, save_every=2, log_every=2, progress=msgs.append)
    r2, ckpt2 = load_refiner(out)
    assert ckpt2["step"] == 6 and [e["step"] for e in ckpt2["log"]] == [2, 4, 6]
    assert any("resuming" in m for m in msgs)
    sdf = signed_distance(np.ones((2, 20, 50), np.float32), r2.grid)

    # the shipped form: weights only; it loads, refines the same, and refuses to resume
    exp = export_refiner(out, tmp_path / "weights.pt")
    r3, ckpt3 = load_refiner(exp)
    assert ckpt3["optimizer"] is None and ckpt3["step"] == 6
    assert exp.stat().st_size < out.stat().st_size / 2
    a = r2.refine(torch.zeros(2, 16, 2), sdf, torch.Generator().manual_seed(5))
    b = r3.refine(torch.zeros(2, 16, 2), sdf, torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    import pytest
    with pytest.raises(ValueError, match="weights only"):
        train_refiner(root, exp, steps=8, batch_size=8, config=SMALL, progress=msgs.append)


def test_load_refiner_rejects_other_files(tmp_path):
    import pytest

    from floverse_lite.errors import FloverseError
    p = tmp_path / "x.pt"
    torch.save({"state_dict": {}}, p)
    with pytest.raises(FloverseError, match="not a floverse-lite"):
        load_refiner(p)


def _box_ahead(refiner, n=8):
    """SDFs (n, 20, 50) of a box 0.8-1.1 m ahead across the heading, and n straight 1.6 m plans through it."""
    occ = np.ones((n, 20, 50), np.float32)
    occ[:, 8:11, 23:27] = 0
    x = 0.1 * torch.arange(1, 17, dtype=torch.float32)
    return signed_distance(occ, refiner.grid), torch.stack([x, torch.zeros(16)], -1).expand(n, 16, 2).clone()


def test_clearance_report_sees_a_refiner_move_a_plan_off_an_obstacle():
    """The bundled refiner moves plans that run through a box away from it; a refiner that returns its input
    does not, and the report says so (numbers checked against the SDF read directly)."""
    from floverse_lite.models.checkpoint import load_refiner as load
    from floverse_lite.samples import SAMPLES_DIR

    trained, _ = load(SAMPLES_DIR / "checkpoints" / "refiner.pt")
    sdf, coarse = _box_ahead(trained)
    rep = clearance_report(trained, sdf, coarse, torch.Generator().manual_seed(0))
    torch.testing.assert_close(rep["min_clear_before"], read_sdf(sdf, coarse, trained.grid).amin(-1))
    torch.testing.assert_close(rep["min_clear_after"], read_sdf(sdf, rep["refined"], trained.grid).amin(-1))
    assert rep["hit_before"] == 1.0 and rep["hit_after"] < 1.0                      # every plan hit; fewer do
    assert rep["min_clear_after"].mean() > rep["min_clear_before"].mean() + 0.02

    class Unchanged(TrajectoryRefiner):
        def refine(self, coarse, sdf, generator=None):
            return coarse.clone()

    same = clearance_report(Unchanged(SMALL), sdf, coarse, torch.Generator().manual_seed(0))
    assert same["hit_after"] == same["hit_before"] == 1.0
    torch.testing.assert_close(same["min_clear_after"], same["min_clear_before"])
    clear = coarse.clone()
    clear[..., 1] = 1.5                                                             # 1.5 m to the left of the box
    assert clearance_report(Unchanged(SMALL), sdf, clear, torch.Generator())["hit_before"] == 0.0
