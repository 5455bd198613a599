"""Navigable maps: where an agent of a given radius can stand on one level (paper supp. B).

The paper projects "3D mesh faces within a selected height range onto the
ground plane", marks them occupied, and sets the range to 0.3-2.0 m above the
floor: lower faces are floor noise (rugs, skirting, thresholds), higher ones are
door frames and overhangs that would cut doorways shut. The kit does that in
five steps a student can follow:

1. **Band faces**: every face whose height range meets the open band
   (floor + 0.3, floor + 2.0) m, floor = the floor's own surface near the level height (`floor_surface`), clipped to the band (only the part of a
   slanted face inside the band blocks; vertical faces are unchanged).
2. **Projection, one triangle at a time**: each clipped face is drawn into a
   top-down raster (1 cm/px in the paper) as its filled 2-D triangle *and* its
   outline. Filling each triangle on its own means overlapping triangles never
   cancel (no even-odd holes); drawing outlines means a vertical wall, whose
   projection is a line with no area, still marks its pixels.
3. **Floor support** (a kit addition): a pixel is walkable only if a
   near-horizontal face lies under it at floor level, so the space outside the
   building and holes in the floor (stairwells) are not navigable.
4. **Erosion by the agent radius** (0.18 m by default): a pixel is navigable
   when every non-walkable pixel centre is farther than the radius from its
   centre (an exact Euclidean distance transform).
5. **Connected regions** (8-connected): keep the largest, all, or the one
   containing a given world point.

Frames: rasters use `floverse_lite.geometry.grid.GridFrame` (pixel (r, c) covers world
x in [ox + c*res, ...), rows along -y); masks are (H, W) bool arrays; world
positions are (x, y) in metres; heights are world z in metres.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .. import validate
from ..errors import FloorPlanError, MeshError
from .grid import GridFrame, load_raster, save_raster

RAW_OCCUPIED, RAW_NO_FLOOR, RAW_WALKABLE = 0, 128, 255  # pixel values of the saved un-eroded map


MAX_NAVMAP_PIXELS = 50_000_000    # a larger map is refused, as a floor plan is (a mesh in centimetres)
# The band is measured from the floor's own surface: the area-weighted median height of the near-horizontal
# faces within this many metres of the level height. Door lintels sit at exactly band_high (2.0 m doors)
# above the floor: measured from a level height a fraction of a millimetre too high (a floor plan's own
# estimate, 0.4 mm above the scene's level in one apartment), their sides entered the band, closed every
# doorway and cut whole rooms off the map (tests/test_navmap.py).
FLOOR_SNAP = 0.02                 # m


def _name(scene_or_mesh) -> str:
    return str(getattr(scene_or_mesh, "name", None) or type(scene_or_mesh).__name__)


@dataclass(frozen=True)
class NavMapConfig:
    """How a navigable map is built. Heights are metres above the level's floor."""

    band_low: float = 0.3          # m, faces must reach above this to block (paper: 0.3)
    band_high: float = 2.0         # m, faces must reach below this to block (paper: 2.0)
    resolution: float = 0.01       # m per pixel (paper: 1 cm/px)
    agent_radius: float = 0.18     # m, erosion radius; 0 keeps the un-eroded free space
    clip_to_band: bool = True      # project only the part of each face inside the band
    require_floor: bool = True     # walkable needs a floor face under the pixel (kit addition)
    floor_below: float = 0.2       # m, floor faces may lie this far below the level height
    floor_min_normal_z: float = 0.7  # |n_z| of a face counted as floor (0.7: slopes up to ~45 deg)
    pad: float = 0.05              # m of margin around the mesh's xy bounds in the raster

    def __post_init__(self):
        for name in ("band_low", "band_high", "resolution", "agent_radius", "floor_below", "floor_min_normal_z",
                     "pad"):
            validate.finite(name, getattr(self, name))
        validate.finite("pad", self.pad, minimum=0.0)
        validate.finite("resolution", self.resolution, above=0.0)
        validate.finite("agent_radius", self.agent_radius, minimum=0.0)
        validate.finite("floor_below", self.floor_below, minimum=0.0)
        validate.finite("floor_min_normal_z", self.floor_min_normal_z, minimum=0.0, maximum=1.0)
        if not self.band_low < self.band_high:
            raise ValueError(f"NavMapConfig needs band_low < band_high (m above the floor), not "
                             f"band_low={self.band_low:g}, band_high={self.band_high:g}")

    @staticmethod
    def paper() -> "NavMapConfig":
        """The paper's numbers (supp. B): 0.3-2.0 m band at 1 cm/px; the rest are the kit's choices."""
        return NavMapConfig(band_low=0.3, band_high=2.0, resolution=0.01)


@dataclass
class NavMap:
    """A navigable map of one level.

    free: (H, W) bool, navigable pixels: the kept region(s) of the walkable space
        eroded by `agent_radius`.
    walkable: (H, W) bool, un-eroded free space (floor under it, nothing in the band).
    occupied: (H, W) bool, un-eroded projection of the band faces (obstacles only;
        pixels with no floor are neither occupied nor walkable).
    frame: pixel <-> world placement; level: level index; level_height: floor z, metres.

    A box whose top is above the band (a wall, a tall wardrobe) is projected as its
    outline only, so `walkable` has sealed pockets inside it; they are never part of
    the largest region, and erosion removes all but the widest (`keep="all"` shows them).
    """

    free: np.ndarray
    walkable: np.ndarray
    occupied: np.ndarray
    frame: GridFrame
    level: int
    level_height: float
    agent_radius: float
    config: NavMapConfig = field(default_factory=NavMapConfig)

    # ------------------------------------------------------------------ images and areas
    @property
    def image(self) -> np.ndarray:
        """(H, W) uint8: navigable 255, everything else 0 (the floor-plan convention)."""
        return np.where(self.free, 255, 0).astype(np.uint8)

    @property
    def pixel_area(self) -> float:
        """Area of one pixel, m^2."""
        return self.frame.resolution ** 2

    @property
    def free_area(self) -> float:
        """Navigable area, m^2."""
        return float(self.free.sum()) * self.pixel_area

    @property
    def walkable_area(self) -> float:
        """Un-eroded free area, m^2."""
        return float(self.walkable.sum()) * self.pixel_area

    @cached_property
    def clearance(self) -> np.ndarray:
        """(H, W) float32, metres from each pixel centre to the nearest non-walkable pixel centre (0 there)."""
        return np.sqrt(self._sq_dist_px).astype(np.float32) * np.float32(self.frame.resolution)

    @cached_property
    def _sq_dist_px(self) -> np.ndarray:
        """(H, W) int32 squared distances in pixels to the nearest non-walkable pixel centre (exact)."""
        return _sq_distance_to_false(self.walkable)

    def with_margin(self, margin: float) -> np.ndarray:
        """(H, W) bool: walkable pixels farther than `margin` metres from every non-walkable pixel
        centre (all regions; e.g. for a planner that keeps a different safety margin)."""
        r2 = (margin / self.frame.resolution) ** 2
        return self.walkable & (self._sq_dist_px > r2 + 1e-6)  # exactly `margin` away is not farther

    def regions(self) -> tuple[np.ndarray, np.ndarray]:
        """Connected navigable regions (8-connected), largest first.

        Returns labels (H, W) int32 (0 = not navigable, k = k-th largest region)
        and areas (K,) float64 in m^2, areas[k-1] for label k.
        """
        return _regions(self.free, self.pixel_area)

    # ------------------------------------------------------------------ queries in world coordinates
    def is_free(self, xy) -> np.ndarray:
        """(...,) bool: world (..., 2) points (metres) on navigable pixels (False off the raster)."""
        return _lookup(self.free, self.frame, xy, False)

    def distance_to_obstacle(self, xy) -> np.ndarray:
        """(...,) float: `clearance` (metres) at world (..., 2) points, 0 off the raster."""
        return _lookup(self.clearance, self.frame, xy, 0.0).astype(float)

    def sample_free(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 2) world (x, y), metres: uniform over the navigable area, drawn with `rng`."""
        rc = np.argwhere(self.free)
        if len(rc) == 0:
            raise FloorPlanError("this navigable map has no free pixel to sample from")
        pick = rc[rng.integers(0, len(rc), size=n)]
        jitter = rng.uniform(0.01, 0.99, size=(n, 2))  # stay strictly inside the pixel
        return self.frame.pixel_to_world(pick + jitter)

    # ------------------------------------------------------------------ save / load
    def save(self, png: str | os.PathLike) -> Path:
        """Write `png` (navigable 255, else 0) and `<stem>_raw.png` (walkable 255, no floor 128,
        occupied 0), each with its JSON frame file, atomically."""
        png = Path(png)
        meta = {"kind": "navmap", "level": int(self.level), "level_height": float(self.level_height),
                "agent_radius": float(self.agent_radius), "config": asdict(self.config)}
        save_raster(png, self.image, self.frame, **meta)
        raw = np.full(self.frame.shape, RAW_NO_FLOOR, np.uint8)
        raw[self.walkable] = RAW_WALKABLE
        raw[self.occupied] = RAW_OCCUPIED
        save_raster(_raw_path(png), raw, self.frame, kind="navmap_raw")
        return png

    @staticmethod
    def load(png: str | os.PathLike) -> "NavMap":
        """Read a map written by `NavMap.save`."""
        png = Path(png)
        img, frame, meta = load_raster(png)
        raw, raw_frame, _ = load_raster(_raw_path(png))
        if meta.get("kind") != "navmap" or raw_frame != frame or img.ndim != 2:
            raise FloorPlanError(f"{png} is not a navigable map saved by NavMap.save "
                                 f"(kind {meta.get('kind')!r}); rebuild it with navigable_map()")
        cfg = meta.get("config", {})
        config = NavMapConfig(**{k: v for k, v in cfg.items() if k in NavMapConfig.__dataclass_fields__})
        return NavMap(img > 127, raw == RAW_WALKABLE, raw == RAW_OCCUPIED, frame, int(meta["level"]),
                      float(meta["level_height"]), float(meta["agent_radius"]), config)


# ============================================================================ building a map


def navigable_map(scene_or_mesh, level: int = 0, config: NavMapConfig | None = None,
                  level_height: float | None = None, keep="largest",
                  frame: GridFrame | None = None) -> NavMap:
    """Build the navigable map of one level of a scene or mesh (supp. B).

    scene_or_mesh: a `floverse_lite.geometry.sceneio.Scene` or a `trimesh.Trimesh`/`trimesh.Scene`,
        world frame, metres, Z up.
    level: level index into `scene.levels` (or into `floorplan.estimate_levels` for a bare
        mesh); ignored for the height when `level_height` (floor z, metres) is given.
    keep: "largest" (the biggest connected region), "all", or a world (x, y) point whose
        region is kept.
    frame: the raster to draw into (default: the mesh's xy bounds plus `config.pad`, at
        `config.resolution`), e.g. a floor plan's frame so that both share pixels.
    """
    cfg = config or NavMapConfig()
    if isinstance(keep, str) and keep not in ("largest", "all"):          # refused before any work
        raise ValueError(f"keep must be 'largest', 'all' or a world (x, y) point, not {keep!r}"
                         f"{validate.did_you_mean(keep, ('largest', 'all'))}")
    tri = mesh_triangles(scene_or_mesh)                                    # (F, 3, 3) world, metres
    h = _level_height(scene_or_mesh, level, level_height)
    if frame is None:
        xy = tri[..., :2].reshape(-1, 2)
        frame = GridFrame.around(xy.min(0), xy.max(0), cfg.resolution, pad=cfg.pad)
    if frame.shape[0] * frame.shape[1] > MAX_NAVMAP_PIXELS:   # the same guard as the floor plan's
        x0, x1, y0, y1 = frame.extent
        raise FloorPlanError(f"the navigable map of mesh {_name(scene_or_mesh)!r} would span {x1 - x0:.0f} x "
                             f"{y1 - y0:.0f} m: {frame.shape[0]} x {frame.shape[1]} px at {frame.resolution} m/px "
                             "is too large; is the mesh in metres? (else set a coarser NavMapConfig.resolution)")

    # 1-2. faces meeting the open band, clipped to it, projected one triangle at a time
    zmin, zmax = _min3(tri[..., 2]), _max3(tri[..., 2])                 # (F,) metres
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    nz = np.abs(n[:, 2]) / np.maximum(norm, 1e-12)                       # (F,) |z| of the unit normal
    base = floor_surface(zmin, zmax, nz, norm / 2, h, cfg.floor_min_normal_z)   # the floor the band stands on
    lo, hi = base + cfg.band_low, base + cfg.band_high
    band = tri[(zmin < hi) & (zmax > lo)]                                # (B, 3, 3)
    band_xy = clip_to_slab(band, lo, hi) if cfg.clip_to_band else band[..., :2]
    occupied = rasterize_triangles(band_xy, frame)                       # (H, W) bool

    # 3. floor support: near-horizontal faces at floor level
    if cfg.require_floor:
        floor = (nz >= cfg.floor_min_normal_z) & (zmin >= base - cfg.floor_below) & (zmax <= lo)
        support = rasterize_triangles(tri[floor][..., :2], frame)
    else:
        support = np.ones(frame.shape, bool)
    walkable = support & ~occupied
    walkable[[0, -1], :] = False  # the world beyond the raster is unknown: never walkable
    walkable[:, [0, -1]] = False

    # 4. erosion by the agent radius, exact Euclidean distance in pixels
    nav = NavMap(walkable, walkable, occupied, frame, int(level), float(h), float(cfg.agent_radius), cfg)
    eroded = nav.with_margin(cfg.agent_radius)
    where = f"level {level} (floor z = {h:.2f} m)"
    if not eroded.any():
        raise FloorPlanError(f"{where} has no free space: {walkable.sum()} walkable pixels, none farther "
                             f"than agent_radius {cfg.agent_radius} m from an obstacle; check the level "
                             "height, the height band and whether the mesh has a floor there")

    # 5. connected regions
    nav.free = _keep_regions(eroded, keep, nav, where)
    return nav


def floor_surface(zmin, zmax, nz, area, level_height: float, min_normal_z: float = 0.7) -> float:
    """The height (m) of the floor surface at a level: the area-weighted median height of the near-horizontal
    faces (|n_z| >= min_normal_z) lying within FLOOR_SNAP of `level_height`; `level_height` when none do.

    zmin, zmax, nz, area: (F,) per face, world metres, |z| of the unit normal, m^2. A level height off by a
    few millimetres (an estimate) gives the same surface, so the same map.
    """
    z = 0.5 * (zmin + zmax)
    near = (nz >= min_normal_z) & (area > 0) & (np.abs(z - level_height) <= FLOOR_SNAP) & (zmax - zmin <= FLOOR_SNAP)
    if not near.any():
        return float(level_height)
    z, w = z[near], area[near]
    order = np.argsort(z, kind="stable")
    cum = np.cumsum(w[order])
    return float(z[order][np.searchsorted(cum, 0.5 * cum[-1])])


def mesh_triangles(scene_or_mesh) -> np.ndarray:
    """(F, 3, 3) float64 world triangle corners, metres, of a Scene, Trimesh or trimesh.Scene.

    Raises MeshError for an empty mesh or non-finite coordinates.
    """
    name = getattr(scene_or_mesh, "name", None) or type(scene_or_mesh).__name__
    if hasattr(scene_or_mesh, "parts"):                                 # sceneio.Scene
        v, f = scene_or_mesh.arrays() if scene_or_mesh.parts else (np.zeros((0, 3)), np.zeros((0, 3), np.int64))
        tri = v[f]
    elif hasattr(scene_or_mesh, "dump") and not hasattr(scene_or_mesh, "faces"):  # trimesh.Scene
        geoms = [g for g in scene_or_mesh.dump() if hasattr(g, "faces")]
        tri = np.concatenate([np.asarray(g.triangles, float) for g in geoms]) if geoms else np.zeros((0, 3, 3))
    elif hasattr(scene_or_mesh, "faces") and hasattr(scene_or_mesh, "vertices"):  # trimesh.Trimesh
        v, f = np.asarray(scene_or_mesh.vertices, float), np.asarray(scene_or_mesh.faces, np.int64)
        tri = v[f] if len(f) else np.zeros((0, 3, 3))
    else:
        raise MeshError(f"navigable_map needs a Scene or a trimesh mesh, not {type(scene_or_mesh).__name__}")
    if len(tri) == 0:
        raise MeshError(f"mesh {name!r} is empty (no triangles); nothing to build a map from")
    if not np.isfinite(tri).all():
        raise MeshError(f"mesh {name!r} has NaN or infinite vertex coordinates; repair it before "
                        "building a navigable map")
    return tri


def _level_height(scene_or_mesh, level: int, level_height: float | None) -> float:
    """Floor z (metres) of `level`: given, from `scene.levels`, or estimated from the mesh."""
    if level_height is not None:
        if not np.isfinite(level_height):
            raise FloorPlanError(f"level_height must be a finite height in metres, not {level_height}")
        return float(level_height)
    heights = list(getattr(scene_or_mesh, "levels", None) or [])
    source = "scene.levels"
    if not heights:
        from .floorplan import estimate_levels

        heights = [lv.height for lv in estimate_levels(scene_or_mesh)]
        source = "the levels estimated from the mesh"
    if not 0 <= level < len(heights):
        raise FloorPlanError(f"level {level} does not exist: {source} has {len(heights)} level(s) "
                             f"({', '.join(f'{x:.2f} m' for x in heights)}); use 0..{len(heights) - 1}")
    return float(heights[level])


def _keep_regions(eroded: np.ndarray, keep, nav: NavMap, where: str) -> np.ndarray:
    labels, areas = _regions(eroded, nav.pixel_area)
    if isinstance(keep, str) and keep == "all":
        return eroded
    if isinstance(keep, str) and keep == "largest":
        return labels == 1
    xy = np.asarray(keep, float).reshape(2)
    rc = nav.frame.world_to_index(xy)
    if not nav.frame.contains(rc):
        raise FloorPlanError(f"point ({xy[0]:.2f}, {xy[1]:.2f}) m asked for in keep= lies outside the map "
                             f"of {where} (x {nav.frame.extent[0]:.2f}..{nav.frame.extent[1]:.2f}, "
                             f"y {nav.frame.extent[2]:.2f}..{nav.frame.extent[3]:.2f} m)")
    r, c = rc
    if labels[r, c] == 0:
        why = ("lies in an obstacle" if nav.occupied[r, c] else
               "has no floor under it" if not nav.walkable[r, c] else
               f"is within agent_radius {nav.agent_radius} m of an obstacle")
        raise FloorPlanError(f"point ({xy[0]:.2f}, {xy[1]:.2f}) m asked for in keep= {why} on {where}; "
                             "pick a point in free space")
    return labels == labels[r, c]


def _regions(mask: np.ndarray, pixel_area: float) -> tuple[np.ndarray, np.ndarray]:
    """8-connected components of `mask`, relabelled 1..K by decreasing area (ties: first pixel)."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8,
                                                        ltype=cv2.CV_32S)
    px = stats[1:, cv2.CC_STAT_AREA].astype(np.int64)                    # (K,) pixels, label k+1
    order = np.argsort(-px, kind="stable")
    remap = np.zeros(n, np.int32)
    remap[order + 1] = np.arange(1, n, dtype=np.int32)
    return remap[lab], px[order] * pixel_area


def _sq_distance_to_false(mask: np.ndarray) -> np.ndarray:
    """(H, W) int32: squared pixels from each True pixel centre to the nearest False pixel centre.

    OpenCV's exact Euclidean transform returns float32 distances whose last bits vary from
    run to run; squared distances between pixel centres are integers, so rounding them
    makes the result exact and repeatable (erosion never flips a pixel between runs).
    """
    import cv2

    d = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.rint(d.astype(np.float64) ** 2).astype(np.int32)


def _lookup(grid: np.ndarray, frame: GridFrame, xy, outside):
    rc = frame.world_to_index(xy)
    inside = frame.contains(rc)
    out = np.full(rc.shape[:-1], outside, dtype=grid.dtype)
    out[inside] = grid[rc[inside][:, 0], rc[inside][:, 1]]
    return out


def _raw_path(png: Path) -> Path:
    return png.with_name(png.stem + "_raw.png")


# ============================================================================ geometry helpers


def clip_to_slab(tri: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Clip (N, 3, 3) world triangles to the slab lo <= z <= hi; return (M, 3, 2) xy triangles.

    Each clipped face is a convex polygon of up to 5 corners (Sutherland-Hodgman
    against two horizontal planes): walking the triangle's edges in order, keep
    each corner inside the slab and each point where an edge crosses z = lo or
    z = hi. Its projection is then fanned into triangles. A face with no area
    in the projection (a vertical wall) gives degenerate triangles, which
    `rasterize_triangles` still draws as lines.
    """
    z = tri[..., 2]
    inside = (_min3(z) >= lo) & (_max3(z) <= hi)
    whole, cut = tri[inside][..., :2], tri[~inside]                     # (A, 3, 2), (C, 3, 3)
    if len(cut) == 0:
        return whole
    a, b = cut, np.roll(cut, -1, axis=1)                                 # edges a -> b, (C, 3, 3)
    za, zb = a[..., 2], b[..., 2]
    dz = np.where(zb == za, np.inf, zb - za)
    slots, valid = [], []
    for k in range(3):  # per edge: its start corner, then crossings ordered along the edge
        t_lo, t_hi = (lo - za[:, k]) / dz[:, k], (hi - za[:, k]) / dz[:, k]
        t1, t2 = np.minimum(t_lo, t_hi), np.maximum(t_lo, t_hi)
        slots += [a[:, k, :2]] + [a[:, k, :2] + t[:, None] * (b[:, k, :2] - a[:, k, :2]) for t in (t1, t2)]
        valid += [(za[:, k] >= lo) & (za[:, k] <= hi), (t1 > 0) & (t1 < 1), (t2 > 0) & (t2 < 1)]
    pts, ok = np.stack(slots, 1), np.stack(valid, 1)                     # (C, 9, 2), (C, 9)
    order = np.argsort(~ok, axis=1, kind="stable")                       # valid corners first, in order
    pts = np.take_along_axis(pts, order[..., None], axis=1)
    n = ok.sum(1)                                                        # (C,) corners, 1..5
    fans = []
    for k in range(1, 4):  # fan triangles (p0, pk, pk+1); short polygons repeat their last corner
        i1, i2 = np.minimum(k, n - 1), np.minimum(k + 1, n - 1)
        use = ((n > k + 1) | ((k == 1) & (n <= 2))) & (n >= 1)
        rows = np.nonzero(use)[0]
        fans.append(np.stack([pts[rows, 0], pts[rows, i1[rows]], pts[rows, i2[rows]]], 1))
    return np.concatenate([whole] + fans)


def rasterize_triangles(tri_xy: np.ndarray, frame: GridFrame, big: int = 1024) -> np.ndarray:
    """Mark every pixel a 2-D triangle touches: (N, 3, 2) world xy, metres -> (H, W) bool.

    Each triangle is drawn on its own, so overlaps never cancel: its outline as
    a 4-connected line (OpenCV LINE_4; a degenerate triangle such as a vertical
    wall's projection is just this line) and its interior as the pixels whose
    centres lie inside it. Interiors of triangles spanning at most `big`
    candidate pixels are tested all at once in NumPy; larger ones (few) are
    filled one by one with `cv2.fillConvexPoly`.
    """
    import cv2

    H, W = frame.shape
    mask = np.zeros((H, W), np.uint8)
    if len(tri_xy) == 0:
        return mask.astype(bool)
    rc = frame.world_to_pixel(tri_xy)                                    # (N, 3, 2) continuous (row, col)
    # OpenCV points are (x = col, y = row) with pixel centres on integers; 8 fractional bits
    SHIFT = 8
    cvpts = np.round((rc[..., ::-1] - 0.5) * (1 << SHIFT)).astype(np.int32)  # (N, 3, 2)
    cv2.polylines(mask, cvpts, True, 1, 1, cv2.LINE_4, SHIFT)

    # interiors: candidate pixels are those whose centres fall in the triangle's bounding box
    lo = np.ceil(_min3(rc) - 0.5).astype(np.int64)                       # (N, 2) first row, col
    hi = np.floor(_max3(rc) - 0.5).astype(np.int64)                      # (N, 2) last row, col
    lo, hi = np.maximum(lo, 0), np.minimum(hi, [H - 1, W - 1])
    size = np.clip(hi - lo + 1, 0, None)                                 # (N, 2) rows, cols
    count = size[:, 0] * size[:, 1]
    e1, e2 = rc[:, 1] - rc[:, 0], rc[:, 2] - rc[:, 0]
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]                    # twice the signed area, px^2
    has = (count > 0) & (np.abs(area2) > 1e-9)
    for i in np.nonzero(has & (count > big))[0]:
        cv2.fillConvexPoly(mask, cvpts[i], 1, cv2.LINE_8, SHIFT)
    small = np.nonzero(has & (count <= big))[0]
    if len(small):
        _fill_small(mask, rc[small], lo[small], size[small], np.sign(area2[small]))
    return mask.astype(bool)


def _min3(a: np.ndarray) -> np.ndarray:
    """Minimum over axis 1 of length 3 (faster than a strided `.min(1)` on big arrays)."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _max3(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _fill_small(mask, rc, lo, size, sign, chunk: int = 1 << 22) -> None:
    """Set pixels of `mask` whose centres lie inside (closed) triangles rc (N, 3, 2), pixel coords."""
    count = size[:, 0] * size[:, 1]
    # edge functions: w_k(p) = cross(v_{k+1} - v_k, p - v_k) * sign >= 0 inside, as A*row + B*col + C
    v0, v1 = rc, np.roll(rc, -1, axis=1)                                 # (N, 3, 2)
    d = (v1 - v0) * sign[:, None, None]
    A, B = -d[..., 1], d[..., 0]                                         # (N, 3)
    C = -(A * v0[..., 0] + B * v0[..., 1])
    eps = 1e-9 * (np.abs(A) + np.abs(B))
    start, W = 0, mask.shape[1]
    flat = mask.reshape(-1)
    ends = np.cumsum(count)
    while start < len(count):  # chunks of about `chunk` candidate pixels bound the memory
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + chunk, side="right"))
        stop = max(stop, start + 1)
        cnt = count[start:stop]
        idx = np.repeat(np.arange(start, stop), cnt)                    # (P,) triangle of each candidate
        j = np.arange(len(idx)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        nc = size[idx, 1]
        r = lo[idx, 0] + j // nc
        c = lo[idx, 1] + j % nc
        pr, pc = r + 0.5, c + 0.5
        inside = np.ones(len(idx), bool)
        for k in range(3):
            inside &= A[idx, k] * pr + B[idx, k] * pc + C[idx, k] >= -eps[idx, k]
        flat[r[inside] * W + c[inside]] = 1
        start = stop
