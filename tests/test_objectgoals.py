"""Object goals (§3.2, supp. C): the drop rules, viewpoints (distance, line of sight, yaw, cap, seed),
JSON output, and the generated and real scenes."""
import json

import numpy as np
import pytest
import trimesh

from floverse_lite.geometry.navmap import NavMapConfig, navigable_map
from floverse_lite.geometry.objectgoals import (
    REASONS,
    ObjectGoal,
    ObjectGoalConfig,
    category_head,
    find_viewpoints,
    object_goals,
)
from floverse_lite.geometry.sceneio import Part, Scene, SceneObject

GREY = np.array([150, 150, 150, 255], np.uint8)


def box_part(name, lo, hi, object_id=-1):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))
    return Part(name, "object" if object_id >= 0 else "wall", np.asarray(m.vertices),
                np.asarray(m.faces, np.int64), GREY, object_id)


def obj(i, category, lo, hi, level=0):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return SceneObject(i, category, (lo + hi) / 2, hi - lo, 0.0, 0, level)


@pytest.fixture(scope="module")
def scene():
    """A 6 x 6 m room: a table in the open, a crate walled in on all sides, a rug, a shelf against
    a wall, and a lamp annotated on level 1."""
    boxes = {
        "table": ((1.0, 1.0, 0.0), (2.0, 1.6, 0.75)),
        "crate": ((4.3, 4.3, 0.0), (4.7, 4.7, 0.5)),
        "rug": ((0.8, 3.5, 0.0), (2.4, 5.0, 0.01)),
        "shelf": ((3.0, 0.0, 0.0), (3.8, 0.35, 1.8)),
        "lamp": ((5.2, 1.0, 0.0), (5.5, 1.3, 1.5)),
    }
    objects = [obj(i, n, *b, level=1 if n == "lamp" else 0) for i, (n, b) in enumerate(boxes.items())]
    parts = [box_part("floor", (0, 0, -0.1), (6, 6, 0))]
    parts += [box_part(n, *b, object_id=i) for i, (n, b) in enumerate(boxes.items())]
    # a closed ring of walls 0.2 m outside the crate: reachable around, but never seen
    for k, (lo, hi) in enumerate([((3.9, 3.9), (5.1, 4.0)), ((3.9, 5.0), (5.1, 5.1)),
                                  ((3.9, 3.9), (4.0, 5.1)), ((5.0, 3.9), (5.1, 5.1))]):
        parts.append(box_part(f"ring{k}", (*lo, 0.0), (*hi, 2.5)))
    return Scene("goals_room", parts, levels=[0.0, 3.0], objects=objects)


@pytest.fixture(scope="module")
def nav(scene):
    return navigable_map(scene, config=NavMapConfig(resolution=0.02))


def test_drop_reasons(scene, nav):
    out = object_goals(scene, nav)
    assert [g.object.category for g in out.goals] == ["table", "shelf"]
    assert out.dropped["no viewpoint"] == [1]          # the walled-in crate
    assert out.dropped["structural"] == [2]            # a rug, with the kit's category list
    assert out.dropped["other level"] == [4]
    assert out.counts() == {"kept": 2, "structural": 1, "other level": 1, "centre navigable": 0, "no viewpoint": 1}
    paper = object_goals(scene, nav, ObjectGoalConfig.paper())  # the paper keeps rugs as a category...
    assert paper.dropped["centre navigable"] == [2]             # ...but this one lies in free space
    assert set(paper.counts()) == {"kept", *REASONS}


def test_viewpoints_are_navigable_close_visible_and_face_the_object(scene, nav):
    cfg = ObjectGoalConfig(max_viewpoints=10_000)
    table, shelf = scene.objects[0], scene.objects[3]
    for o in (table, shelf):
        vp = find_viewpoints(o, nav, cfg, np.random.default_rng(0))
        assert vp.shape[1] == 3 and len(vp) > 20
        assert nav.is_free(vp[:, :2]).all()
        lo, hi = o.center[:2] - o.size[:2] / 2, o.center[:2] + o.size[:2] / 2
        gap = np.hypot(*np.maximum(np.maximum(lo - vp[:, :2], vp[:, :2] - hi), 0).T)
        assert gap.max() <= 1.0 and gap.min() >= 0.18          # within d = 1 m, outside the agent radius
        d = o.center[:2] - vp[:, :2]
        assert np.allclose(vp[:, 2], np.arctan2(d[:, 1], d[:, 0]))
    # viewpoints all around the table cover every side
    vp = find_viewpoints(table, nav, cfg, np.random.default_rng(0))
    assert (vp[:, 0] < 1.0).any() and (vp[:, 0] > 2.0).any() and (vp[:, 1] < 1.0).any() and (vp[:, 1] > 1.6).any()


def test_line_of_sight_blocks_behind_an_obstacle(scene, nav):
    # a chair-sized block between the table and some positions hides the table from them
    blocker = box_part("blocker", (2.3, 1.15, 0.0), (2.5, 1.45, 1.0))
    s2 = Scene("blocked", scene.parts + [blocker], scene.levels, objects=scene.objects)
    nav2 = navigable_map(s2, config=NavMapConfig(resolution=0.02))
    cfg = ObjectGoalConfig(max_viewpoints=10_000)
    table = scene.objects[0]
    before = find_viewpoints(table, nav, cfg, np.random.default_rng(0))
    after = find_viewpoints(table, nav2, cfg, np.random.default_rng(0))
    behind = lambda vp: (vp[:, 0] > 2.7) & (np.abs(vp[:, 1] - 1.3) < 0.05)  # straight behind the block
    assert behind(before).any() and not behind(after).any()


def test_cap_and_seed(scene, nav):
    a = object_goals(scene, nav, seed=0)
    b = object_goals(scene, nav, seed=0)
    c = object_goals(scene, nav, seed=1)
    assert all(len(g.viewpoints) == 16 for g in a.goals)
    assert all(np.array_equal(x.viewpoints, y.viewpoints) for x, y in zip(a.goals, b.goals))
    assert not np.array_equal(a.goals[0].viewpoints, c.goals[0].viewpoints)


def test_json_output_round_trips(scene, nav):
    out = object_goals(scene, nav)
    doc = json.loads(json.dumps(out.to_json()))
    assert [d["id"] for d in doc] == [0, 3]
    assert set(doc[0]) == {"id", "category", "room", "center", "size", "yaw", "level", "viewpoints"}
    back = ObjectGoal.from_json(doc[0])
    assert back.object.category == "table" and np.allclose(back.viewpoints, out.goals[0].viewpoints, atol=1e-4)


def test_category_head():
    assert [category_head(c) for c in ("HouseWallB", "RoomWindow", "FoldingDoor", "FloorB", "Carpet",
                                       "kitchen_cabinet", "floor-standing_lamp", "TV", "DeskPortraitD")] == \
        ["wall", "window", "door", "floor", "carpet", "cabinet", "lamp", "tv", "portrait"]


def test_generated_apartment_goals(apartments):
    scene = apartments[0]
    nav = navigable_map(scene, config=NavMapConfig(resolution=0.02))
    out = object_goals(scene, nav)
    counts = out.counts()
    assert sum(counts.values()) == len(scene.objects)
    assert counts["kept"] >= 0.7 * len(scene.objects)
    for g in out.goals:
        assert nav.is_free(g.viewpoints[:, :2]).all() and not nav.is_free(g.object.center[:2])


def test_real_house_goals(house_dir):
    from floverse_lite.geometry.meshfile import load_mesh

    house = load_mesh(house_dir / "small_house_visual.glb", objects=house_dir / "small_house_objects.json")
    nav = navigable_map(house, config=NavMapConfig(resolution=0.02))
    out = object_goals(house, nav)
    counts = out.counts()
    structural = {house.objects[i].category for i in out.dropped["structural"]}
    assert structural == {"Carpet", "Door", "FloorB", "FoldingDoor", "HouseWallB", "RoomWall", "RoomWindow"}
    assert counts["structural"] == 19 and 30 <= counts["kept"] <= 50
    kept = {g.object.category for g in out.goals}
    assert {"Bed", "Refrigerator", "Wardrobe", "KitchenTable", "ChairA"} <= kept
    assert all(nav.is_free(g.viewpoints[:, :2]).all() for g in out.goals)
