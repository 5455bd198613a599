"""One checkpoint module for planners and refiners: save, load(expect=KIND), peek; the bundled files still load."""
import pytest
import torch

from floverse_lite.models import checkpoint as ck
from floverse_lite.models.refiner import RefinerConfig, TrajectoryRefiner
from floverse_lite.samples import SAMPLES_DIR

SMALL = RefinerConfig(down_dims=(16, 32), embed_dim=32)


@pytest.mark.parametrize("name, kind, has_refiner", [
    ("checkpoints/refiner.pt", ck.REFINER, True), ("threediff.pt", ck.PLANNER, False),
    ("threediff_wo_f.pt", ck.PLANNER, False), ("with refiner", ck.PLANNER, True),
    ("refiner taken out", ck.PLANNER, False)])
def test_bundled_checkpoints_peek_and_load(name, kind, has_refiner, tmp_path, refined_threediff):
    path = SAMPLES_DIR / name
    if name == "with refiner":                 # threediff.pt with checkpoints/refiner.pt stored inside
        path = refined_threediff
    if name == "refiner taken out":            # the same planner without its refiner
        state = ck.load(refined_threediff)
        del state["refiner"]
        path = ck.save(tmp_path / "taken_out.pt", state)
    info = ck.peek(path)
    assert (info.kind, info.has_refiner) == (kind, has_refiner)
    assert info.config == dict(ck.load(path, expect=kind)["config"])
    if kind == ck.PLANNER:
        planner, refiner = ck.load_planner(path)
        # a checkpoint written before a config field existed loads with the field's default
        stored = planner.config.to_dict()
        assert {k: stored[k] for k in info.config} == info.config and (refiner is not None) == has_refiner
        with pytest.raises(ck.CheckpointError, match="not a floverse-lite refiner checkpoint"):
            ck.load(path, expect=ck.REFINER)
    if has_refiner:
        refiner, state = ck.load_refiner(path)
        assert isinstance(refiner, TrajectoryRefiner) and ck.kind_of(state) == ck.REFINER
    else:
        with pytest.raises(ck.CheckpointError, match="without a refiner"):
            ck.load_refiner(path)


def test_one_tag_key_and_legacy_files(tmp_path):
    torch.manual_seed(0)
    refiner = TrajectoryRefiner(SMALL)
    path = ck.save_refiner(tmp_path / "r.pt", refiner, None, None, 3, [])
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == ck.REFINER and "kind" not in raw
    legacy = {("kind" if k == "format" else k): v for k, v in raw.items()}    # as written before the one tag key
    torch.save(legacy, tmp_path / "old.pt")
    again, state = ck.load_refiner(tmp_path / "old.pt")
    assert ck.peek(tmp_path / "old.pt") == ck.CheckpointInfo(ck.REFINER, SMALL.to_dict(), True, 3)
    for a, b in zip(again.state_dict().values(), refiner.state_dict().values()):
        assert torch.equal(a, b)
    with pytest.raises(ck.CheckpointError, match="not a floverse-lite planner checkpoint"):
        ck.load(path)                                   # expect defaults to a planner
    with pytest.raises(ck.CheckpointError, match="lacks 'state_dict'"):
        ck.save(tmp_path / "bad.pt", {"config": {}}, ck.REFINER)
        ck.load(tmp_path / "bad.pt", expect=ck.REFINER)
    with pytest.raises(ValueError, match="kind must be one of"):
        ck.save(tmp_path / "x.pt", {}, "other")


def test_with_refiner_stores_the_refiner_inside_a_copy_of_the_planner(tmp_path, refined_threediff):
    from floverse_lite.samples import REFINER_CHECKPOINT, THREEDIFF_CHECKPOINT

    planner, refiner = ck.load_planner(refined_threediff)
    alone, _ = ck.load_refiner(REFINER_CHECKPOINT)
    bundled, none = ck.load_planner(THREEDIFF_CHECKPOINT)
    assert none is None and refiner is not None and refiner.config == alone.config
    for a, b in zip(refiner.state_dict().values(), alone.state_dict().values()):
        assert torch.equal(a, b)
    for a, b in zip(planner.state_dict().values(), bundled.state_dict().values()):
        assert torch.equal(a, b)
    stored, source = ck.load(refined_threediff), ck.load(THREEDIFF_CHECKPOINT)
    assert {k: stored[k] for k in ("config", "train", "step")} == {k: source[k] for k in ("config", "train", "step")}
    # a planner checkpoint holding a refiner gives its refiner; one without is refused, as is another horizon
    again = ck.with_refiner(THREEDIFF_CHECKPOINT, refined_threediff, tmp_path / "again.pt")
    assert ck.peek(again).has_refiner
    with pytest.raises(ck.CheckpointError, match="without a refiner"):
        ck.with_refiner(THREEDIFF_CHECKPOINT, THREEDIFF_CHECKPOINT, tmp_path / "x.pt")
    short = ck.save_refiner(tmp_path / "short.pt", TrajectoryRefiner(RefinerConfig(down_dims=(8, 16), embed_dim=16,
                                                                                   horizon=8)), None, None, 0, [])
    with pytest.raises(ck.CheckpointError, match="refines 8-waypoint plans; the planner .* plans 16"):
        ck.with_refiner(THREEDIFF_CHECKPOINT, short, tmp_path / "x.pt")
    assert not (tmp_path / "x.pt").exists()


def test_a_config_mismatch_names_a_key_left_at_its_default():
    """A key one config leaves out is its default: the error says so rather than printing None."""
    with pytest.raises(ck.CheckpointError, match=r"plan_rooms: checkpoint True vs asked unset \(the default\)"):
        ck.check_config("run/checkpoint.pt", {"plan_rooms": True, "plan_view": "ego_route"}, {"plan_view": "ego_route"})
