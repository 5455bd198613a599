"""The pybullet simulator (paper §3.3, §4): camera geometry, colours, ids, collisions, determinism."""
import math

import numpy as np
import pytest
import trimesh

from floverse_lite.errors import SceneError
from floverse_lite.geometry.meshfile import load_mesh
from floverse_lite.geometry.sceneio import Part, Scene
from floverse_lite.sim.simulator import SimConfig, Simulator

GREY, RED, GREEN = (200, 200, 200, 255), (220, 40, 40, 255), (40, 200, 60, 255)


def box(name, lo, hi, color=GREY, object_id=-1, kind="wall") -> Part:
    m = trimesh.creation.box(bounds=[lo, hi])
    return Part(name, kind, np.asarray(m.vertices, float), np.asarray(m.faces, np.int64),
                np.array(color, np.uint8), object_id)


def floor(z=0.0) -> Part:
    return box("floor", (-6, -6, z - 0.1), (6, 6, z), kind="floor")


def scene(*parts, levels=(0.0,)) -> Scene:
    return Scene("test", [floor(), *parts], levels=list(levels))


def shade(color, normal, cfg=SimConfig()):
    """The colour TinyRenderer gives a flat face: albedo * (ambient + diffuse * max(0, n.l))."""
    light = np.asarray(cfg.light_direction, float)
    k = cfg.ambient + cfg.diffuse * max(0.0, float(np.dot(normal, light / np.linalg.norm(light))))
    return np.asarray(color[:3], float) * k


def test_depth_colour_and_id_of_a_wall_straight_ahead():
    wall = box("wall", (2.5, -3, 0), (2.6, 3, 2.5), RED, object_id=3)
    with Simulator(scene(wall)) as sim:
        obs = sim.render(0.0, 0.0, 0.0)
        assert obs.rgb.shape == (96, 96, 3) and obs.rgb.dtype == np.uint8
        assert obs.depth.shape == (96, 96) and obs.depth.dtype == np.float32
        assert obs.seg.shape == (96, 96) and obs.seg.dtype == np.int32
        assert obs.depth[48, 48] == pytest.approx(2.5, abs=0.01)
        # z-depth, not ray length: the whole flat wall reads 2.5 m wherever it is seen.
        wall_px = obs.seg == 3
        assert wall_px.sum() > 2000
        np.testing.assert_allclose(obs.depth[wall_px], 2.5, atol=0.01)
        # The face seen has normal -x: lit by ambient light only with the default light direction.
        np.testing.assert_allclose(obs.rgb[48, 48], shade(RED, (-1, 0, 0)), atol=2)
        assert obs.seg[90, 48] == -1          # the floor is structure
        # Turned around: nothing within `far` -> depth clipped to far, background id -1.
        back = sim.render(0.0, 0.0, math.pi)
        assert back.depth[20, 48] == pytest.approx(sim.config.far, abs=1e-3)
        assert back.seg[20, 48] == -1


def horizon_ids(angle_deg: float, W: int = 96, rays: bool = False):
    """(W,) ids along the horizon row, looking along +x at a wall face (x = 2 m) ending `angle_deg` to the left.
    With rays=True also the (W, 3) pixel rays of that row."""
    y_edge = 2.0 * math.tan(math.radians(angle_deg))
    wall = box("wall", (2.0, -8, 0), (2.2, y_edge, 2.5), RED, object_id=1)
    with Simulator(scene(wall), SimConfig(width=W, height=W)) as sim:
        ids = sim.render(0.0, 0.0, 0.0).seg[W // 2]
        return (ids, sim.pixel_rays()[W // 2]) if rays else ids


def test_wall_edge_at_45_degrees_falls_on_the_image_border():
    """hfov = 90 deg: a point at angle a to the left of the view is at column W/2 * (1 - tan a)."""
    assert (horizon_ids(46.0) == 1).all()                  # just beyond 45 deg: the wall fills the row
    row = horizon_ids(44.0)                                # just inside: the left border pixel is free
    assert row[0] == -1 and (row[2:] == 1).all()
    for angle_deg in (30.0, 20.0, 12.5, 10.0):   # (edges to the left only: the end face stays hidden)
        ids, rays = horizon_ids(angle_deg, rays=True)
        first_wall_col = int(np.argmax(ids == 1))
        expected = 48 * (1 - math.tan(math.radians(angle_deg)))
        assert abs(first_wall_col - expected) <= 1.0, (angle_deg, first_wall_col, expected)
        # pixel_rays says exactly which pixels see the wall (left/forward <= tan of the edge angle).
        np.testing.assert_array_equal(ids == 1, rays[:, 1] <= math.tan(math.radians(angle_deg)))


def test_vertical_fov_follows_from_aspect():
    cfg = SimConfig(width=128, height=64)
    assert cfg.vfov_deg == pytest.approx(2 * math.degrees(math.atan(0.5)))
    # A beam whose underside is 1 m above the camera at 4 m ahead: row = H/2 * (1 - 1/4 / tan(vfov/2)).
    cam = cfg.camera_height
    beam = box("beam", (4.0, -5, cam + 1.0), (4.3, 5, cam + 2.0), GREEN, object_id=2)
    with Simulator(scene(beam), cfg) as sim:
        col = sim.render(0.0, 0.0, 0.0).seg[:, 64]        # (H,) ids down the centre column
    last_beam_row = int(np.flatnonzero(col == 2).max())
    assert abs((last_beam_row + 1) - 32 * (1 - 0.25 / 0.5)) <= 1.0   # top half: row 0 is up


def test_segmentation_gives_object_ids_and_camera_height_uses_level():
    obj = box("wardrobe", (1.5, -0.3, 3.0), (2.0, 0.3, 5.0), GREEN, object_id=7, kind="object")
    two_storeys = Scene("two", [floor(), floor(3.0), obj], levels=[0.0, 3.0])
    with Simulator(two_storeys, level=1) as sim:
        assert sim.floor_z == 3.0
        obs = sim.render(0.0, 0.0, 0.0)
        assert obs.seg[48, 48] == 7                       # the camera is at 3.88 m
        assert set(np.unique(obs.seg)) <= {-1, 7}
        np.testing.assert_allclose(obs.rgb[obs.seg == 7][:5], [shade(GREEN, (-1, 0, 0))] * 5, atol=2)
    with pytest.raises(SceneError, match="level 2"):
        Simulator(two_storeys, level=2)


def test_renders_are_deterministic_and_culling_changes_nothing():
    parts = [box(f"b{i}", (i - 3.0, 2.0, 0), (i - 2.6, 2.4, 0.5 + 0.1 * i), GREEN, object_id=i, kind="object")
             for i in range(6)] + [box("wall", (-5, 3, 0), (5, 3.1, 2.5), RED)]
    poses = [(0.0, 0.0, math.pi / 2), (1.0, -1.0, 2.0), (-2.0, 0.5, 0.3), (0.0, 0.0, -math.pi / 2)]
    with Simulator(scene(*parts)) as a, Simulator(scene(*parts)) as b, \
            Simulator(scene(*parts), SimConfig(cull=False, chunk_size=0.0)) as plain:
        assert a.n_chunks > plain.n_chunks                # the 10 m wall and floor were split
        for pose in poses:
            oa, ob, op = a.render(*pose), b.render(*pose), plain.render(*pose)
            for k in ("rgb", "depth", "seg"):
                assert np.array_equal(getattr(oa, k), getattr(ob, k))
                assert np.array_equal(getattr(oa, k), getattr(op, k))
        no_seg = a.render(*poses[0], segmentation=False)
        assert no_seg.seg is None and np.array_equal(no_seg.depth, a.render(*poses[0]).depth)


def test_back_faces_are_culled_unless_double_sided():
    quad = Part("sheet", "wall", np.array([[2.0, -1, 0], [2, 1, 0], [2, 1, 2], [2, -1, 2]]),
                np.array([[0, 1, 2], [0, 2, 3]]), np.array(RED, np.uint8), object_id=4)   # faces +x
    with Simulator(scene(quad)) as single, Simulator(scene(quad), SimConfig(double_sided=True)) as double:
        assert single.render(0.0, 0.0, 0.0).seg[48, 48] == -1      # seen from behind: culled
        seen = double.render(0.0, 0.0, 0.0)
        assert seen.seg[48, 48] == 4 and seen.depth[48, 48] == pytest.approx(2.0, abs=0.01)
        assert single.render(4.0, 0.0, math.pi).seg[48, 48] == 4   # from the front it is drawn


def test_collision_inside_a_box_and_free_in_open_space():
    rug = box("rug", (2, 2, 0), (3, 3, 0.05), kind="object")              # below the cylinder's bottom
    shelf = box("shelf", (-3, 2, 1.6), (-2, 3, 1.8), kind="object")       # above its top
    with Simulator(scene(box("table", (-0.5, -0.5, 0), (0.5, 0.5, 1.0)), rug, shelf)) as sim:
        assert sim.collides(0.0, 0.0)                     # inside the table
        assert sim.collides(0.6, 0.0) and sim.collides(0.0, -0.65)   # < 0.18 m from its sides
        assert not sim.collides(0.7, 0.0) and not sim.collides(0.0, -0.69)
        assert not sim.collides(3.0, -3.0)                # open floor: the floor is no collision
        assert not sim.collides(2.5, 2.5)                 # standing on the rug
        assert not sim.collides(-2.5, 2.5)                # under the shelf


def test_motion_through_a_thin_wall_collides_though_both_ends_are_free():
    wall = box("wall", (1.0, -3, 0), (1.05, 3, 2.5))      # 5 cm thick
    with Simulator(scene(wall)) as sim:
        assert not sim.collides(0.0, 0.0) and not sim.collides(2.0, 0.0)
        hit = sim.motion_collides((0.0, 0.0), (2.0, 0.0))
        assert hit.collided
        assert 0.75 <= hit.stop_xy[0] <= 1.0 - 0.18 + 1e-9   # stopped short of the wall
        assert hit.free_fraction == pytest.approx(hit.stop_xy[0] / 2.0)
        free = sim.motion_collides((0.0, 0.0), (0.0, 2.0))
        assert not free.collided and free.free_fraction == 1.0
        np.testing.assert_allclose(free.stop_xy, (0.0, 2.0))


def test_concave_room_mesh_is_hollow():
    """A U-shaped room as ONE mesh: its convex hull would contain the centre, the concave shape does not."""
    walls = [trimesh.creation.box(bounds=b) for b in
             [((-2, -2, 0), (2, -1.9, 2.5)), ((-2, 1.9, 0), (2, 2, 2.5)), ((1.9, -2, 0), (2, 2, 2.5))]]
    u = trimesh.util.concatenate(walls)
    room = Part("room", "wall", np.asarray(u.vertices, float), np.asarray(u.faces, np.int64),
                np.array(GREY, np.uint8))
    with Simulator(scene(room)) as sim:
        assert not sim.collides(0.0, 0.0)
        assert sim.collides(1.9, 0.0) and sim.collides(0.0, 1.85)
        assert sim.motion_collides((0.0, 0.0), (3.0, 0.0)).collided
        assert not sim.motion_collides((0.0, 0.0), (-3.0, 0.0)).collided   # the open side


def test_simulators_coexist_and_close():
    a = Simulator(scene(box("wall", (2.0, -3, 0), (2.1, 3, 2.5))))
    b = Simulator(scene(box("wall", (4.0, -3, 0), (4.1, 3, 2.5))))
    assert a.render(0, 0, 0).depth[48, 48] == pytest.approx(2.0, abs=0.01)
    assert b.render(0, 0, 0).depth[48, 48] == pytest.approx(4.0, abs=0.01)
    a.close()
    a.close()                                               # twice is fine
    assert b.collides(3.95, 0.0) and not b.collides(0.0, 0.0)
    b.close()


def test_real_house_collision_mesh(house_dir):
    house = load_mesh(house_dir / "small_house_collision.glb", objects=house_dir / "small_house_objects.json")
    with Simulator(house, level_height=0.0) as sim:
        assert not sim.collides(0.0, 0.0)
        assert not sim.collides(-9.0, 0.0)
        assert sim.collides(-9.3, 0.0)                     # the west exterior wall's inner face is at ~ -9.28 m
        assert sim.motion_collides((-8.5, 0.0), (-9.7, 0.0)).collided
        obs = sim.render(0.0, 0.0, math.pi)                 # looking west along the house
        assert 8.5 < obs.depth[48, 48] < 9.5
        ids = np.unique(obs.seg)
        assert ids[0] >= -1 and ids[-1] < len(house.objects) and len(ids) > 2
        # Back-project every pixel with its depth: an object's pixels lie on its box (yaw = pi).
        local = obs.depth[..., None] * sim.pixel_rays()                     # (H, W, 3) agent frame
        xyz = np.stack([-local[..., 0], -local[..., 1], sim.config.camera_height + local[..., 2]], -1)
        for i in ids[ids >= 0]:
            o, here = house.objects[i], obs.seg == i
            inside = (np.abs(xyz[here] - o.center) <= o.size / 2 + 0.03).all(1)
            assert inside.mean() >= 0.98, (o.category, inside.mean())   # pixel-centre rays fail this
