"""Large meshes in pybullet (floverse_lite.sim.meshsplit): pieces below its limits, the same frames.

The large mesh is the issue's reproduction: two copies of the bundled real house's visual mesh
concatenated into one part of 258,752 vertices (one copy, 129,376, still fits a pybullet shape).
`tests/test_importer.py` takes the same mesh through import, floorplan and collect.
"""
import numpy as np
import pytest

from floverse_lite.geometry.sceneio import Part, Scene
from floverse_lite.sim.meshsplit import MAX_INDICES, MAX_VERTICES, split_mesh, split_triangles
from floverse_lite.sim.simulator import SimConfig, Simulator, import_pybullet

COLOR = np.array([190, 170, 150, 255], np.uint8)


@pytest.fixture(scope="module")
def house_twice(house_dir):
    """(one part of both copies, the same geometry as the house's 2 x 85 small parts), one colour."""
    from floverse_lite.geometry.meshfile import load_mesh

    house = load_mesh(house_dir / "small_house_visual.glb", objects=house_dir / "small_house_objects.json")
    v, f = house.arrays()
    big = Scene("big_house", [Part("building", "other", np.concatenate([v, v]), np.concatenate([f, f + len(v)]),
                                   COLOR)], objects=house.objects)
    small = Scene("small_parts", [Part(f"{p.name}_copy{k}", "other", p.vertices, p.faces, COLOR)
                                  for k in range(2) for p in house.parts], objects=house.objects)
    return big, small


def test_pybullet_limits_are_what_the_splitter_assumes():
    p = import_pybullet()
    cid = p.connect(p.DIRECT)
    try:
        v = np.random.default_rng(0).uniform(0, 1, (MAX_VERTICES + 1, 3))
        tri = [0, 1, 2] * 10
        assert p.createCollisionShape(p.GEOM_MESH, vertices=v[:MAX_VERTICES].tolist(), indices=tri,
                                      flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid) >= 0
        with pytest.raises(p.error, match="createCollisionShape failed"):
            p.createCollisionShape(p.GEOM_MESH, vertices=v.tolist(), indices=tri,
                                   flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
    finally:
        p.disconnect(physicsClientId=cid)


def test_split_mesh_keeps_every_face_once_within_the_limits(house_twice):
    big, _ = house_twice
    part = big.parts[0]
    assert len(part.vertices) == 258_752 > MAX_VERTICES
    pieces = split_mesh(part.vertices, part.faces)
    assert len(pieces) >= 2
    assert all(len(v) <= MAX_VERTICES and 3 * len(f) <= MAX_INDICES for v, f in pieces)
    assert all(f.min() >= 0 and f.max() < len(v) for v, f in pieces)
    # the same triangles (as coordinates), each exactly once
    want = np.sort(part.vertices[part.faces].reshape(len(part.faces), -1), axis=0)
    got = np.sort(np.concatenate([v[f].reshape(len(f), -1) for v, f in pieces]), axis=0)
    assert got.shape == want.shape and np.array_equal(got, want)
    # tighter limits cut further, and a mesh that fits is returned as it is
    small_pieces = split_mesh(part.vertices, part.faces, max_vertices=20_000, max_faces=10_000)
    assert all(len(v) <= 20_000 and len(f) <= 10_000 for v, f in small_pieces)
    assert sum(len(f) for _, f in small_pieces) == len(part.faces)
    (v1, f1), = split_mesh(part.vertices[:100], part.faces[:10] % 100)
    assert len(v1) == 100 and len(f1) == 10
    with pytest.raises(ValueError, match="max_vertices"):
        split_mesh(part.vertices, part.faces, max_vertices=2)


def test_split_triangles():
    tri = np.random.default_rng(1).uniform(0, 5, (1001, 3, 3))
    pieces = split_triangles(tri, 100)
    assert all(1 <= len(t) <= 100 for t in pieces)
    assert np.array_equal(np.sort(np.concatenate(pieces).reshape(1001, 9), 0), np.sort(tri.reshape(1001, 9), 0))
    assert len(split_triangles(tri, 5000)) == 1


def test_one_large_mesh_renders_and_collides_like_the_same_geometry_in_small_parts(house_twice):
    big, small = house_twice
    cfg = SimConfig(width=48, height=48)
    poses = [(0.0, 0.0, 0.0), (0.0, 0.0, np.pi), (-5.0, 1.0, 1.0), (4.0, -2.0, 2.5)]
    grid = [(x, y) for x in np.linspace(-9.5, 9.5, 12) for y in np.linspace(-5.7, 5.7, 8)]
    seen = []
    for scene in (big, small):
        with Simulator(scene, cfg, level_height=0.0) as sim:
            frames = [sim.render(*pose) for pose in poses]
            hits = [sim.collides(x, y) for x, y in grid]
        seen.append((frames, hits))
    (fb, hb), (fs, hs) = seen
    assert hb == hs and 0 < sum(hb) < len(grid)          # walls hit somewhere, rooms free elsewhere
    for a, b in zip(fb, fs):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
        assert (a.depth < cfg.far).mean() > 0.5           # the house is in view, not an empty frame

