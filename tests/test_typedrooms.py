"""Typed rooms on the plan (`geometry.typedrooms`, `data.rooms`) and the planner's rooms channel (`plan_rooms`)."""
import json

import numpy as np
import pytest
import torch

from floverse_lite.data.rooms import add_typed_rooms, dataset_room_prior, load_rooms
from floverse_lite.errors import EpisodeError, SceneError
from floverse_lite.geometry.catalogue import ROOM_TYPES
from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.geometry.sceneio import load_scene
from floverse_lite.geometry.typedrooms import NO_ROOM, TypedRooms, count_rooms, goal_weights, room_prior
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner, plan_channels
from floverse_lite.models.planviews import EgocentricView
from floverse_lite.models.policy import PlannerPolicy
from floverse_lite.samples import SAMPLES_DIR
from floverse_lite.sim.episode import Task

TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16, history=2)
SCENE = SAMPLES_DIR / "scenes" / "apartment_0000"
DATA = SAMPLES_DIR / "dataset"


def _centroid(poly):
    return np.asarray(poly, float).mean(0)


def test_typed_rooms_paint_each_room_with_its_type_and_survive_a_round_trip(tmp_path):
    scene = load_scene(SCENE)
    rooms = TypedRooms.from_scene(scene, 0)
    assert rooms is not None and len(rooms.ids) == len(scene.rooms)
    plan = FloorPlan.load(DATA / "scenes" / "apartment_0000" / "floorplan_0.png")
    types = rooms.raster(plan.frame)
    assert types.shape == plan.frame.shape and types.dtype == np.int8
    for r in scene.rooms:   # the rooms are rectangles: the centroid is inside
        rc = plan.frame.world_to_index(_centroid(r["polygon"]))
        assert types[rc[0], rc[1]] == ROOM_TYPES.index(r["type"])
    assert types[0, 0] == NO_ROOM                                  # the plan's margin is outside every room
    rooms.save(tmp_path / "rooms_0.json")
    again = TypedRooms.load(tmp_path / "rooms_0.json")
    assert again.types == rooms.types and np.array_equal(again.raster(plan.frame), types)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(SceneError, match="bad.json"):
        TypedRooms.load(tmp_path / "bad.json")
    with pytest.raises(SceneError, match="garage"):
        TypedRooms(0, (1,), ("garage",), (np.zeros((3, 2)),))


def test_room_prior_counts_the_goal_objects_and_weights_the_likeliest_type_one():
    rooms = TypedRooms(0, (0, 1, 2), ("kitchen", "bedroom", "bedroom"), (np.zeros((3, 2)),) * 3)
    goals = [{"category": "bed", "room": 1}, {"category": "bed", "room": 2}, {"category": "desk", "room": 1},
             {"category": "desk", "room": 0}, {"category": "desk", "room": 2}, {"category": "sink", "room": 9}]
    counts = count_rooms(goals, rooms)
    assert counts == {"bed": {"bedroom": 2}, "desk": {"bedroom": 2, "kitchen": 1}}   # room 9 has no type
    prior = room_prior(counts)
    assert prior["desk"] == {"bedroom": 0.6667, "kitchen": 0.3333}
    w = goal_weights(prior, "desk")
    assert w[ROOM_TYPES.index("bedroom")] == 1.0 and w[ROOM_TYPES.index("kitchen")] == pytest.approx(0.5, abs=1e-3)
    assert not goal_weights(prior, "sink").any() and not goal_weights(prior, None).any()


def test_a_dataset_gets_its_rooms_and_a_prior_without_its_unseen_categories(tmp_path):
    import shutil

    data = tmp_path / "ds"
    shutil.copytree(DATA, data)
    for f in data.glob("scenes/*/rooms_*.json"):
        f.unlink()
    scenes = sorted(p.name for p in (data / "scenes").iterdir())
    with pytest.raises(EpisodeError, match="add_typed_rooms"):
        dataset_room_prior(data, scenes)
    assert load_rooms(data, scenes[0], 0) is None
    assert add_typed_rooms(data, SAMPLES_DIR / "scenes") >= len(scenes)
    assert load_rooms(data, scenes[0], 0) is not None
    prior = dataset_room_prior(data, scenes)
    unseen = set(json.loads((data / "dataset.json").read_text())["unseen_categories"])
    kept = {g["category"] for f in data.glob("scenes/*/objects_*.json") for g in json.loads(f.read_text())["kept"]}
    assert prior and set(prior) == kept - unseen
    assert all(abs(sum(row.values()) - 1) < 1e-3 for row in prior.values())
    with pytest.raises(EpisodeError, match="scene.json"):
        add_typed_rooms(data, tmp_path)


def test_the_rooms_crop_shades_the_goal_rooms_around_the_agent():
    scene = load_scene(SCENE)
    rooms = TypedRooms.from_scene(scene, 0)
    plan = FloorPlan.load(DATA / "scenes" / "apartment_0000" / "floorplan_0.png")
    kitchen = next(r for r in scene.rooms if r["type"] == "kitchen")
    here = np.array([*_centroid(kitchen["polygon"]), 0.7])
    w = np.zeros(len(ROOM_TYPES), np.float32)
    w[ROOM_TYPES.index("kitchen")] = 1.0
    view = EgocentricView(plan, 32, 0.1, rooms, w)
    crop = view.rooms(here)
    assert crop.shape == (32, 32) and crop[16, 16] == pytest.approx(1.0)
    assert 0 < crop.mean() < 1                                    # the kitchen, not the whole crop
    assert view.channels(here, rooms=True).shape == (2, 32, 32)
    assert not EgocentricView(plan, 32, 0.1).rooms(here).any()    # no rooms given: zeros
    w2 = w.copy()
    w2[ROOM_TYPES.index("kitchen")], w2[ROOM_TYPES.index("bedroom")] = 0.0, 1.0
    assert EgocentricView(plan, 32, 0.1, rooms, w2).rooms(here)[16, 16] == 0.0   # a bed is not in the kitchen


def test_plan_rooms_is_a_channel_in_training_masked_with_the_category_and_read_in_closed_loop():
    from floverse_lite.train.samples import PlannerSamples, train_scenes

    with pytest.raises(ValueError, match="plan_rooms"):
        PlannerConfig.lite(plan_view="route", plan_rooms=True)
    assert "plan_rooms" not in PlannerConfig.lite(plan_view="ego_route").to_dict()   # stored configs unchanged
    scenes = train_scenes(DATA)
    prior = dataset_room_prior(DATA, scenes)
    cfg = PlannerConfig.lite(plan_view="ego_route", plan_rooms=True, room_prior=prior, **TINY)
    assert plan_channels(cfg) == 2 and PlannerConfig.from_dict(cfg.to_dict()) == cfg
    samples = PlannerSamples(DATA, scenes, cfg, max_episodes=6)
    shaded = samples.ego[:, 1].reshape(len(samples), -1).max(1) > 0
    has_category = np.array([bool(samples.episodes[e].category) for e in samples.episode])
    assert shaded.any() and not (shaded & ~has_category).any()    # only episodes with a category are shaded
    i = np.flatnonzero(shaded)[:1].repeat(2)
    b = samples.batch(i, torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
    assert b["plan"][0, 1].max() > 0 and b["plan"][1, 1].max() == 0   # the category masked: no rooms either
    assert torch.equal(b["plan"][0, 0], b["plan"][1, 0])

    torch.manual_seed(0)
    net = ThreeDiffPlanner(cfg)
    pol = PlannerPolicy(net)
    scene = load_scene(SCENE)
    plan = FloorPlan.load(DATA / "scenes" / "apartment_0000" / "floorplan_0.png")
    bedroom = next(r for r in scene.rooms if r["type"] == "bedroom")
    here = np.array([*_centroid(bedroom["polygon"]), 0.0])
    seen = []
    enc = net.encode_plan
    net.encode_plan = lambda x: seen.append(x.clone()) or enc(x)
    rgb, depth = np.zeros((96, 96, 3), np.uint8), np.ones((96, 96), np.float32)
    rooms = TypedRooms.from_scene(scene, 0)
    for task in (Task("object", plan, category="bed", rooms=rooms), Task("object", plan, category="bed"),
                 Task("point", plan, goal_xy=here[:2], rooms=rooms)):
        pol.sample(pol.reset(task), rgb, depth, here, 2, torch.Generator().manual_seed(0))
    assert [tuple(x.shape) for x in seen] == [(1, 2, 16, 16)] * 3
    assert seen[0][0, 1, 8, 8] == 1.0                              # in a bedroom, looking for a bed
    assert not seen[1][0, 1].any() and not seen[2][0, 1].any()     # no rooms given; a point goal
    assert torch.equal(seen[0][0, 0], seen[1][0, 0])


def test_the_agent_gets_the_rooms_only_with_the_level_s_own_plan():
    from types import SimpleNamespace

    from floverse_lite.evaluation.perturb import agent_rooms
    from floverse_lite.evaluation.runner import EvalConfig

    maps = SimpleNamespace(rooms=TypedRooms.from_scene(load_scene(SCENE), 0))
    assert agent_rooms(maps, EvalConfig()) is maps.rooms
    for moved in (dict(plan_shift=0.5), dict(plan_rotate=0.1), dict(plan_scale=1.1)):
        assert agent_rooms(maps, EvalConfig(**moved)) is None      # the rooms would leave the plan's walls
