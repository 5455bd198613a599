"""Benchmark: the navigable map of the real house (supp. B), 145,844 faces.

Target: under 1 s at the kit's default resolution (NavMapConfig(): 1 cm/px, the
paper's; a 1,151 x 1,910 px raster for the 19 x 11.4 m house). Prints the time
of `navigable_map` (best and median of repeats, mesh already loaded; the level
height comes from `floorplan.estimate_levels`, timed separately), then the
free area and the main region's area with and without the agent-radius
erosion, and the object goals found on the map.

Run: python -m floverse_lite.bench navmap [--resolution 0.01] [--repeats 5]
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> None:
    from ..geometry.floorplan import estimate_levels
    from ..geometry.navmap import NavMapConfig, navigable_map
    from ..geometry.objectgoals import object_goals
    from ..samples import load_real_house

    default = NavMapConfig()
    ap = argparse.ArgumentParser(prog="floverse_lite.bench navmap", description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=float, default=default.resolution, help="metres per pixel")
    ap.add_argument("--repeats", type=int, default=5,
                    help="timed repetitions; the median is reported (default %(default)s)")
    args = ap.parse_args(argv)

    t = time.perf_counter()
    house = load_real_house()
    print(f"loaded small_house_visual.glb: {house.n_faces} faces, {len(house.objects)} objects "
          f"in {time.perf_counter() - t:.2f} s")
    t = time.perf_counter()
    height = estimate_levels(house)[0].height
    print(f"estimate_levels: floor at z = {height:.3f} m in {time.perf_counter() - t:.2f} s")

    cfg = NavMapConfig(resolution=args.resolution)
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        nav = navigable_map(house, config=cfg, level_height=height)
        times.append(time.perf_counter() - t)
    h, w = nav.frame.shape
    print(f"navigable_map at {cfg.resolution:g} m/px ({h} x {w} = {h * w / 1e6:.2f} Mpx, "
          f"agent radius {cfg.agent_radius:g} m): best {min(times):.3f} s, median {np.median(times):.3f} s "
          f"of {args.repeats} (target < 1 s)")

    for radius in (0.0, cfg.agent_radius):
        every = navigable_map(house, config=NavMapConfig(resolution=args.resolution, agent_radius=radius),
                              level_height=height, keep="all")
        _, areas = every.regions()
        print(f"  radius {radius:.2f} m: free {every.free_area:6.1f} m^2 in {len(areas):3d} region(s), "
              f"main region {areas[0]:6.1f} m^2")
    print(f"  walkable before erosion {nav.walkable_area:.1f} m^2, occupied {nav.occupied.sum() * nav.pixel_area:.1f}"
          f" m^2 (expected: ~157 m^2 free, 150 m^2 in one region, at 5 cm without erosion)")

    t = time.perf_counter()
    goals = object_goals(house, nav)
    counts = goals.counts()
    print(f"object goals in {time.perf_counter() - t:.2f} s: kept {counts.pop('kept')} of {len(house.objects)}; "
          "dropped " + ", ".join(f"{v} {k}" for k, v in counts.items()))


if __name__ == "__main__":
    main()
