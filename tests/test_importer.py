"""Bring your own building: `import` (floverse_lite.geometry.importer), its simplified drawn copy, and the
docs/reference.md's path ("Your own building") from one large mesh file through import, floorplan and collect."""
import json

import numpy as np
import pytest
import trimesh

from floverse_lite.cli import main
from floverse_lite.errors import FloorPlanError
from floverse_lite.geometry.importer import import_building, object_level
from floverse_lite.geometry.sceneio import SceneObject, load_scene


def bare_glb(scene, path):
    """Write a scene's parts as a plain GLB (no scene.json): what a user brings."""
    ts = trimesh.Scene()
    for p in scene.parts:
        ts.add_geometry(trimesh.Trimesh(p.vertices, p.faces, process=False), node_name=p.name, geom_name=p.name)
    path.write_bytes(ts.export(file_type="glb"))
    return path


def test_import_the_real_house(house_dir, tmp_path, capsys):
    out = tmp_path / "scenes" / "small_house"
    assert main(["import", str(house_dir / "small_house_collision.glb"), "--objects",
                 str(house_dir / "small_house_objects.json"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 level(s) found" in text and "level 0: floor z = -0.02 m" in text   # the collision mesh's slab top
    assert "dropped" in text and "(structural)" in text and "RoomWall" in text
    scene = load_scene(out)
    assert scene.name == "small_house" and len(scene.levels) == 1 and abs(scene.levels[0]) < 0.03
    assert len(scene.objects) == 85 and not scene.render_parts
    doc = json.loads((out / "scene.json").read_text())
    assert doc["meta"]["imported"] and doc["meta"]["faces"] == 4131
    # the floorplan command takes the folder like a generated scene
    assert main(["floorplan", str(out), "--out", str(tmp_path / "fp")]) == 0
    kept = json.loads((tmp_path / "fp" / "objects_0.json").read_text())["counts"]["kept"]
    m = [ln for ln in text.splitlines() if ln.startswith("level 0")][0]
    assert f"{kept} object goal(s) kept" in m


def test_import_a_two_storey_building(apartments, tmp_path):
    two = apartments[8]
    assert len(two.levels) == 2
    objects = [{"category": o.category, "center": o.center.tolist(), "size": o.size.tolist(), "yaw": o.yaw}
               for o in two.objects]
    rep = import_building(bare_glb(two, tmp_path / "two.glb"), tmp_path / "two", objects=objects, name="two")
    assert [round(lv.height, 2) for lv in rep.levels] == [round(h, 2) for h in two.levels]
    assert all(lv.navigable_area > 20 and lv.n_kept > 3 for lv in rep.levels)
    scene = load_scene(tmp_path / "two")
    assert [o.level for o in scene.objects] == [o.level for o in two.objects]   # each on its own floor
    assert all("other level" not in lv.dropped or not lv.dropped["other level"] for lv in rep.levels)


def test_object_level():
    box = SceneObject(0, "bed", np.array([0.0, 0.0, 3.3]), np.array([2.0, 1.5, 0.6]))
    assert object_level(box, [0.0, 2.9]) == 1 and object_level(box, [0.0, 3.4]) == 1   # its bottom: 3.0 m
    assert object_level(box, [0.0, 3.6]) == 0 and object_level(box, [1.0]) == 0


def test_import_bad_input(tmp_path, house_dir, capsys):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "thesis.tex").write_text("keep me")
    with pytest.raises(ValueError, match="not a scene folder"):
        import_building(house_dir / "small_house_collision.glb", tmp_path / "busy")
    assert (tmp_path / "busy" / "thesis.tex").read_text() == "keep me"
    with pytest.raises(ValueError, match="simplify"):
        import_building(house_dir / "small_house_collision.glb", tmp_path / "x", simplify=0)
    wall = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 0, 2], [0, 0, 2]], [[0, 1, 2], [0, 2, 3]])
    wall.export(tmp_path / "wall.ply")
    with pytest.raises(FloorPlanError, match="no floor found"):   # auto reads the lone wall as a Y-up floor
        import_building(tmp_path / "wall.ply", tmp_path / "w")
    with pytest.raises(FloorPlanError, match="no horizontal faces"):
        import_building(tmp_path / "wall.ply", tmp_path / "w", up="z")
    assert not (tmp_path / "w").exists()
    assert main(["import", str(tmp_path / "nothing.glb"), "--out", str(tmp_path / "n")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_simplified_copy_is_drawn_and_the_full_mesh_kept_for_maps(house_dir, tmp_path):
    from floverse_lite.geometry.floorplan import floor_plan
    from floverse_lite.sim.simulator import SimConfig, Simulator

    rep = import_building(house_dir / "small_house_visual.glb", tmp_path / "h",
                          objects=house_dir / "small_house_objects.json", simplify=30_000)
    assert rep.render_faces is not None and rep.render_faces < 0.5 * rep.scene.n_faces
    assert (tmp_path / "h" / "render_mesh.glb").is_file()
    scene = load_scene(tmp_path / "h")
    assert scene.n_faces == 145_844                                       # maps: the full mesh
    assert sum(len(p.faces) for p in scene.render_parts) == rep.render_faces
    assert [p.name for p in scene.render_parts] == [p.name for p in scene.parts]
    assert [p.object_id for p in scene.render_parts] == [p.object_id for p in scene.parts]
    assert floor_plan(scene).image.shape == floor_plan(rep.scene).image.shape
    full = load_scene(tmp_path / "h")
    full.render_parts = []
    cfg = SimConfig(width=48, height=48)
    same = []
    with Simulator(scene, cfg) as a, Simulator(full, cfg) as b:
        for pose in [(0.0, 0.0, 0.0), (0.0, 0.0, np.pi), (-5.0, 1.0, 1.0), (4.0, -2.0, 2.5)]:
            da, db = a.render(*pose).depth, b.render(*pose).depth
            same.append(np.array_equal(da, db))
            assert (np.abs(da - db) < 0.1).mean() > 0.95                # the same rooms
            assert a.collides(-9.3, 0.0) and not a.collides(*pose[:2])    # collisions: the full mesh
    assert not all(same)                                                  # ... drawn from another surface


def test_one_large_mesh_file_through_import_floorplan_and_collect(house_dir, tmp_path, capsys):
    """The commands of docs/reference.md ("Your own building") on one large mesh: both copies of the visual mesh
    as one mesh."""
    from floverse_lite.data.collect import load_episode_npz
    from floverse_lite.geometry.meshfile import load_mesh

    house = load_mesh(house_dir / "small_house_visual.glb")
    v, f = house.arrays()
    big = trimesh.Trimesh(np.concatenate([v, v]), np.concatenate([f, f + len(v)]), process=False)
    assert len(big.vertices) == 258_752
    glb = tmp_path / "big_house.glb"
    big.export(glb)
    scene_dir = tmp_path / "my_scenes" / "big_house"
    assert main(["import", str(glb), "--objects", str(house_dir / "small_house_objects.json"),
                 "--out", str(scene_dir)]) == 0
    assert "largest part 258,752" in capsys.readouterr().out
    assert main(["floorplan", str(scene_dir), "--out", str(tmp_path / "fp")]) == 0
    assert (tmp_path / "fp" / "overview_0.png").is_file()
    assert main(["collect", "--scenes", str(tmp_path / "my_scenes"), "--episodes-per-scene", "3",
                 "--resolution", "32", "--out", str(tmp_path / "ds")]) == 0
    assert "1 scenes, 3 episodes (point 1, object 1, image 1)" in capsys.readouterr().out
    rep = json.loads((tmp_path / "ds" / "scenes" / "big_house" / "report.json").read_text())
    assert rep["summary"]["episodes"] == 3 and not rep["failures"]
    for eid in rep["made"]:
        z = load_episode_npz(tmp_path / "ds" / "scenes" / "big_house" / "episodes" / f"{eid}.npz")
        assert z["rgb"].shape[1:] == (32, 32, 3) and z["depth"].min() > 0
