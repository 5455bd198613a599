"""Varied appearance: geometry identical to flat, deterministic, stored in scene folders, rendered."""
import json

import numpy as np
import pytest

from floverse_lite.errors import SceneError
from floverse_lite.geometry import textures
from floverse_lite.geometry.appearance import HUE_BAND
from floverse_lite.geometry.catalogue import category_color
from floverse_lite.geometry.sceneio import Part, Scene, load_scene, save_scene
from floverse_lite.geometry.scenes import ApartmentConfig, generate_apartment
from floverse_lite.sim.simulator import Simulator

VARIED = ApartmentConfig(appearance="varied")
SEEDS = (0, 3, 11)


@pytest.fixture(scope="module")
def pairs():
    """(flat, varied) apartments of a few seeds, one of them two-storey."""
    out = [(generate_apartment(s), generate_apartment(s, VARIED)) for s in SEEDS]
    two = ApartmentConfig(storeys=2)
    out.append((generate_apartment(5, two), generate_apartment(5, ApartmentConfig(storeys=2, appearance="varied"))))
    return out


def _looks(scene):
    return ([(p.color.tobytes(), None if p.texture is None else p.texture.tobytes(), p.texture_scale)
             for p in scene.parts], scene.meta.get("lighting"))


def test_flat_is_the_default_and_leaves_no_trace():
    a, b = generate_apartment(4), generate_apartment(4, ApartmentConfig(appearance="flat"))
    assert _looks(a) == _looks(b)
    assert all(p.texture is None for p in a.parts)
    assert "appearance" not in a.meta["config"] and "lighting" not in a.meta and "appearance" not in a.meta
    with pytest.raises(ValueError, match="appearance"):
        generate_apartment(4, ApartmentConfig(appearance="shiny"))


def test_varied_changes_appearance_only(pairs):
    for flat, varied in pairs:
        assert [(p.name, p.kind, p.object_id) for p in flat.parts] == \
               [(p.name, p.kind, p.object_id) for p in varied.parts]
        for a, b in zip(flat.parts, varied.parts):
            assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
        assert [o.to_json() for o in flat.objects] == [o.to_json() for o in varied.objects]
        assert (flat.levels, flat.rooms, flat.doors, flat.walls) == \
               (varied.levels, varied.rooms, varied.doors, varied.walls)
        rest = {k: v for k, v in varied.meta.items() if k not in ("appearance", "lighting")}
        rest["config"] = {k: v for k, v in rest["config"].items() if k != "appearance"}
        assert rest == flat.meta and varied.meta["appearance"] == "varied"
        textured = [p for p in varied.parts if p.texture is not None]
        assert len(textured) == len(varied.parts)        # every wall, slab and object of an apartment
        assert {p.kind for p in textured} >= {"wall", "floor", "ceiling", "object"}


def test_same_seed_same_appearance_other_seed_other_appearance(pairs):
    flat, varied = pairs[0]
    again = generate_apartment(SEEDS[0], VARIED)
    assert _looks(again) == _looks(varied)
    assert _looks(generate_apartment(SEEDS[0] + 1, VARIED))[1] != _looks(varied)[1]   # other light


def test_instances_vary_within_their_category_band(pairs):
    import colorsys

    for _, varied in pairs:
        by_cat = {}
        for p in varied.parts:
            if p.kind == "object":
                cat = varied.objects[p.object_id].category
                by_cat.setdefault(cat, []).append(p.color)
                h0 = colorsys.rgb_to_hsv(*(category_color(cat)[:3] / 255))[0]
                h = colorsys.rgb_to_hsv(*(p.color[:3] / 255))[0]
                assert min(abs(h - h0), 1 - abs(h - h0)) <= HUE_BAND + 0.01
        several = [c for c in by_cat.values() if len(c) > 1]
        assert several
        for colours in several:   # no two instances of a category share a colour
            assert len({c.tobytes() for c in colours}) == len(colours)


def test_textures_tile_seamlessly():
    rng = np.random.default_rng(0)
    for m in ("wood", "fabric", "plaster", "smooth", "leaves"):
        t = textures.make(m, rng).astype(float)[..., 0]
        inner = np.abs(np.diff(t, axis=0)).mean() + np.abs(np.diff(t, axis=1)).mean()
        wrap = np.abs(t[0] - t[-1]).mean() + np.abs(t[:, 0] - t[:, -1]).mean()
        assert wrap <= 2.5 * inner + 1.0, m
        assert t.min() >= 0.45 * 255 and t.std() > 1.0, m   # a visible pattern that keeps the colour
    with pytest.raises(ValueError, match="material"):
        textures.make("marble", rng)


def test_textures_survive_the_scene_folder(tmp_path, pairs):
    flat, varied = pairs[1]
    folder = save_scene(varied, tmp_path / "v")
    back = load_scene(folder)
    assert _looks(back) == _looks(varied)
    doc = json.loads((folder / "scene.json").read_text())
    assert 0 < len(doc["textures"]) < 3 * len(textures.MATERIALS)   # each image stored once
    assert "textures" not in json.loads((save_scene(flat, tmp_path / "f") / "scene.json").read_text())
    pose = _room_pose(varied, 0)
    with Simulator(varied) as a, Simulator(back) as b:
        oa, ob = a.render(*pose), b.render(*pose)
        for k in ("rgb", "depth", "seg"):
            assert np.array_equal(getattr(oa, k), getattr(ob, k))


def test_a_broken_texture_is_named(tmp_path, pairs):
    folder = save_scene(pairs[1][1], tmp_path / "v")
    doc = json.loads((folder / "scene.json").read_text())
    doc["textures"][0] = "bm90IGEgcG5n"                       # base64 of "not a png"
    (folder / "scene.json").write_text(json.dumps(doc))
    with pytest.raises(SceneError, match="texture 0 is not a readable PNG"):
        load_scene(folder)
    doc["parts"][0]["texture"] = 99
    (folder / "scene.json").write_text(json.dumps(doc))
    with pytest.raises(SceneError, match="names texture 99"):
        load_scene(folder)


def test_rendering_varied_changes_rgb_only(pairs):
    for flat, varied in pairs[:2]:
        with Simulator(flat) as a, Simulator(varied) as b:
            for room in range(3):
                pose = _room_pose(flat, room)
                oa, ob = a.render(*pose), b.render(*pose)
                assert np.array_equal(oa.depth, ob.depth) and np.array_equal(oa.seg, ob.seg)
                assert np.abs(oa.rgb.astype(int) - ob.rgb.astype(int)).mean() > 5


def test_two_instances_of_a_category_look_different_in_one_frame():
    varied = generate_apartment(0, VARIED)
    flat = generate_apartment(0)
    found = _frame_with_two(varied)
    assert found is not None
    pose, (i, j) = found
    with Simulator(varied) as sv, Simulator(flat) as sf:
        ov, of = sv.render(*pose), sf.render(*pose)
    mean = {k: [o.rgb[o.seg == n].mean(0) for n in (i, j)] for k, o in (("varied", ov), ("flat", of))}
    gap = {k: float(np.abs(a - b).max()) for k, (a, b) in mean.items()}
    assert gap["varied"] > 15 and gap["varied"] > 2 * gap["flat"], gap   # flat: the same colour


def test_a_textured_part_is_drawn_with_its_texture():
    checker = np.zeros((8, 8, 3), np.uint8)
    checker[:4, :4] = checker[4:, 4:] = 255
    quad = Part("sheet", "wall", np.array([[2.0, 1, 0], [2, -1, 0], [2, -1, 2], [2, 1, 2]]),
                np.array([[0, 1, 2], [0, 2, 3]]), np.array([200, 100, 50, 255], np.uint8), object_id=0,
                texture=checker, texture_scale=0.5)
    plain = Part("sheet", "wall", quad.vertices, quad.faces, quad.color, object_id=0)
    light = {"direction": [-1.0, 0.0, 0.0], "ambient": 0.5, "diffuse": 0.5, "color": [1.0, 1.0, 1.0]}
    with Simulator(Scene("t", [quad], levels=[0.0], meta={"lighting": light})) as st, \
            Simulator(Scene("p", [plain], levels=[0.0], meta={"lighting": light})) as sp:
        t, p = st.render(0.0, 0.0, 0.0), sp.render(0.0, 0.0, 0.0)
    assert np.array_equal(t.depth, p.depth) and np.array_equal(t.seg, p.seg)
    seen = t.rgb[t.seg == 0]
    assert len(np.unique(p.rgb[p.seg == 0], axis=0)) == 1                   # untextured: one colour
    dark, bright = seen.sum(1) < 30, (np.abs(seen.astype(int) - [200, 100, 50]) <= 2).all(1)
    assert dark.mean() > 0.3 and bright.mean() > 0.3 and (dark | bright).mean() > 0.95


def test_scene_lighting_is_used_and_checked():
    quad = Part("sheet", "wall", np.array([[2.0, 1, 0], [2, -1, 0], [2, -1, 2], [2, 1, 2]]),
                np.array([[0, 1, 2], [0, 2, 3]]), np.array([200, 200, 200, 255], np.uint8))
    dim = {"direction": [-1.0, 0.0, 0.0], "ambient": 0.3, "diffuse": 0.0}
    with Simulator(Scene("d", [quad], levels=[0.0], meta={"lighting": dim})) as sim:
        assert abs(int(sim.render(0.0, 0.0, 0.0).rgb[48, 48, 0]) - 60) <= 1       # 200 x 0.3
    with pytest.raises(SceneError, match="lighting"):
        Simulator(Scene("b", [quad], levels=[0.0], meta={"lighting": {"ambient": 0.5}}))
    quad.texture = np.full((8, 8), 200, np.uint8)                              # grey, but not RGB
    with pytest.raises(SceneError, match=r"shape \(8, 8\)"):
        Simulator(Scene("g", [quad], levels=[0.0]))


def _room_pose(scene, room):
    """A pose at the room's centre looking along +x rotated by the room index (world, m, rad)."""
    c = np.array(scene.rooms[room]["polygon"]).mean(0)
    return float(c[0]), float(c[1]), 0.7 + room


def _frame_with_two(scene):
    """A free pose seeing two instances of one category (>= 40 pixels each), and their ids; or None."""
    groups = {}
    for o in scene.objects:
        groups.setdefault((o.category, o.room), []).append(o.id)
    with Simulator(scene) as sim:
        for (_, room), ids in groups.items():
            if len(ids) < 2:
                continue
            c = np.array(scene.rooms[room]["polygon"]).mean(0)
            mid = np.mean([scene.objects[i].center[:2] for i in ids], 0)
            for back in (0.0, 0.3, 0.6):
                p = c + back * (c - mid)
                if sim.collides(*p):
                    continue
                yaw = float(np.arctan2(mid[1] - p[1], mid[0] - p[0]))
                seg = sim.render(p[0], p[1], yaw).seg
                seen = [i for i in ids if (seg == i).sum() >= 40]
                if len(seen) >= 2:
                    return (float(p[0]), float(p[1]), yaw), tuple(seen[:2])
    return None


def test_scenes_command_writes_varied_scenes(tmp_path):
    from floverse_lite.cli import main

    assert main(["scenes", "--n", "1", "--seed", "2", "--out", str(tmp_path), "--appearance", "varied"]) == 0
    back = load_scene(tmp_path / "apartment_0002")
    assert back.meta["appearance"] == "varied" and back.meta["config"]["appearance"] == "varied"
    assert _looks(back) == _looks(generate_apartment(2, VARIED))
