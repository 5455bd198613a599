"""How good is a floor plan? Accuracy against a generated scene's ground truth (supp. A).

A generated apartment knows its true walls (polygons, world frame, metres),
doors and floor heights, so a plan made by Algorithm A1
(`floverse_lite.geometry.floorplan`) can be scored:

- wall recall: share of the true wall outlines within `tol` (10 cm) of a plan wall;
- wall precision: share of plan wall pixels within `tol` of a true wall (or of
  furniture the cut plane crosses, which rightly shows in a plan);
- doors open: share of door openings a path can still cross;
- wall growth: how far plan walls reach beyond the true ones (the paper's
  pixel closing thickens walls; the kit's defaults do not);
- floor height error.

`python -m floverse_lite.bench floorplan` runs these over 50 apartments.
"""
from __future__ import annotations

import numpy as np

from ..errors import SceneError
from .floorplan import FloorPlan
from .grid import GridFrame


def plan_accuracy(floor_plan: FloorPlan, scene, tol: float = 0.10, furniture: bool = True) -> dict:
    """A plan against a generated scene's ground truth (walls, doors, levels, objects).

    The plan's level is matched to the nearest of `scene.levels`. Returns
    - wall_recall: share of the true wall boundary (polygon outlines sampled every 1 cm) within
      `tol` m of a plan wall pixel (distance between pixel centres, from a distance transform);
    - wall_precision: share of plan wall pixels whose centre is within `tol` m of a true wall
      footprint or (when `furniture`) of an object footprint that the cut plane crosses (furniture
      taller than the cut is rightly in the plan); with furniture=False, furniture counts as noise;
    - doors_open: share of door openings with a 4-connected free path across the wall through the
      opening (door rectangle: width along the wall, thickness + 0.3 m across); n_doors;
    - wall_growth: how far plan walls reach beyond the true walls and tall furniture: the 95th
      percentile of the distance (m) from plan wall pixels to them (about 0 when walls stay put);
    - floor_height_error: |floor_plan.level_height - true level height|, m.
    """
    if not scene.levels or not scene.walls:
        raise SceneError(f"scene {scene.name!r} has no ground-truth levels/walls; plan_accuracy needs a "
                         "generated scene (floverse_lite.geometry.scenes.generate_apartment)")
    gt = int(np.argmin(np.abs(np.asarray(scene.levels) - floor_plan.level_height)))
    walls = [np.asarray(w["polygon"], float) for w in scene.walls if int(w.get("level", 0)) == gt]
    cut_z = scene.levels[gt] + floor_plan.cut_height
    tall = [o.footprint() for o in scene.objects if furniture and o.level == gt
            and o.center[2] - o.size[2] / 2 <= cut_z <= o.center[2] + o.size[2] / 2]
    doors = [d for d in scene.doors if int(d.get("level", 0)) == gt]
    return {"wall_recall": wall_recall(floor_plan, walls, tol),
            "wall_precision": wall_precision(floor_plan, walls + tall, tol),
            "doors_open": doors_open(floor_plan, doors), "n_doors": len(doors),
            "wall_growth": wall_growth(floor_plan, walls + tall),
            "floor_height_error": abs(float(floor_plan.level_height) - float(scene.levels[gt]))}


def wall_recall(floor_plan: FloorPlan, polygons: list[np.ndarray], tol: float = 0.10, step: float = 0.01) -> float:
    """Share of the polygons' outlines (world, m, sampled every `step` m) within `tol` m of a plan wall pixel."""
    from scipy.ndimage import distance_transform_edt

    pts = np.concatenate([_outline_points(p, step) for p in polygons])   # (N, 2) world, m
    dist = distance_transform_edt(~floor_plan.walls) * floor_plan.resolution  # (H, W) m to the nearest wall pixel
    rc = floor_plan.frame.world_to_index(pts)
    ok = floor_plan.frame.contains(rc)
    d = np.full(len(pts), np.inf)
    d[ok] = dist[rc[ok, 0], rc[ok, 1]]
    return float((d <= tol).mean())


def wall_precision(floor_plan: FloorPlan, polygons: list[np.ndarray], tol: float = 0.10) -> float:
    """Share of plan wall pixels whose centre is within `tol` m of one of `polygons` (world, m)."""
    walls = floor_plan.walls
    if not walls.any():
        return 0.0
    return float(_near_mask(floor_plan.frame, polygons, tol)[walls].mean())


def wall_growth(floor_plan: FloorPlan, polygons: list[np.ndarray], q: float = 95.0) -> float:
    """The `q`-th percentile of the distance (m) from plan wall pixels to `polygons` (world, m).

    Measured on the plan's grid: the polygons are filled (pixel centres inside) and a distance
    transform gives, for each wall pixel, the distance to the nearest filled pixel centre.
    """
    import cv2
    from scipy.ndimage import distance_transform_edt

    if not floor_plan.walls.any():
        return float("nan")
    truth = np.zeros(floor_plan.frame.shape, np.uint8)
    shift = 4
    polys = [np.round((floor_plan.world_to_pixel(p)[:, ::-1] - 0.5) * (1 << shift)).astype(np.int32) for p in polygons]
    cv2.fillPoly(truth, polys, 1, cv2.LINE_8, shift)
    dist = distance_transform_edt(truth == 0) * floor_plan.resolution  # (H, W) m to the nearest true pixel
    return float(np.percentile(dist[floor_plan.walls], q))


def doors_open(floor_plan: FloorPlan, doors: list[dict], margin: float = 0.15) -> float:
    """Share of `doors` (scene.doors entries) whose opening the plan leaves passable (nan if none).

    For each door, the pixels whose centres lie in the rectangle of the opening (width along the
    wall, wall thickness + 2 * `margin` across) are taken; the door is open when one 4-connected
    free component in it reaches both sides (beyond the wall faces).
    """
    from scipy.ndimage import label

    if not doors:
        return float("nan")
    free = ~floor_plan.walls
    n_open = 0
    for d in doors:
        c = np.asarray(d["center"], float)
        along = np.array([1.0, 0.0]) if d["axis"] == "x" else np.array([0.0, 1.0])
        across = np.array([-along[1], along[0]])
        half_w, half_t = d["width"] / 2, d["thickness"] / 2 + margin
        r = np.hypot(half_w, half_t)
        lo, hi = floor_plan.frame.world_to_index(c + [-r, r]), floor_plan.frame.world_to_index(c + [r, -r])
        r0, c0 = np.maximum(lo, 0)
        r1, c1 = np.minimum(hi + 1, floor_plan.frame.shape)
        if r1 <= r0 or c1 <= c0:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        xy = floor_plan.frame.index_to_world(np.stack([rr, cc], -1)) - c  # (h, w, 2) offsets from the door, m
        u, v = xy @ along, xy @ across
        inside = (np.abs(u) <= half_w) & (np.abs(v) <= half_t)
        lab, _ = label(free[r0:r1, c0:c1] & inside)
        side_a = np.unique(lab[inside & (v < -d["thickness"] / 2 - margin / 2)])
        side_b = np.unique(lab[inside & (v > d["thickness"] / 2 + margin / 2)])
        n_open += bool(np.intersect1d(side_a[side_a > 0], side_b[side_b > 0]).size)
    return n_open / len(doors)


def _outline_points(poly: np.ndarray, step: float) -> np.ndarray:
    a, b = poly, np.roll(poly, -1, axis=0)
    out = []
    for p, q in zip(a, b):
        n = max(1, int(np.ceil(np.linalg.norm(q - p) / step)))
        out.append(p + (q - p) * (np.arange(n) / n)[:, None])
    return np.concatenate(out)


def _near_mask(frame: GridFrame, polygons: list[np.ndarray], tol: float) -> np.ndarray:
    """(H, W) bool: pixel centre within `tol` m of (or inside) one of `polygons` ((K, 2) world, m).

    Exact point-to-polygon distances, computed only in each polygon's window of the grid.
    """
    from matplotlib.path import Path as MplPath

    near = np.zeros(frame.shape, bool)
    for poly in polygons:
        (r0, c0), (r1, c1) = frame.world_to_index([[poly[:, 0].min() - tol, poly[:, 1].max() + tol],
                                                    [poly[:, 0].max() + tol, poly[:, 1].min() - tol]])
        r0, c0 = max(r0, 0), max(c0, 0)
        r1, c1 = min(r1 + 1, frame.shape[0]), min(c1 + 1, frame.shape[1])
        if r1 <= r0 or c1 <= c0:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        p = frame.index_to_world(np.stack([rr.ravel(), cc.ravel()], -1))  # (n, 2) pixel centres, m
        a, ab = poly, np.roll(poly, -1, axis=0) - poly                # (K, 2) edges a -> a + ab
        t = np.clip(((p[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)  # (n, K)
        d = np.linalg.norm(p[:, None] - (a + t[..., None] * ab), axis=-1).min(1)
        hit = (d <= tol) | MplPath(poly).contains_points(p)
        near[r0:r1, c0:c1] |= hit.reshape(rr.shape)
    return near
