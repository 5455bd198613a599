"""Procedural apartments: determinism, plausibility, reachability, furniture rules, scene files."""
import json

import numpy as np
import pytest
from scipy import ndimage

from floverse_lite.errors import MeshError, SceneError
from floverse_lite.geometry.catalogue import CATALOGUE, FLOOR_COLOR, WALL_COLOR, category_color
from floverse_lite.geometry.furniture import _aabb
from floverse_lite.geometry.meshfile import load_mesh
from floverse_lite.geometry.sceneio import load_scene, save_scene
from floverse_lite.geometry.scenes import generate_apartment


def _summary(scene):
    return json.dumps({"rooms": scene.rooms, "doors": scene.doors, "walls": scene.walls,
                       "objects": [o.to_json() for o in scene.objects],
                       "verts": [float(p.vertices.sum()) for p in scene.parts]})


def test_same_seed_same_scene_and_different_seeds_differ():
    assert _summary(generate_apartment(7)) == _summary(generate_apartment(7))
    assert _summary(generate_apartment(7)) != _summary(generate_apartment(8))


def test_sizes_are_plausible(apartments):
    for s in apartments:
        assert 50 <= s.meta["area_m2"] <= 150
        for level in range(len(s.levels)):
            rooms = [r for r in s.rooms if r["level"] == level]
            assert 4 <= len(rooms) <= 9
            by_type = {}
            for r in rooms:
                by_type.setdefault(r["type"], []).append(r["area_m2"])
            assert {"living room", "kitchen", "bathroom"} <= set(by_type)
            assert max(by_type["living room"]) >= max(by_type["bathroom"])
        assert 0.10 <= s.meta["interior_wall"] <= 0.25 and 0.10 <= s.meta["exterior_wall"] <= 0.25
        for d in s.doors:
            assert 0.8 <= d["width"] <= 1.0 and d["lintel"] >= 2.0
        walls = [p for p in s.parts if p.kind == "wall"]
        heights = {round(float(np.ptp(p.vertices[:, 2])), 6) for p in walls}
        assert all(2.5 <= h <= 2.8 for h in heights)


def test_two_storeys_have_two_levels_one_slab_apart(apartments):
    s = apartments[-1]
    assert len(s.levels) == 2 and s.levels[1] - s.levels[0] > 2.5
    assert {r["level"] for r in s.rooms} == {0, 1}
    assert {o.level for o in s.objects} == {0, 1}


def _free_space(scene, level, res=0.025, radius=0.18):
    """Independent raster: free = inside rooms, minus walls and furniture in the 0.3-2.0 m band."""
    z0 = scene.levels[level]
    lo = np.min([p for r in scene.rooms for p in r["polygon"]], axis=0) - 0.5
    hi = np.max([p for r in scene.rooms for p in r["polygon"]], axis=0) + 0.5
    shape = tuple(np.ceil((hi - lo)[::-1] / res).astype(int) + 1)
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]]
    px, py = lo[0] + (xs + 0.5) * res, lo[1] + (ys + 0.5) * res   # row index grows with +y here
    inside = np.zeros(shape, bool)
    for r in scene.rooms:
        if r["level"] == level:
            (x0, y0), (x1, y1) = np.min(r["polygon"], 0), np.max(r["polygon"], 0)
            inside |= (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
    occ = ~inside
    boxes = [np.array(w["polygon"]) for w in scene.walls if w["level"] == level]
    for o in scene.objects_on_level(level):
        blo, bhi = _aabb(o)
        if bhi[2] > z0 + 0.3 and blo[2] < z0 + 2.0:
            boxes.append(np.array([blo[:2], bhi[:2]]))
    for b in boxes:
        (x0, y0), (x1, y1) = b.min(0), b.max(0)
        occ |= (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
    free = ndimage.distance_transform_edt(~occ) * res > radius
    return free, px, py


def test_every_room_reachable_from_every_other(apartments):
    for s in apartments:
        for level in range(len(s.levels)):
            free, px, py = _free_space(s, level)
            labels, _ = ndimage.label(free)
            main = None
            for r in s.rooms:
                if r["level"] != level:
                    continue
                (x0, y0), (x1, y1) = np.min(r["polygon"], 0), np.max(r["polygon"], 0)
                ids = labels[(px > x0) & (px < x1) & (py > y0) & (py < y1)]
                ids = ids[ids > 0]
                assert ids.size, f"{s.name}: room {r['id']} ({r['type']}) has no free space"
                biggest = np.bincount(ids).argmax()   # the room's own main free region
                main = biggest if main is None else main
                assert biggest == main, f"{s.name}: room {r['id']} ({r['type']}) is cut off"


def test_no_two_items_overlap(apartments):
    for s in apartments:
        boxes = [_aabb(o) for o in s.objects]
        for i, (alo, ahi) in enumerate(boxes):
            for blo, bhi in boxes[i + 1:]:
                inter = np.clip(np.minimum(ahi, bhi) - np.maximum(alo, blo), 0, None)
                assert inter.prod() < 1e-9, f"{s.name}: furniture overlaps"


def test_no_item_blocks_a_door(apartments):
    for s in apartments:
        for d in s.doors:
            cx, cy = d["center"]
            h, depth = d["width"] / 2, 0.6   # the opening and 0.6 m in front of it on both sides
            zone = (cx - h, cy - depth, cx + h, cy + depth) if d["axis"] == "x" else \
                (cx - depth, cy - h, cx + depth, cy + h)
            for o in s.objects_on_level(d["level"]):
                lo, hi = _aabb(o)
                assert not (lo[0] < zone[2] and hi[0] > zone[0] and lo[1] < zone[3] and hi[1] > zone[1]), \
                    f"{s.name}: {o.category} blocks door {d['id']}"


def test_categories_colours_and_heights(apartments):
    cats = {o.category for s in apartments for o in s.objects}
    assert cats <= set(CATALOGUE) and len(CATALOGUE) >= 30 and len(cats) >= 25
    heights = [o.size[2] for s in apartments for o in s.objects]
    assert min(heights) < 0.6 and max(heights) > 1.25
    tall = {o.category for s in apartments for o in s.objects if o.size[2] > 1.25}
    assert {"wardrobe", "refrigerator"} <= tall
    colours = {tuple(category_color(c)) for c in CATALOGUE}
    assert len(colours) == len(CATALOGUE)
    assert tuple(WALL_COLOR) not in colours and tuple(FLOOR_COLOR) not in colours
    rooms_of = {o.category: s.rooms[o.room]["type"] for s in apartments for o in s.objects}
    assert rooms_of.get("bed", "bedroom") == "bedroom" and rooms_of.get("toilet", "bathroom") == "bathroom"


def test_scene_folder_round_trip(tmp_path, apartments):
    s = apartments[0]
    save_scene(s, tmp_path / "apt")
    t = load_scene(tmp_path / "apt")
    assert [p.name for p in t.parts] == [p.name for p in s.parts]
    for a, b in zip(s.parts, t.parts):
        assert a.kind == b.kind and a.object_id == b.object_id
        np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-6)
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_array_equal(a.color, b.color)
    assert t.levels == s.levels and t.rooms == s.rooms and len(t.objects) == len(s.objects)
    np.testing.assert_allclose(t.objects[3].center, s.objects[3].center, atol=1e-4)


def test_bad_scene_folders_give_clear_errors(tmp_path, apartments):
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SceneError, match="no scene.json"):
        load_scene(tmp_path / "empty")
    save_scene(apartments[0], tmp_path / "apt")
    (tmp_path / "apt" / "scene.json").write_text("{ not json")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene(tmp_path / "apt")
    (tmp_path / "apt" / "scene.json").write_text('{"objects": [], "parts": []}')
    with pytest.raises(SceneError, match="'levels'"):
        load_scene(tmp_path / "apt")


def test_bad_mesh_files_give_clear_errors(tmp_path, apartments):
    save_scene(apartments[0], tmp_path / "apt")
    data = (tmp_path / "apt" / "mesh.glb").read_bytes()
    (tmp_path / "cut.glb").write_bytes(data[: len(data) // 3])
    (tmp_path / "text.glb").write_text("this is not a mesh")
    (tmp_path / "empty.obj").write_text("# an OBJ file with no faces\n")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    for name, pattern in [("cut.glb", "could not be read|no triangles"), ("text.glb", "could not be read"),
                          ("empty.obj", "no triangles|could not be read"), ("nan.obj", "NaN"),
                          ("missing.ply", "does not exist")]:
        with pytest.raises(MeshError, match=pattern):
            load_mesh(tmp_path / name)


def test_y_up_meshes_are_turned_z_up(tmp_path):
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 2 0\nf 1 2 3\n")  # 2 m "up" along +y
    z_up, y_up = load_mesh(tmp_path / "tri.obj"), load_mesh(tmp_path / "tri.obj", up="y")
    assert np.ptp(z_up.bounds()[:, 1]) == pytest.approx(2.0)
    assert np.ptp(y_up.bounds()[:, 2]) == pytest.approx(2.0) and np.ptp(y_up.bounds()[:, 1]) == pytest.approx(0)


def test_real_house_loads_with_its_objects(house_dir):
    s = load_mesh(house_dir / "small_house_visual.glb", objects=house_dir / "small_house_objects.json")
    assert len(s.parts) == 85 and s.n_faces == 145844
    np.testing.assert_allclose(s.bounds()[:, :2], [[-9.5, -5.7], [9.5, 5.7]], atol=0.01)
    assert len(s.objects) == 85 and {"Bed", "Refrigerator"} <= {o.category.split("_")[0] for o in s.objects} | {
        o.category for o in s.objects}
    assert s.mesh().faces.shape == (145844, 3)
