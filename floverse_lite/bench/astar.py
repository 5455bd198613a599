"""Benchmark: A* queries across the real house at the kit's planning resolution (paper §3.3).

Target: one start-to-goal query across the house (the two free cells farthest
apart along x) in under 50 ms on a laptop CPU. Prints the planning grid, the
query time (best and median of repeats) and, for context, the time of random
queries at least 5 m apart (the paper's minimum start-goal distance). The
navigable map comes from `floverse_lite.navmap.navigable_map` (1 cm/px, eroded
by the agent radius) and is downsampled to the planning cell (5 cm).

Run: python -m floverse_lite.bench astar [--cell 0.05] [--repeats 5] [--queries 100]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..astar import PLANNING_CELL, downsample_free, plan_path
from ..grid import GridFrame

HOUSE = Path(__file__).resolve().parents[2].parent / "shared" / "scenes" / "aws_small_house"


def house_free_map(scene, resolution: float = 0.05, band=(0.3, 2.0)):
    """(free (H, W) bool, GridFrame, where it came from): the house's navigable map, from navmap.py when present.

    Fallback (until floverse_lite.navmap exists): faces whose height range meets
    `band` (metres above the floor at z = 0, supp. B) are projected and filled
    as obstacles at `resolution`; free = the largest 4-connected free region.
    """
    try:
        from ..navmap import navigable_map
    except ImportError:
        navigable_map = None
    if navigable_map is not None:
        nav = navigable_map(scene, level=0)
        return np.asarray(nav.free, bool), nav.frame, "floverse_lite.navmap.navigable_map"
    import cv2
    from scipy import ndimage

    mesh = scene.mesh()
    lo, hi = scene.bounds()
    frame = GridFrame.around(lo[:2], hi[:2], resolution, pad=0.1)
    tri = mesh.vertices[mesh.faces]                      # (F, 3, 3) world
    z = tri[:, :, 2]
    keep = (z.max(1) >= band[0]) & (z.min(1) <= band[1])
    rc = frame.world_to_pixel(tri[keep, :, :2])          # (F', 3, 2) continuous row, col
    pts = np.round(rc[..., ::-1] * 16).astype(np.int32)  # (F', 3, 2) col, row with 4 fractional bits
    occ = np.zeros(frame.shape, np.uint8)
    cv2.fillPoly(occ, list(pts), 1, lineType=cv2.LINE_8, shift=4)
    labels, n = ndimage.label(occ == 0)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == sizes.argmax(), frame, f"built here from mesh faces in {band} m at {resolution} m"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="floverse_lite.bench astar", description=__doc__.splitlines()[0])
    ap.add_argument("--cell", type=float, default=PLANNING_CELL, help=f"planning cell, m (default {PLANNING_CELL})")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--queries", type=int, default=100, help="random queries >= 5 m apart")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from ..sceneio import load_mesh

    glb = HOUSE / "small_house_visual.glb"
    if not glb.is_file():
        print(f"real house not found ({HOUSE.name} beside the project); nothing to benchmark")
        return
    scene = load_mesh(glb, objects=HOUSE / "small_house_objects.json")
    fine, fine_frame, source = house_free_map(scene, resolution=min(args.cell, 0.05))
    free, frame = downsample_free(fine, fine_frame, args.cell) if args.cell != fine_frame.resolution \
        else (fine, fine_frame)
    print(f"navigable map: {source}; {fine.shape[0]}x{fine.shape[1]} px at {fine_frame.resolution:g} m")
    print(f"planning grid: {free.shape[0]}x{free.shape[1]} cells at {frame.resolution:g} m, "
          f"{int(free.sum())} free ({free.sum() * frame.resolution ** 2:.1f} m^2)")

    # The longest query: the westmost and eastmost free cells.
    cells = np.argwhere(free)
    a, b = cells[cells[:, 1].argmin()], cells[cells[:, 1].argmax()]
    start, goal = frame.index_to_world(a), frame.index_to_world(b)
    times, res = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        res = plan_path(free, start, goal, frame=frame)
        times.append(time.perf_counter() - t0)
    print(f"across-house query ({start[0]:.2f}, {start[1]:.2f}) -> ({goal[0]:.2f}, {goal[1]:.2f}): "
          f"found={res.found}, length {res.length:.2f} m, {res.expansions} expansions, "
          f"{len(res.waypoints())} waypoints at 0.10 m")
    best, med = min(times) * 1e3, float(np.median(times)) * 1e3
    print(f"  time: best {best:.1f} ms, median {med:.1f} ms (target < 50 ms: {'PASS' if med < 50 else 'FAIL'})")

    rng = np.random.default_rng(args.seed)
    qt, n = [], 0
    while n < args.queries:
        s, g = frame.index_to_world(cells[rng.integers(len(cells), size=2)])
        if np.linalg.norm(s - g) < 5.0:
            continue
        t0 = time.perf_counter()
        plan_path(free, s, g, frame=frame)
        qt.append(time.perf_counter() - t0)
        n += 1
    qt = np.array(qt) * 1e3
    print(f"{args.queries} random queries >= 5 m apart: median {np.median(qt):.1f} ms, "
          f"95th percentile {np.percentile(qt, 95):.1f} ms, max {qt.max():.1f} ms")


if __name__ == "__main__":
    main()
