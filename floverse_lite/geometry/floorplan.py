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

Steps 2 and 3 live in `geometry.meshslice` (with the mesh input, `MeshFaces`).
`floverse_lite.geometry.plan_accuracy` measures a plan against a generated
scene's ground-truth walls and doors.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import validate
from ..errors import FloorPlanError
from .grid import GridFrame, load_raster, save_raster
from .meshslice import MeshFaces as _Geometry
from .meshslice import segment_length_in_box, cut_segments, trace_contours  # noqa: F401 (this module's API)

FLOOR_PLAN_FORMAT = "floverse-lite-floorplan/1"
MAX_PLAN_PIXELS = 50_000_000      # a larger plan is refused (a mesh in centimetres, or a city block)
MAX_COVERAGE_CELLS = 1_000_000    # the free-above raster coarsens its cells to keep its grid and its
#                                   (face, cell) pairs under this many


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
    line_width: float = 0.075         # m, thickness the contours are drawn with (>= median window - 1 px,
    #                                   so that the first median keeps the lines)
    # -- post-processing (Alg. A1 lines 9-11, supp. A)
    median_size: float = 0.075        # m, window of the first median denoise (odd px)
    kernel_length: float = 0.125      # m, length k of the k x 1 and 1 x k closing kernels (odd px); each
    #                                   iteration grows walls by (k - 1) / 2 px per side
    dilate_iterations: int = 3        # dilations with both kernels: 3 x 2 px = 0.15 m per side at 2.5 cm,
    #                                   closing gaps under 0.3 m (hollow wall sections); doors are >= 0.8 m
    erode_iterations: int = 3         # erosions with both kernels (as many as dilations: a true closing,
    #                                   so walls end where they were)
    min_wall_area: float = 0.0625     # m^2, wall components smaller than this are removed
    max_hole_area: float = 0.25       # m^2, free holes smaller than this (enclosed by walls) are filled
    final_median_size: float = 0.075  # m, window of the final median denoise (odd px)

    def __post_init__(self):
        validate.finite("horizontal_tol_deg", self.horizontal_tol_deg, minimum=0.0, maximum=90.0)
        for name in ("height_bin", "cluster_radius", "coverage_cell", "resolution", "line_width"):
            validate.finite(name, getattr(self, name), above=0.0)
        for name in ("headroom", "min_level_area", "min_level_gap", "min_wall_length", "cut_height", "pad",
                     "median_size", "kernel_length", "min_wall_area", "max_hole_area", "final_median_size"):
            validate.finite(name, getattr(self, name), minimum=0.0)
        for name in ("min_free_fraction", "min_level_fraction"):
            validate.finite(name, getattr(self, name), minimum=0.0, maximum=1.0)
        validate.positive_int("max_clusters", self.max_clusters)
        for name in ("dilate_iterations", "erode_iterations"):
            validate.positive_int(name, getattr(self, name), minimum=0)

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
        r = self.resolution
        return {"line_width": _px(self.line_width, r), "median": _odd_px(self.median_size, r),
                "kernel": _odd_px(self.kernel_length, r), "dilate": self.dilate_iterations,
                "erode": self.erode_iterations, "min_wall": _area_px(self.min_wall_area, r),
                "max_hole": _area_px(self.max_hole_area, r), "final_median": _odd_px(self.final_median_size, r)}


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
    height + cut_height over the footprint's box (only measured when free_area > 0, else 0); floor_like: passed both floor tests (free above,
    walls at the cut); `estimate_levels` keeps the best supported of these at least `min_level_gap`
    apart (so a table top can be floor-like without becoming a level).
    """

    height: float
    area: float
    footprint: float
    free_area: float
    wall_length: float
    floor_like: bool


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
    floors = sorted((c for c in clusters if c.floor_like), key=lambda c: -c.free_area)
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
        wall = segment_length_in_box(cut_segments(geo, h + cfg.cut_height), box) if free_area > 0 else 0.0
        floor_like = (free_area >= cfg.min_free_fraction * footprint and free_area >= cfg.min_level_area
                    and wall >= cfg.min_wall_length)
        out.append(HeightCluster(round(h, 6), float(area[idx].sum()), footprint, free_area, wall, bool(floor_like)))
    return out


def _histogram(z, area, bin_size, edges=None):
    if edges is None:
        lo = np.floor(z.min() / bin_size) * bin_size
        n = max(1, int(np.ceil((z.max() - lo) / bin_size)) + 1)
        edges = lo + bin_size * np.arange(n + 1)
    hist, _ = np.histogram(z, bins=edges, weights=area)
    return edges, hist


def _why_no_floor(clusters: list[HeightCluster], cfg: FloorPlanConfig) -> str:
    roomy = [c for c in clusters if c.free_area >= cfg.min_free_fraction * c.footprint
             and c.free_area >= cfg.min_level_area]
    if roomy:
        best = max(roomy, key=lambda c: c.free_area)
        return (f"no walls cross z = floor + {cfg.cut_height} m over any horizontal surface with free space "
                f"above (the largest, at z = {best.height:.2f} m, has {best.wall_length:.2f} m of cut, need "
                f"{cfg.min_wall_length} m); a plan needs walls at the cut height (FloorPlanConfig.cut_height)")
    best = max(clusters, key=lambda c: c.area)
    return (f"no horizontal surface has {cfg.headroom} m free above most of it (the largest, at z = "
            f"{best.height:.2f} m with {best.area:.1f} m^2, has {best.free_area:.1f} m^2 free; need >= "
            f"{cfg.min_level_area} m^2 and {cfg.min_free_fraction:.0%} of its footprint)")


class _Coverage:
    """Coarse top-down raster of horizontal faces, to ask 'is anything just above this floor?'."""

    def __init__(self, geo: "_Geometry", cfg: FloorPlanConfig):
        tri = geo.tri[geo.horizontal_mask(cfg)]                      # (H, 3, 3) world, m
        self.z = tri[:, :, 2].mean(1)                                # (H,) centroid heights, m
        lo, hi = geo.vertices[:, :2].min(0), geo.vertices[:, :2].max(0)
        boxes = np.prod(tri[:, :, :2].max(1) - tri[:, :, :2].min(1), axis=1).sum()  # m^2, all face boxes
        # coarser cells for huge meshes, so that the grid and the (face, cell) pairs stay small
        self.cell = max(cfg.coverage_cell, float(np.sqrt(max(np.prod(hi - lo), boxes) / MAX_COVERAGE_CELLS)))
        self.headroom, self.eps = cfg.headroom, cfg.cluster_radius
        self.frame = GridFrame.around(lo, hi, self.cell, self.cell)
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


# ----------------------------------------------------------------------------- 4. raster


def level_frame(mesh_or_scene, level: Level, levels: list[Level], config: FloorPlanConfig | None = None) -> GridFrame:
    """The plan frame of `level`: xy bounds of the faces between its floor and the next floor, plus `pad`."""
    cfg = config or FloorPlanConfig()
    geo = _Geometry.of(mesh_or_scene)
    above = [lv.height for lv in levels if lv.height > level.height]
    top = min(above) - cfg.cluster_radius if above else np.inf
    zc = geo.tri[:, :, 2].mean(1)
    sel = (zc >= level.height - cfg.cluster_radius) & (zc < top)
    xy = geo.tri[sel][:, :, :2].reshape(-1, 2)
    frame = GridFrame.around(xy.min(0), xy.max(0), cfg.resolution, cfg.pad)
    if frame.shape[0] * frame.shape[1] > MAX_PLAN_PIXELS:
        w, h = xy.max(0) - xy.min(0)
        raise FloorPlanError(f"level {level.index} of mesh {geo.name!r} spans {w:.0f} x {h:.0f} m: a plan of "
                             f"{frame.shape[0]} x {frame.shape[1]} px at {cfg.resolution} m/px is too large; is the "
                             "mesh in metres? (else set a coarser FloorPlanConfig.resolution)")
    return frame


def rasterize(contours: list[np.ndarray], frame: GridFrame, line_px: int = 1) -> np.ndarray:
    """Draw polylines (world (x, y), m) on `frame`: (H, W) uint8, lines 0 on 255 (Alg. A1 line 8)."""
    import cv2

    img = np.full(frame.shape, 255, np.uint8)
    shift = 4  # cv2 sub-pixel bits: points in 1/16 px
    # cv2 puts pixel centres at integers, the grid at (r + 0.5, c + 0.5): subtract half a pixel.
    polys = [np.round((frame.world_to_pixel(c)[:, ::-1] - 0.5) * (1 << shift)).astype(np.int32) for c in contours]
    if polys:
        cv2.polylines(img, polys, False, 0, int(line_px), cv2.LINE_8, shift)
    return img


# ----------------------------------------------------------------------------- 5. post-processing


def post_process(raw: np.ndarray, config: FloorPlanConfig | None = None) -> dict[str, np.ndarray]:
    """Supp. A post-processing of a raw plan (H, W) uint8 walls 0; returns every stage, in order.

    Keys: raw, denoised (median), dilated (walls grown `dilate_iterations` times with k x 1 then
    1 x k kernels), closed (then eroded `erode_iterations` times), cleaned (wall components under
    `min_wall_area` removed), filled (free holes under `max_hole_area` that do not touch the border
    become wall), final (median). Every image is (H, W) uint8, walls 0, else 255.
    """
    import cv2

    cfg = config or FloorPlanConfig()
    px = cfg.pixels()
    st = {"raw": raw, "denoised": cv2.medianBlur(raw, px["median"])}
    wall = (st["denoised"] == 0).astype(np.uint8)                    # (H, W) 1 = wall, for OpenCV
    kx, ky = np.ones((1, px["kernel"]), np.uint8), np.ones((px["kernel"], 1), np.uint8)
    if px["dilate"]:
        wall = cv2.dilate(cv2.dilate(wall, kx, iterations=px["dilate"]), ky, iterations=px["dilate"])
    st["dilated"] = _image(wall)
    if px["erode"]:
        wall = cv2.erode(cv2.erode(wall, kx, iterations=px["erode"]), ky, iterations=px["erode"])
    st["closed"] = _image(wall)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(wall, connectivity=8)
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < px["min_wall"])
    wall[np.isin(lab, small[small > 0])] = 0
    st["cleaned"] = _image(wall)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(1 - wall, connectivity=4)
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    holes = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < px["max_hole"])
    holes = holes[(holes > 0) & ~np.isin(holes, border)]
    wall[np.isin(lab, holes)] = 1
    st["filled"] = _image(wall)
    st["final"] = cv2.medianBlur(st["filled"], px["final_median"])
    return st


def _image(wall: np.ndarray) -> np.ndarray:
    return np.where(wall > 0, 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """A floor plan: `image` (H, W) uint8, walls 0, everything else 255, on `frame`.

    frame.resolution: metres per pixel; frame.origin: world (x, y) of the outer corner of pixel
    row 0, column 0; columns run along +x, rows along -y (north up). level_height: the floor's
    world z (m); cut_height: metres above it where the mesh was sliced.
    """

    image: np.ndarray
    frame: GridFrame
    level: int
    level_height: float
    cut_height: float
    name: str = ""

    @property
    def resolution(self) -> float:
        """Metres per pixel (`frame.resolution`)."""
        return self.frame.resolution

    @property
    def origin(self) -> tuple[float, float]:
        """World (x, y), metres, of the outer corner of pixel (0, 0) (`frame.origin`)."""
        return self.frame.origin

    @property
    def walls(self) -> np.ndarray:
        """(H, W) bool, True on wall pixels."""
        return self.image == 0

    def world_to_pixel(self, xy) -> np.ndarray:
        """(..., 2) world (x, y), m -> (..., 2) continuous pixel (row, col); pixel centres at +0.5."""
        return self.frame.world_to_pixel(xy)

    def pixel_to_world(self, rc) -> np.ndarray:
        """(..., 2) continuous pixel (row, col) -> (..., 2) world (x, y), m; exact inverse of world_to_pixel."""
        return self.frame.pixel_to_world(rc)

    def save(self, png: str | os.PathLike) -> Path:
        """Write `png` and a JSON beside it (resolution, origin, shape, level, level_height, cut_height)."""
        png = Path(png)
        save_raster(png, self.image, self.frame, format=FLOOR_PLAN_FORMAT, level=int(self.level),
                    level_height=float(self.level_height), cut_height=float(self.cut_height), name=self.name)
        return png

    @staticmethod
    def load(png: str | os.PathLike) -> "FloorPlan":
        """Read a plan written by `save`; raises FloorPlanError when the JSON lacks level_height."""
        img, frame, meta = load_raster(png)
        if "level_height" not in meta or img.ndim != 2:
            raise FloorPlanError(f"{png} is not a floor plan: its JSON needs level_height and the PNG one channel")
        return FloorPlan(img, frame, int(meta.get("level", 0)), float(meta["level_height"]),
                         float(meta.get("cut_height", np.nan)), str(meta.get("name", "")))


@dataclass(eq=False)
class FloorPlanStages:
    """Every intermediate result of Algorithm A1 for one level, for teaching.

    histogram: (bin edges (B+1,) m, areas (B,) m^2); clusters: all examined height clusters;
    levels: the estimated levels; level: the one planned; segments: (S, 2, 2) cut segments, world
    (x, y), m; contours: list of (K, 2) polylines, world, m; images: post_process stages, each
    (H, W) uint8 walls 0 (raw ... final); floor_plan: the result.
    """

    histogram: tuple[np.ndarray, np.ndarray]
    clusters: list[HeightCluster]
    levels: list[Level]
    level: Level
    segments: np.ndarray
    contours: list[np.ndarray]
    images: dict[str, np.ndarray]
    floor_plan: FloorPlan


def floor_plan_stages(scene_or_mesh, level: int = 0, config: FloorPlanConfig | None = None) -> FloorPlanStages:
    """Run Algorithm A1 for one level (0 the lowest) and keep every stage (see `FloorPlanStages`)."""
    cfg = config or FloorPlanConfig()
    geo = _Geometry.of(scene_or_mesh)
    levels, clusters = _levels(geo, cfg)
    return _stages(geo, levels, clusters, level, cfg)


def floor_plan(scene_or_mesh, level: int = 0, config: FloorPlanConfig | None = None) -> FloorPlan:
    """The floor plan of one level (0 the lowest) of a `Scene`, trimesh or (vertices, faces)."""
    return floor_plan_stages(scene_or_mesh, level, config).floor_plan


def floor_plans(scene_or_mesh, config: FloorPlanConfig | None = None) -> list[FloorPlan]:
    """One floor plan per estimated level, lowest first."""
    cfg = config or FloorPlanConfig()
    geo = _Geometry.of(scene_or_mesh)
    levels, clusters = _levels(geo, cfg)
    return [_stages(geo, levels, clusters, lv.index, cfg).floor_plan for lv in levels]


def _stages(geo, levels, clusters, index, cfg) -> FloorPlanStages:
    if not isinstance(index, (int, np.integer)) or not 0 <= index < len(levels):
        avail = ", ".join(f"{lv.index} (z = {lv.height:.2f} m)" for lv in levels)
        raise FloorPlanError(f"mesh {geo.name!r} has no level {index!r}; its levels are {avail}")
    lv = levels[index]
    seg = cut_segments(geo, lv.height + cfg.cut_height)              # (S, 2, 2) world, m
    contours = trace_contours(seg)
    frame = level_frame(geo, lv, levels, cfg)
    images = post_process(rasterize(contours, frame, cfg.pixels()["line_width"]), cfg)
    if not (images["final"] == 0).any():
        import warnings

        warnings.warn(f"floor plan of {geo.name!r} level {index} has no wall pixels left after post-processing "
                      f"({len(seg)} cut segments at z = {lv.height + cfg.cut_height:.2f} m)", stacklevel=3)
    plan = FloorPlan(images["final"], frame, int(index), float(lv.height), float(cfg.cut_height), geo.name)
    z, area = geo.horizontal(cfg)
    return FloorPlanStages(_histogram(z, area, cfg.height_bin), clusters, levels, lv, seg, contours, images, plan)


def _px(metres: float, res: float) -> int:
    return max(1, int(round(metres / res)))


def _odd_px(metres: float, res: float) -> int:
    n = _px(metres, res)
    return n if n % 2 else n + 1


def _area_px(m2: float, res: float) -> int:
    return int(round(m2 / (res * res)))
