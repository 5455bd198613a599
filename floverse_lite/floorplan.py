"""Floor plans from 3-D meshes: Algorithm A1 of the FloVerse paper (§3.1, supp. A).

Given a scene mesh (a `Scene`, a `trimesh.Trimesh` or a `(vertices, faces)`
pair, world frame, metres, Z up) this module computes, top to bottom:

1. **Floor heights** (`estimate_levels`). Faces whose normal lies within
   `horizontal_tol_deg` of gravity (either sign: real meshes have inconsistent
   windings) are binned by centroid height, weighted by area; the heaviest
   bins seed clusters. A cluster is a *floor* when most of its footprint has
   nothing horizontal within `headroom` above it (a ceiling has its slab or
   the floor of the next storey just above it) and the mesh has walls at the
   cut height above it (a roof or the top of a wardrobe has none). The best
   supported floors at least `min_level_gap` apart are the levels, index 0 the
   lowest.
2. **Slice** the mesh with the plane z = floor + `cut_height` (1.25 m in the
   paper), vectorised over faces, giving world-frame segments.
3. **Trace contours**: segments that share end points are joined (the
   components are found breadth-first, as in Alg. A1) into polylines.
4. **Rasterise** the polylines into an image on a `GridFrame` around the level.
5. **Post-process** (supp. A): median denoise, closing of the wall mask
   (dilate, then erode, with k x 1 and 1 x k kernels), removal of small wall
   components, filling of small holes, a final median denoise.

The result is a `FloorPlan`: a uint8 image (walls 0, everything else 255),
its `GridFrame` (metres per pixel; world (x, y) of the outer corner of pixel
row 0, column 0; columns along +x, rows along -y), and the level height.

Pixel size. The paper gives its post-processing in pixels but never its pixel
size. At 1 cm per pixel its 15 dilations with 13-px kernels grow each wall by
90 px and close every gap narrower than 1.8 m (doors too); its 5 erosions take
back only 30 px, so walls end 60 px (0.6 m) thicker on each side. The kit's
defaults therefore state every size in metres, use a true closing (as many
erosions as dilations) that closes gaps up to 0.3 m, and keep door openings
(0.8 m and wider) open; `FloorPlanConfig.paper()` holds the paper's pixel
numbers at a stated resolution, one argument away.

`plan_accuracy` measures a plan against a generated scene's ground-truth
walls and doors (wall recall and precision within 10 cm, doors open, floor
height error).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import FloorPlanError, MeshError, SceneError
from .grid import GridFrame, load_raster, save_raster

FLOOR_PLAN_FORMAT = "floverse-lite-floorplan/1"


@dataclass(frozen=True)
class FloorPlanConfig:
    """Every parameter of Algorithm A1; sizes in metres, converted to pixels at `resolution`."""

    # -- floor heights (Alg. A1 lines 1-4)
    horizontal_tol_deg: float = 10.0  # deg, largest angle between a face normal and (+/-) gravity
    height_bin: float = 0.02          # m, bin of the area-weighted histogram of face heights
    cluster_radius: float = 0.05      # m, faces this close to a histogram peak join its cluster
    max_clusters: int = 16            # how many height clusters are examined, heaviest first
    headroom: float = 1.8             # m, free height a floor needs above most of its area
    min_free_fraction: float = 0.5    # share of a floor's footprint with nothing within `headroom` above
    coverage_cell: float = 0.1        # m, cell of the coarse raster used for the free-above test
    min_level_area: float = 2.0       # m^2, least free floor area of a level
    min_level_fraction: float = 0.2   # least support of a level relative to the best-supported one
    min_level_gap: float = 2.0        # m, least height between two levels
    min_wall_length: float = 1.0      # m, least length of cut segments over a floor for it to be a level
    # -- slicing (Alg. A1 lines 5-7)
    cut_height: float = 1.25          # m above the floor (supp. A: 0.25-0.5 m cuts furniture, 2.0 m misses walls)
    pad: float = 0.25                 # m, margin around the level's mesh bounds in the plan frame
    # -- raster (Alg. A1 line 8)
    resolution: float = 0.025         # m per pixel
    line_width: float = 0.05          # m, thickness the contours are drawn with
    # -- post-processing (Alg. A1 lines 9-11, supp. A)
    median_size: float = 0.075        # m, window of the first median denoise (odd px)
    kernel_length: float = 0.075      # m, length k of the k x 1 and 1 x k closing kernels (odd px)
    dilate_iterations: int = 4        # dilations with both kernels
    erode_iterations: int = 4         # erosions with both kernels (equal to dilations: a true closing)
    min_wall_area: float = 0.0625     # m^2, wall components smaller than this are removed
    max_hole_area: float = 0.25       # m^2, free holes smaller than this (enclosed by walls) are filled
    final_median_size: float = 0.075  # m, window of the final median denoise (odd px)

    @staticmethod
    def paper(resolution: float = 0.025) -> "FloorPlanConfig":
        """The numbers of supp. A, in pixels at `resolution` metres per pixel.

        Median windows 3 px and lines 3 px wide are this kit's assumptions (the
        paper gives none); kernels 13 x 1 and 1 x 13, 15 dilations, 5 erosions,
        wall components < 100 px removed, holes < 400 px filled are the paper's.
        """
        r = float(resolution)
        return FloorPlanConfig(resolution=r, line_width=3 * r, median_size=3 * r, kernel_length=13 * r,
                               dilate_iterations=15, erode_iterations=5, min_wall_area=100 * r * r,
                               max_hole_area=400 * r * r, final_median_size=3 * r)

    def pixels(self) -> dict:
        """The post-processing sizes converted to pixels at `resolution` (what the code uses)."""
        return {"line_width": _px(self.line_width, self.resolution), "median": _odd_px(self.median_size, self.resolution),
                "kernel": _odd_px(self.kernel_length, self.resolution), "dilate": self.dilate_iterations,
                "erode": self.erode_iterations, "min_wall": _area_px(self.min_wall_area, self.resolution),
                "max_hole": _area_px(self.max_hole_area, self.resolution),
                "final_median": _odd_px(self.final_median_size, self.resolution)}


@dataclass(frozen=True)
class Level:
    """One floor of a scene: `height` of its floor surface (m, world z) and `support` (m^2 of free floor area)."""

    index: int
    height: float
    support: float


@dataclass(frozen=True)
class HeightCluster:
    """A cluster of horizontal faces around one height (m, world z), and the floor tests it passed.

    area: m^2 of face area; footprint: m^2 covered on the coverage raster; free_area: m^2 of the
    footprint with nothing horizontal within `headroom` above; wall_length: m of cut segments at
    height + cut_height over the footprint's box; is_floor: all floor tests passed.
    """

    height: float
    area: float
    footprint: float
    free_area: float
    wall_length: float
    is_floor: bool


# ----------------------------------------------------------------------------- 1. floor heights


def estimate_levels(mesh_or_scene, config: FloorPlanConfig | None = None) -> list[Level]:
    """The floors of a mesh or scene (Alg. A1 lines 1-4), lowest first.

    mesh_or_scene: a `Scene`, a `trimesh.Trimesh` or a `(vertices (V, 3), faces (F, 3))` pair,
    world frame, metres, Z up. Returns `Level(index, height, support)`: floor height (m, world z)
    and m^2 of floor area with free space above it. Raises MeshError for empty or non-finite
    meshes and FloorPlanError when no floor is found (the message says which test failed).
    """
    cfg = config or FloorPlanConfig()
    return _levels(_Geometry.of(mesh_or_scene), cfg)[0]


def height_clusters(mesh_or_scene, config: FloorPlanConfig | None = None) -> list[HeightCluster]:
    """All examined height clusters with their floor tests, heaviest first (for teaching and debugging)."""
    cfg = config or FloorPlanConfig()
    return _clusters(_Geometry.of(mesh_or_scene), cfg)


def height_histogram(mesh_or_scene, config: FloorPlanConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted histogram of horizontal-face heights: (bin edges (B+1,) m, areas (B,) m^2)."""
    cfg = config or FloorPlanConfig()
    geo = _Geometry.of(mesh_or_scene)
    z, area = geo.horizontal(cfg)
    return _histogram(z, area, cfg.height_bin)


def _levels(geo: "_Geometry", cfg: FloorPlanConfig) -> tuple[list[Level], list[HeightCluster]]:
    clusters = _clusters(geo, cfg)
    floors = sorted((c for c in clusters if c.is_floor), key=lambda c: -c.free_area)
    if not floors:
        raise FloorPlanError(f"no floor found in mesh {geo.name!r}: {_why_no_floor(clusters, cfg)}")
    kept: list[HeightCluster] = []
    for c in floors:  # best supported first; a weaker floor too close to a kept one is furniture
        if c.free_area >= cfg.min_level_fraction * floors[0].free_area and \
                all(abs(c.height - k.height) >= cfg.min_level_gap for k in kept):
            kept.append(c)
    kept.sort(key=lambda c: c.height)
    return [Level(i, c.height, c.free_area) for i, c in enumerate(kept)], clusters


def _clusters(geo: "_Geometry", cfg: FloorPlanConfig) -> list[HeightCluster]:
    z, area = geo.horizontal(cfg)  # (H,) centroid heights m, (H,) areas m^2 of horizontal faces
    if len(z) == 0:
        raise FloorPlanError(f"mesh {geo.name!r} has no horizontal faces (normal within "
                             f"{cfg.horizontal_tol_deg} deg of gravity), so it has no floor; is Z up? "
                             "load a Y-up file with load_mesh(path, up='y')")
    edges, hist = _histogram(z, area, cfg.height_bin)
    centres = (edges[:-1] + edges[1:]) / 2
    # Greedy peak clustering: the heaviest remaining bin seeds a cluster of every face within
    # cluster_radius of it; its faces leave the histogram, and the next heaviest bin follows.
    free = np.ones(len(z), bool)
    groups = []
    for _ in range(cfg.max_clusters):
        if not free.any():
            break
        peak = centres[np.argmax(hist)]
        members = free & (np.abs(z - peak) <= cfg.cluster_radius)
        if not members.any():  # the peak bin's faces already went to a neighbour: drop it
            hist[np.argmax(hist)] = 0
            continue
        free &= ~members
        hist = _histogram(z[free], area[free], cfg.height_bin, edges)[1]
        idx = np.flatnonzero(members)
        groups.append((float(np.average(z[idx], weights=area[idx] + 1e-12)), idx))
    cov = _Coverage(geo, cfg)
    out = []
    for h, idx in groups:
        footprint, free_area, box = cov.free_above(idx, h)
        wall = _segment_length_in_box(cut_segments(geo, h + cfg.cut_height), box) if free_area > 0 else 0.0
        is_floor = (free_area >= cfg.min_free_fraction * footprint and free_area >= cfg.min_level_area
                    and wall >= cfg.min_wall_length)
        out.append(HeightCluster(round(h, 6), float(area[idx].sum()), footprint, free_area, wall, bool(is_floor)))
    return out


def _histogram(z, area, bin_size, edges=None):
    if edges is None:
        lo = np.floor(z.min() / bin_size) * bin_size
        n = max(1, int(np.ceil((z.max() - lo) / bin_size)) + 1)
        edges = lo + bin_size * np.arange(n + 1)
    hist, _ = np.histogram(z, bins=edges, weights=area)
    return edges, hist


def _why_no_floor(clusters: list[HeightCluster], cfg: FloorPlanConfig) -> str:
    best = max(clusters, key=lambda c: c.area)
    if best.free_area < cfg.min_free_fraction * best.footprint or best.free_area < cfg.min_level_area:
        return (f"the largest horizontal surface (z = {best.height:.2f} m, {best.area:.1f} m^2) has only "
                f"{best.free_area:.1f} m^2 with {cfg.headroom} m free above it (need >= "
                f"{cfg.min_level_area} m^2 and half its footprint)")
    return (f"no walls cross z = floor + {cfg.cut_height} m above any horizontal surface (largest at "
            f"z = {best.height:.2f} m has {best.wall_length:.2f} m of cut, need {cfg.min_wall_length} m); "
            "a plan needs walls at the cut height")


class _Coverage:
    """Coarse top-down raster of horizontal faces, to ask 'is anything just above this floor?'."""

    def __init__(self, geo: "_Geometry", cfg: FloorPlanConfig):
        tri = geo.tri[geo.horizontal_mask(cfg)]                      # (H, 3, 3) world, m
        self.z = tri[:, :, 2].mean(1)                                # (H,) centroid heights, m
        self.cell, self.headroom, self.eps = cfg.coverage_cell, cfg.headroom, cfg.cluster_radius
        self.frame = GridFrame.around(geo.vertices[:, :2].min(0), geo.vertices[:, :2].max(0), self.cell, self.cell)
        self.face, self.flat = _triangle_cells(tri[:, :, :2], self.frame)  # (P,) face index, (P,) flat cell

    def free_above(self, idx: np.ndarray, h: float) -> tuple[float, float, tuple]:
        """(footprint m^2, free-above m^2, footprint box (x0, y0, x1, y1) m) of horizontal faces `idx` at h."""
        n = self.frame.shape[0] * self.frame.shape[1]
        mine = np.zeros(len(self.z), bool)
        mine[idx] = True
        sel = mine[self.face]
        cells = np.zeros(n, bool)
        cells[self.flat[sel]] = True
        zf = self.z[self.face]
        over = (zf > h + self.eps) & (zf <= h + self.headroom)
        covered = np.zeros(n, bool)
        covered[self.flat[over]] = True
        a = self.cell ** 2
        rc = np.stack(np.unravel_index(np.flatnonzero(cells), self.frame.shape), -1)
        xy = self.frame.index_to_world(rc)                           # (C, 2) cell centres, m
        box = (*(xy.min(0) - self.cell), *(xy.max(0) + self.cell)) if len(xy) else (0, 0, 0, 0)
        return float(cells.sum() * a), float((cells & ~covered).sum() * a), box


def _triangle_cells(tri_xy: np.ndarray, frame: GridFrame) -> tuple[np.ndarray, np.ndarray]:
    """Cells of `frame` whose centre lies in each triangle (vectorised), plus each triangle's centroid cell.

    tri_xy: (T, 3, 2) world (x, y), m. Returns (face index (P,), flat cell index (P,)).
    """
    rc = frame.world_to_pixel(tri_xy)                                # (T, 3, 2) continuous (row, col)
    lo = np.floor(rc.min(1)).astype(np.int64)                        # (T, 2)
    hi = np.floor(rc.max(1)).astype(np.int64)
    span = hi - lo + 1                                               # (T, 2) rows, cols of each box
    count = span[:, 0] * span[:, 1]
    face = np.repeat(np.arange(len(tri_xy)), count)                  # (P,)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    r = lo[face, 0] + local // span[face, 1]
    c = lo[face, 1] + local % span[face, 1]
    p = np.stack([r + 0.5, c + 0.5], -1)                             # (P, 2) cell centres, pixel coords
    a, b, d = rc[face, 0], rc[face, 1], rc[face, 2]
    e0, e1, e2 = _edge(a, b, p), _edge(b, d, p), _edge(d, a, p)
    inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    cen = np.floor(rc.mean(1)).astype(np.int64)                      # (T, 2) centroid cell: tiny faces count
    r = np.concatenate([r[inside], cen[:, 0]])
    c = np.concatenate([c[inside], cen[:, 1]])
    face = np.concatenate([face[inside], np.arange(len(tri_xy))])
    r = np.clip(r, 0, frame.shape[0] - 1)
    c = np.clip(c, 0, frame.shape[1] - 1)
    return face, r * frame.shape[1] + c


def _edge(a, b, p):
    return (b[:, 0] - a[:, 0]) * (p[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (p[:, 0] - a[:, 0])


# ----------------------------------------------------------------------------- 2. slicing


def cut_segments(mesh_or_scene, height: float) -> np.ndarray:
    """Intersect every face with the plane z = `height` (m): (S, 2, 2) segments, world (x, y), m.

    Vectorised: a face is cut when its vertices lie on both sides of the plane (a vertex exactly
    on the plane counts as above, so each cut face has exactly two crossing edges).
    """
    geo = _Geometry.of(mesh_or_scene)
    near = (geo.zmin <= height) & (geo.zmax >= height)                # (F,) faces the plane can meet
    tri = geo.tri[near]                                              # (N, 3, 3)
    d = tri[:, :, 2] - height                                        # (N, 3) signed heights
    above = d >= 0
    cut = above.any(1) & ~above.all(1)
    tri, d, above = tri[cut], d[cut], above[cut]
    i, j = np.array([0, 1, 2]), np.array([1, 2, 0])                  # the three edges (i -> j)
    crosses = above[:, i] != above[:, j]                             # (N, 3), two True per row
    di, dj = d[:, i], d[:, j]
    t = di / np.where(crosses, di - dj, 1.0)                         # (N, 3) edge parameter of the crossing
    pts = tri[:, i, :2] + t[..., None] * (tri[:, j, :2] - tri[:, i, :2])  # (N, 3, 2)
    return pts[crosses].reshape(-1, 2, 2)                            # (N, 2, 2)


def _segment_length_in_box(seg: np.ndarray, box) -> float:
    if len(seg) == 0:
        return 0.0
    mid = seg.mean(1)
    inside = (mid[:, 0] >= box[0]) & (mid[:, 0] <= box[2]) & (mid[:, 1] >= box[1]) & (mid[:, 1] <= box[3])
    return float(np.linalg.norm(seg[inside, 1] - seg[inside, 0], axis=1).sum())


# ----------------------------------------------------------------------------- mesh input


class _Geometry:
    """Vertex and face arrays of any accepted input, with per-face data computed once."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, name: str):
        self.name = name
        self.vertices = vertices                                     # (V, 3) world, m
        self.faces = faces                                           # (F, 3) int64
        self.tri = vertices[faces]                                   # (F, 3, 3)
        cross = np.cross(self.tri[:, 1] - self.tri[:, 0], self.tri[:, 2] - self.tri[:, 0])
        norm = np.linalg.norm(cross, axis=1)
        self.area = norm / 2                                         # (F,) m^2
        self.nz = cross[:, 2] / np.maximum(norm, 1e-300)             # (F,) z of the unit normal
        self.zmin = self.tri[:, :, 2].min(1)                         # (F,)
        self.zmax = self.tri[:, :, 2].max(1)
        self._cache: dict = {}

    @staticmethod
    def of(x) -> "_Geometry":
        if isinstance(x, _Geometry):
            return x
        name = "mesh"
        if hasattr(x, "parts"):  # a Scene: concatenate its parts without building a trimesh
            name = getattr(x, "name", name)
            if not x.parts:
                raise MeshError(f"scene {name!r} has no parts (an empty mesh); nothing to make a plan of")
            verts, faces, off = [], [], 0
            for p in x.parts:
                verts.append(np.asarray(p.vertices, float))
                faces.append(np.asarray(p.faces, np.int64) + off)
                off += len(p.vertices)
            v, f = np.concatenate(verts), np.concatenate(faces)
        elif hasattr(x, "vertices") and hasattr(x, "faces"):
            v, f = np.asarray(x.vertices, float), np.asarray(x.faces, np.int64)
        elif isinstance(x, (tuple, list)) and len(x) == 2:
            v, f = np.asarray(x[0], float), np.asarray(x[1], np.int64)
        else:
            raise MeshError(f"expected a Scene, a trimesh.Trimesh or (vertices, faces), got {type(x).__name__}")
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"mesh {name!r} needs vertices (V, 3) and faces (F, 3), got {v.shape} and {f.shape}")
        if len(f) == 0 or len(v) == 0:
            raise MeshError(f"mesh {name!r} is empty (no faces); nothing to make a plan of")
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError(f"mesh {name!r} has face indices outside 0..{len(v) - 1}")
        if not np.isfinite(v).all():
            raise MeshError(f"mesh {name!r} has {int((~np.isfinite(v)).any(1).sum())} NaN or infinite "
                            "vertices; repair the mesh (e.g. trimesh's remove_infinite_values) first")
        return _Geometry(v, f, name)

    def horizontal_mask(self, cfg: FloorPlanConfig) -> np.ndarray:
        key = ("h", cfg.horizontal_tol_deg)
        if key not in self._cache:
            self._cache[key] = (np.abs(self.nz) >= np.cos(np.radians(cfg.horizontal_tol_deg))) & (self.area > 0)
        return self._cache[key]

    def horizontal(self, cfg: FloorPlanConfig) -> tuple[np.ndarray, np.ndarray]:
        """(H,) centroid heights (m) and (H,) areas (m^2) of the horizontal faces."""
        m = self.horizontal_mask(cfg)
        return self.tri[m][:, :, 2].mean(1), self.area[m]


def _px(metres: float, res: float) -> int:
    return max(1, int(round(metres / res)))


def _odd_px(metres: float, res: float) -> int:
    n = _px(metres, res)
    return n if n % 2 else n + 1


def _area_px(m2: float, res: float) -> int:
    return int(round(m2 / (res * res)))
