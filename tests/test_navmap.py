"""Navigable maps (supp. B): projection of walls and tables, the height band, erosion, regions,
pixel <-> world, save/load, bad input, and the real house's figures."""
import numpy as np
import pytest
import trimesh
from scipy import ndimage

from floverse_lite.errors import FloorPlanError, MeshError
from floverse_lite.geometry.grid import GridFrame
from floverse_lite.geometry.navmap import NavMap, NavMapConfig, clip_to_slab, navigable_map, rasterize_triangles
from floverse_lite.geometry.sceneio import Part, Scene

GREY = np.array([150, 150, 150, 255], np.uint8)


def box_part(name, lo, hi, kind="object"):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))
    return Part(name, kind, np.asarray(m.vertices), np.asarray(m.faces, np.int64), GREY)


def room(*boxes, size=(4.0, 4.0)):
    """A scene: a floor slab (top at z = 0) of `size` metres plus the given (lo, hi) boxes."""
    parts = [box_part("floor", (0, 0, -0.1), (size[0], size[1], 0.0), "floor")]
    parts += [box_part(f"b{i}", lo, hi) for i, (lo, hi) in enumerate(boxes)]
    return Scene("test_room", parts, levels=[0.0])


def test_vertical_wall_marks_its_line():
    # a zero-thickness wall: its projection has no area, it must still block
    frame = GridFrame(0.01, (0.0, 1.0), (100, 100))
    wall = np.array([[[0.105, 0.505], [0.895, 0.505], [0.895, 0.505]],
                     [[0.105, 0.505], [0.895, 0.505], [0.105, 0.505]]])  # both triangles of a vertical quad
    mask = rasterize_triangles(wall, frame)
    assert mask[49, 10:90].all()                      # y = 0.505 is row 49; x 0.105..0.895 are cols 10..89
    assert mask.sum() == 80


def test_table_is_filled_with_no_even_odd_holes():
    # a box table (top and bottom faces overlap in projection) and three overlapping triangles
    nav = navigable_map(room(((1.02, 1.02, 0.7), (2.48, 1.98, 0.75))), config=NavMapConfig(resolution=0.02))
    rc = nav.frame.world_to_index(np.array([[1.02, 1.98], [2.48, 1.02]]))
    r0, c0, r1, c1 = rc[0, 0], rc[0, 1], rc[1, 0], rc[1, 1]
    assert nav.occupied[r0:r1 + 1, c0:c1 + 1].all()
    assert nav.occupied.sum() == (r1 - r0 + 1) * (c1 - c0 + 1)  # and nothing outside the table
    frame = GridFrame(0.1, (0.0, 10.0), (100, 100))
    rng = np.random.default_rng(0)
    tri = rng.uniform(1, 9, size=(3, 3, 2))
    tri[1] = tri[0][::-1] + 0.3                        # opposite winding, overlapping the first
    mask = rasterize_triangles(tri, frame)
    centres = frame.index_to_world(np.argwhere(np.ones(frame.shape, bool))).reshape(100, 100, 2)
    inside, near = np.zeros(frame.shape, bool), np.zeros(frame.shape, bool)
    for t in tri:
        d = [np.cross(t[(k + 1) % 3] - t[k], centres - t[k]) for k in range(3)]
        inside |= (np.stack(d) >= 0).all(0) | (np.stack(d) <= 0).all(0)
        for k in range(3):  # centres within one pixel of an edge
            a, b = t[k], t[(k + 1) % 3]
            s = np.clip(((centres - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
            near |= np.linalg.norm(centres - (a + s[..., None] * (b - a)), axis=-1) <= 0.1
    assert mask[inside].all()                           # every centre inside any triangle is marked
    assert not (mask & ~(inside | near)).any()          # and nothing farther than a pixel from them
    corners = frame.world_to_index(tri.reshape(-1, 2))
    assert mask[corners[:, 0], corners[:, 1]].all()     # the pixels holding the corners are marked


def test_height_band_filters_high_and_low_objects():
    shelf = ((0.5, 0.5, 2.05), (1.5, 1.0, 2.4))        # above 2.0 m
    rug = ((2.0, 2.0, 0.0), (3.5, 3.5, 0.02))          # below 0.3 m
    lintel = ((0.5, 2.0, 2.0), (1.5, 2.2, 2.5))        # its underside exactly at 2.0 m: open band
    chair = ((2.5, 0.5, 0.0), (3.0, 1.0, 0.9))         # meets the band
    cfg = NavMapConfig(resolution=0.02, agent_radius=0.0)
    nav = navigable_map(room(shelf, rug, lintel, chair), config=cfg)
    assert nav.is_free(np.array([[1.0, 0.75], [2.75, 2.75], [1.0, 2.1]])).all()
    assert not nav.is_free(np.array([2.75, 0.75]))
    assert nav.occupied.sum() * 0.02 ** 2 == pytest.approx(0.25, rel=0.15)  # only the chair
    low = navigable_map(room(shelf, rug, chair), config=NavMapConfig(resolution=0.02, band_low=0.0,
                                                                     band_high=2.5, agent_radius=0.0))
    assert not low.is_free(np.array([[1.0, 0.75], [2.75, 2.75]])).any()


def test_slanted_face_is_clipped_to_the_band():
    ramp = np.array([[[0, 0, 0], [4, 0, 4], [4, 1, 4]], [[0, 0, 0], [4, 1, 4], [0, 1, 0]]], float)
    xy = clip_to_slab(ramp, 0.3, 2.0)
    assert xy[..., 0].min() == pytest.approx(0.3) and xy[..., 0].max() == pytest.approx(2.0)
    area = sum(abs(np.cross(t[1] - t[0], t[2] - t[0])) / 2 for t in xy)
    assert area == pytest.approx(1.7)                  # the strip x in [0.3, 2.0], y in [0, 1]


def test_erosion_matches_euclidean_distance_in_pixels():
    cfg = NavMapConfig(resolution=0.05, agent_radius=0.18)   # 3.6 px
    nav = navigable_map(room(((1.52, 1.52, 0.0), (1.98, 2.48, 1.0))), config=cfg, keep="all")
    dist = ndimage.distance_transform_edt(nav.walkable)       # pixels to the nearest non-walkable centre
    assert np.array_equal(nav.free, dist > 3.6)
    assert np.allclose(nav.clearance, dist * 0.05, atol=1e-5)
    assert np.array_equal(nav.with_margin(0.0), nav.walkable)
    assert np.array_equal(nav.with_margin(0.15), nav.walkable & (dist > 3.0))  # exactly 3 px away is not farther
    # an agent of radius r at a free pixel: nothing non-walkable within r of its centre
    assert nav.distance_to_obstacle(nav.sample_free(np.random.default_rng(0), 200)).min() > 0.18


def test_pixel_world_conventions_and_queries():
    nav = navigable_map(room(((1.02, 2.02, 0.0), (1.48, 2.38, 1.0))), config=NavMapConfig(resolution=0.05))
    # frame: origin = (x_min - pad, y_max + pad) = (-0.05, 4.05); the box covers rows 33..40, cols 21..30
    assert nav.frame.origin == pytest.approx((-0.05, 4.05)) and nav.frame.shape == (82, 82)
    rows, cols = np.nonzero(nav.occupied)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (33, 40, 21, 30)
    assert not nav.is_free(np.array([1.25, 2.2])) and nav.is_free(np.array([3.0, 1.0]))
    assert not nav.is_free(np.array([[-5.0, 0.0], [0.02, 2.0]])).any()   # off the map, within the radius
    rc = np.argwhere(nav.free)[:50]
    assert nav.free[tuple(nav.frame.world_to_index(nav.frame.index_to_world(rc)).T)].all()
    assert nav.free_area == pytest.approx(nav.free.sum() * 0.0025)
    a = nav.sample_free(np.random.default_rng(3), 100)
    assert a.shape == (100, 2) and nav.is_free(a).all()
    assert np.array_equal(a, nav.sample_free(np.random.default_rng(3), 100))


def test_regions_and_keep():
    # a wall across the room splits it into 2.5 m and 1.3 m strips
    wall = ((0.0, 2.45, 0.0), (4.0, 2.55, 2.5))
    scene = room(wall)
    cfg = NavMapConfig(resolution=0.05)
    big = navigable_map(scene, config=cfg)
    small = navigable_map(scene, config=cfg, keep=(2.0, 3.3))
    both = navigable_map(scene, config=cfg, keep="all")
    labels, areas = both.regions()
    assert len(areas) == 2 and areas[0] > areas[1]
    assert big.is_free(np.array([2.0, 1.0])) and not big.is_free(np.array([2.0, 3.3]))
    assert small.is_free(np.array([2.0, 3.3])) and not small.is_free(np.array([2.0, 1.0]))
    assert big.free_area == pytest.approx(areas[0]) and small.free_area == pytest.approx(areas[1])
    assert np.array_equal(both.free, big.free | small.free)
    with pytest.raises(ValueError, match="keep"):
        navigable_map(scene, config=cfg, keep="biggest")


def test_save_load_identical(tmp_path):
    nav = navigable_map(room(((1.0, 1.0, 0.0), (1.6, 1.5, 1.0))), config=NavMapConfig(resolution=0.04))
    nav.save(tmp_path / "nav.png")
    assert (tmp_path / "nav_raw.png").is_file() and (tmp_path / "nav.json").is_file()
    back = NavMap.load(tmp_path / "nav.png")
    for name in ("free", "walkable", "occupied"):
        assert np.array_equal(getattr(back, name), getattr(nav, name)), name
    assert back.frame == nav.frame and back.config == nav.config
    assert (back.level, back.level_height, back.agent_radius) == (nav.level, nav.level_height, nav.agent_radius)
    assert np.array_equal(back.clearance, nav.clearance)
    with pytest.raises(FloorPlanError, match="missing"):
        NavMap.load(tmp_path / "nope.png")


def test_bad_input_errors():
    with pytest.raises(MeshError, match="empty"):
        navigable_map(trimesh.Trimesh(), level_height=0.0)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 1]], float)
    with pytest.raises(MeshError, match="NaN"):
        navigable_map(trimesh.Trimesh(v, [[0, 1, 2]], process=False), level_height=0.0)
    scene = room(((1.0, 1.0, 0.0), (2.0, 2.0, 1.0)))
    with pytest.raises(FloorPlanError, match="level 3 does not exist"):
        navigable_map(scene, level=3)
    with pytest.raises(FloorPlanError, match="no free space"):
        navigable_map(scene, level_height=5.0)                        # no floor up there
    with pytest.raises(FloorPlanError, match="no free space"):
        navigable_map(room(size=(0.3, 0.3)))                          # narrower than the agent
    with pytest.raises(FloorPlanError, match="obstacle"):
        navigable_map(scene, keep=(1.5, 1.5))
    with pytest.raises(FloorPlanError, match="outside the map"):
        navigable_map(scene, keep=(9.0, 1.5))
    with pytest.raises(ValueError, match="band_low < band_high"):
        NavMapConfig(band_low=2.0, band_high=0.3)


def test_trimesh_input_matches_scene():
    scene = room(((1.0, 1.0, 0.0), (2.0, 2.0, 1.0)))
    cfg = NavMapConfig(resolution=0.05)
    a = navigable_map(scene, config=cfg)
    b = navigable_map(scene.mesh(), config=cfg, level_height=0.0)
    assert np.array_equal(a.free, b.free) and a.frame == b.frame


def test_generated_apartment_doors_are_navigable(apartments):
    for scene in (apartments[0], apartments[-1]):                    # one and two storeys
        for level in range(len(scene.levels)):
            nav = navigable_map(scene, level=level, config=NavMapConfig(resolution=0.02))
            doors = np.array([d["center"] for d in scene.doors if d["level"] == level])
            assert nav.is_free(doors).all(), f"{scene.name} level {level}: a doorway is blocked or cut off"
            assert len(nav.regions()[1]) == 1
            assert nav.level_height == pytest.approx(scene.levels[level])


def test_real_house(house_dir):
    from floverse_lite.geometry.meshfile import load_mesh

    house = load_mesh(house_dir / "small_house_visual.glb")
    # faces in the 0.3-2.0 m band at 5 cm leave ~157 m^2 free, 150 m^2 in one region
    raw = navigable_map(house, config=NavMapConfig(resolution=0.05, agent_radius=0.0), keep="all")
    assert abs(raw.level_height) < 0.05                               # estimated by floorplan.estimate_levels
    _, areas = raw.regions()
    assert 150 < raw.free_area < 165 and 143 < areas[0] < 157
    nav = navigable_map(house)                                        # kit default: 1 cm/px, r = 0.18 m
    assert 115 < nav.free_area < 135 and len(nav.regions()[1]) == 1


def test_map_is_stable_under_a_floor_height_moved_by_a_millimetre():
    """Door lintels sit at exactly the band's top (2.0 m): measured from a floor height 0.4 mm too high (the
    floor plan's estimate for this apartment) they closed doorways, and 3.4 % of the map differed. The band
    now stands on the floor's own surface, so a millimetre either way gives the same map."""
    from floverse_lite.geometry.floorplan import floor_plan
    from floverse_lite.geometry.navmap import floor_surface, mesh_triangles
    from floverse_lite.geometry.scenes import ApartmentConfig, generate_apartment

    scene = generate_apartment(90002, ApartmentConfig(appearance="varied"))   # a development apartment
    estimate = floor_plan(scene, 0).level_height
    assert scene.levels == [0.0] and 0 < estimate < 1e-3
    tri = mesh_triangles(scene)
    assert np.isclose(tri[..., 2].min(1), 2.0, atol=1e-9).sum() > 0          # faces starting exactly at 2.0 m
    ref = navigable_map(scene, 0)
    for h in (estimate, 0.001, -0.001):
        other = navigable_map(scene, 0, level_height=h)
        assert np.array_equal(other.free, ref.free) and np.array_equal(other.occupied, ref.occupied), h
        assert other.level_height == h                                        # the level height asked for, kept
    # the rule itself: the area-weighted median height of the floor faces near the level height
    z = np.array([0.0, 0.0, 0.01, 0.3, 1.0])
    area, nz = np.array([5.0, 3.0, 1.0, 2.0, 9.0]), np.array([1.0, 1.0, 1.0, 1.0, 0.0])
    assert floor_surface(z, z, nz, area, 0.004) == 0.0 and floor_surface(z, z, nz, area, 0.2) == 0.2
    assert floor_surface(z, z, nz, np.array([1.0, 1.0, 5.0, 2.0, 9.0]), 0.004) == 0.01
