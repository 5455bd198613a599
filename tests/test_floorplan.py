"""Algorithm A1 (floverse_lite.geometry.floorplan): levels, slicing, contours, plan frame, accuracy, bad input."""
import numpy as np
import pytest
import trimesh

from floverse_lite.errors import FloorPlanError, MeshError
from floverse_lite.geometry.floorplan import (
    FloorPlan,
    FloorPlanConfig,
    cut_segments,
    estimate_levels,
    floor_plan,
    floor_plan_stages,
    floor_plans,
    trace_contours,
)
from floverse_lite.geometry.plan_accuracy import doors_open, plan_accuracy



def box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    return m


def storey(z0, height=2.6, slab=0.2, ceiling=True):
    """A 6 x 4 m room on a slab whose top is at z0, split by an inner wall at x = 3 with a 0.9 m door
    (y 1.5..2.4, lintel from z0 + 2.05), walls 0.15 m thick, and a ceiling slab on top."""
    t = 0.15
    parts = [box([0, 0, z0 - slab], [6, 4, z0]),
             box([0, 0, z0], [6, t, z0 + height]), box([0, 4 - t, z0], [6, 4, z0 + height]),
             box([0, 0, z0], [t, 4, z0 + height]), box([6 - t, 0, z0], [6, 4, z0 + height]),
             box([3, t, z0], [3 + t, 1.5, z0 + height]), box([3, 2.4, z0], [3 + t, 4 - t, z0 + height]),
             box([3, 1.5, z0 + 2.05], [3 + t, 2.4, z0 + height])]
    if ceiling:
        parts.append(box([0, 0, z0 + height], [6, 4, z0 + height + slab]))
    return parts


DOOR = {"center": [3.075, 1.95], "width": 0.9, "axis": "y", "thickness": 0.15}


@pytest.fixture(scope="module")
def room():
    return trimesh.util.concatenate(storey(0.0))


@pytest.fixture(scope="module")
def room_plan(room):
    return floor_plan(room)


# ----------------------------------------------------------------------------- levels


def test_two_storey_levels_ignore_ceilings_and_windings():
    mesh = trimesh.util.concatenate(storey(0.0) + storey(3.0))  # ceilings at 2.6-2.8 m and 5.6-5.8 m
    levels = estimate_levels(mesh)
    assert [round(lv.height, 3) for lv in levels] == [0.0, 3.0]
    assert [lv.index for lv in levels] == [0, 1]
    assert all(lv.support > 20 for lv in levels)  # most of the 24 m^2 is free above
    # real meshes have inconsistent windings: flip a random half of the faces
    faces = mesh.faces.copy()
    flip = np.random.default_rng(0).random(len(faces)) < 0.5
    faces[flip] = faces[flip][:, ::-1]
    assert [round(lv.height, 3) for lv in estimate_levels((mesh.vertices, faces))] == [0.0, 3.0]


def test_single_sided_ceiling_plane_is_not_a_floor():
    ceiling = trimesh.Trimesh([[0, 0, 2.6], [6, 0, 2.6], [6, 4, 2.6], [0, 4, 2.6]], [[0, 1, 2], [0, 2, 3]])
    mesh = trimesh.util.concatenate(storey(0.0, ceiling=False) + [ceiling])
    assert [round(lv.height, 3) for lv in estimate_levels(mesh)] == [0.0]


def test_floor_plans_one_per_level_and_missing_level_is_named():
    mesh = trimesh.util.concatenate(storey(0.0) + storey(3.0))
    plans = floor_plans(mesh)
    assert [p.level for p in plans] == [0, 1]
    assert plans[1].level_height == pytest.approx(3.0)
    with pytest.raises(FloorPlanError, match=r"no level 2.*levels are 0 \(z = 0.00 m\), 1 \(z = 3.00 m\)"):
        floor_plan(mesh, level=2)


# ----------------------------------------------------------------------------- slicing and contours


def test_cut_segments_of_a_box_and_contour_tracing():
    seg = cut_segments(box([0, 0, 0], [2, 1, 1]), 0.5)             # 2 triangles per side face
    assert seg.shape == (8, 2, 2)
    assert np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum() == pytest.approx(6.0)
    rng = np.random.default_rng(0)
    seg = seg[rng.permutation(len(seg))]
    seg[::2] = seg[::2, ::-1]                                        # order and direction must not matter
    contours = trace_contours(seg)
    assert len(contours) == 1 and len(contours[0]) == 9              # one closed loop of 8 segments
    assert np.allclose(contours[0][0], contours[0][-1])


def test_open_chain_is_traced_from_an_end():
    pts = np.array([[0, 0], [1, 0], [1, 1], [2, 1]], float)
    seg = np.stack([pts[:-1], pts[1:]], 1)[[2, 0, 1]]
    (c,) = trace_contours(seg)
    assert len(c) == 4 and {tuple(c[0]), tuple(c[-1])} == {(0.0, 0.0), (2.0, 1.0)}


# ----------------------------------------------------------------------------- the plan and its frame


def test_pixel_world_exact_inverse(room_plan):
    p = room_plan
    rng = np.random.default_rng(1)
    xy = rng.uniform([-0.5, -0.5], [6.5, 4.5], (1000, 2))
    assert np.allclose(p.pixel_to_world(p.world_to_pixel(xy)), xy, atol=1e-12, rtol=0)
    rc = rng.uniform(0, p.image.shape, (1000, 2))
    assert np.allclose(p.world_to_pixel(p.pixel_to_world(rc)), rc, atol=1e-9, rtol=0)
    # origin is the outer corner of pixel (0, 0); rows run along -y
    assert np.allclose(p.pixel_to_world([0, 0]), p.origin)
    assert np.allclose(p.pixel_to_world([1, 1]) - p.pixel_to_world([0, 0]), [p.resolution, -p.resolution])


def test_frame_covers_the_room_with_pad(room_plan):
    x0, x1, y0, y1 = room_plan.frame.extent
    pad = FloorPlanConfig().pad
    assert x0 == pytest.approx(-pad) and y1 == pytest.approx(4 + pad)
    assert 6 + pad <= x1 < 6 + pad + room_plan.resolution + 1e-9
    assert room_plan.image.dtype == np.uint8 and set(np.unique(room_plan.image)) == {0, 255}


def test_walls_land_where_the_mesh_walls_are(room_plan):
    p = room_plan
    wall = lambda x, y: p.image[tuple(p.frame.world_to_index([x, y]))] == 0  # noqa: E731
    assert wall(0.075, 2.0) and wall(5.925, 1.0) and wall(3.075, 3.0) and wall(2.0, 3.925)
    assert not wall(1.5, 2.0) and not wall(4.5, 2.0) and not wall(0.3, 2.0)   # rooms are free
    assert not wall(3.075, 1.95)                                                # the door opening


def test_door_stays_open_with_defaults_but_not_with_the_paper_preset(room, room_plan):
    assert doors_open(room_plan, [DOOR]) == 1.0
    paper = floor_plan(room, config=FloorPlanConfig.paper(0.01))   # 15 x 6 px = 0.9 m growth per side
    assert doors_open(paper, [DOOR]) == 0.0


def test_save_load_identical(room_plan, tmp_path):
    path = room_plan.save(tmp_path / "plan.png")
    back = FloorPlan.load(path)
    assert np.array_equal(back.image, room_plan.image) and back.image.dtype == np.uint8
    assert back.frame == room_plan.frame
    assert (back.level, back.level_height, back.cut_height) == (0, room_plan.level_height, 1.25)
    import json

    meta = json.loads((tmp_path / "plan.json").read_text())
    assert {"resolution", "origin", "level_height"} <= set(meta)


def test_stages_are_all_there(room):
    st = floor_plan_stages(room)
    assert list(st.images) == ["raw", "denoised", "dilated", "closed", "cleaned", "filled", "final"]
    assert st.segments.ndim == 3 and st.segments.shape[1:] == (2, 2) and len(st.contours) > 0
    assert np.array_equal(st.images["final"], st.floor_plan.image)
    assert (st.images["dilated"] == 0).sum() > (st.images["closed"] == 0).sum()
    edges, areas = st.histogram
    assert len(edges) == len(areas) + 1 and areas.sum() > 0
    assert any(c.floor_like for c in st.clusters) and not all(c.floor_like for c in st.clusters)


def test_paper_preset_pixel_numbers():
    for res in (0.01, 0.025, 0.05):
        px = FloorPlanConfig.paper(res).pixels()
        assert (px["kernel"], px["dilate"], px["erode"], px["min_wall"], px["max_hole"]) == (13, 15, 5, 100, 400)
    kit = FloorPlanConfig().pixels()
    assert kit["dilate"] == kit["erode"] and kit["line_width"] >= kit["median"] - 1


# ----------------------------------------------------------------------------- generated apartments


@pytest.mark.parametrize("seed", [0, 7])
def test_accuracy_on_generated_apartments(seed):
    from floverse_lite.geometry.scenes import generate_apartment

    scene = generate_apartment(seed)
    plan = floor_plan(scene)
    acc = plan_accuracy(plan, scene)
    assert acc["wall_recall"] >= 0.95 and acc["wall_precision"] >= 0.95
    assert acc["doors_open"] == 1.0 and acc["n_doors"] >= 1
    assert acc["floor_height_error"] < 0.01 and acc["wall_growth"] < 0.1
    # the paper preset at the same pixel size closes the doors and thickens the walls
    paper = plan_accuracy(floor_plan(scene, config=FloorPlanConfig.paper(plan.resolution)), scene)
    assert paper["doors_open"] < 0.5 and paper["wall_growth"] > 0.5


def test_two_storey_apartment_gives_two_plans():
    from floverse_lite.geometry.scenes import ApartmentConfig, generate_apartment

    scene = generate_apartment(3, ApartmentConfig(storeys=2))
    plans = floor_plans(scene)
    assert len(plans) == len(scene.levels) == 2
    for p, h in zip(plans, scene.levels):
        assert p.level_height == pytest.approx(h, abs=0.01)
        acc = plan_accuracy(p, scene)
        assert acc["wall_recall"] >= 0.95 and acc["wall_precision"] >= 0.95 and acc["doors_open"] >= 0.95


# ----------------------------------------------------------------------------- the real house


def test_real_house_plan(house_dir):
    from floverse_lite.geometry.meshfile import load_mesh

    house = load_mesh(house_dir / "small_house_visual.glb")
    st = floor_plan_stages(house)
    assert len(st.levels) == 1 and abs(st.level.height) < 0.02   # no ceiling; one floor at z = 0
    cut = np.linalg.norm(st.segments[:, 1] - st.segments[:, 0], axis=1).sum()
    assert 170 < cut < 210                                          # about 188 m of wall at 1.25 m
    wall_m2 = st.floor_plan.walls.sum() * st.floor_plan.resolution ** 2
    assert 10 < wall_m2 < 35
    x0, x1, y0, y1 = st.floor_plan.frame.extent
    assert x0 < -9.5 < 9.5 < x1 and y0 < -5.7 < 5.7 < y1


# ----------------------------------------------------------------------------- bad input


def test_no_horizontal_faces():
    wall = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 0, 2], [0, 0, 2]], [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(FloorPlanError, match="no horizontal faces"):
        estimate_levels(wall)


def test_no_walls_at_the_cut_height():
    slab = box([0, 0, -0.2], [5, 5, 0])
    with pytest.raises(FloorPlanError, match="no walls cross"):
        floor_plan(slab)
    low = trimesh.util.concatenate([slab, box([0, 0, 0], [5, 0.2, 1.0])])  # a 1 m parapet only
    with pytest.raises(FloorPlanError, match="no walls cross"):
        floor_plan(low)


def test_nan_vertices(room):
    v = room.vertices.copy()
    v[3] = np.nan
    with pytest.raises(MeshError, match="NaN"):
        floor_plan((v, room.faces))


def test_empty_mesh():
    with pytest.raises(MeshError, match="empty"):
        estimate_levels((np.zeros((0, 3)), np.zeros((0, 3), int)))
    from floverse_lite.geometry.sceneio import Scene

    with pytest.raises(MeshError, match="no parts"):
        floor_plan(Scene("nothing", []))


def test_level_index_that_does_not_exist(room):
    with pytest.raises(FloorPlanError, match=r"no level 1; its levels are 0 \(z = 0.00 m\)"):
        floor_plan(room, level=1)
    with pytest.raises(FloorPlanError, match="no level -1"):
        floor_plan(room, level=-1)


def test_mesh_in_centimetres_is_refused_with_a_hint(room):
    with pytest.raises(FloorPlanError, match="is the mesh in metres"):
        floor_plan((room.vertices * 100, room.faces))


def test_not_a_mesh():
    with pytest.raises(MeshError, match="expected a Scene"):
        estimate_levels("room.obj")
