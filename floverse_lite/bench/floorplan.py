"""Accuracy and speed of Algorithm A1 (`floverse_lite.geometry.floorplan`, §3.1, supp. A).

On N generated apartments (`generate_apartment(seed)`) it prints, for the kit's defaults and
for the paper's post-processing numbers (at the kit's pixel size and at 1 cm per pixel): wall
recall and precision (10 cm), the share of doors left open, how far walls grow, and the floor
height error. Then it checks level estimation on two-storey apartments, and times the plan of
the bundled real house (`data_samples/real_house/small_house_visual.glb`, 146k faces) and
the overview picture the floorplan command draws of it (plan, 1 cm navigable map and
object goals, drawn from rasters cut to screen size by `plots.screen_raster`; the full-size
rasters too, for comparison). Targets (kit defaults): recall and precision >= 0.95, >= 95 % of
doors open, the real house's plan in under 1 s, its picture faster than from full-size rasters.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from floverse_lite.samples import REAL_HOUSE


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench floorplan")
    ap.add_argument("--n", type=int, default=50, help="single-storey apartments (seeds seed..seed+n-1)")
    ap.add_argument("--two-storey", type=int, default=10, help="two-storey apartments for level estimation")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the apartments generated (default %(default)s)")
    ap.add_argument("--house", type=Path, default=REAL_HOUSE, help="folder with small_house_visual.glb")
    args = ap.parse_args(argv)
    from floverse_lite.geometry.floorplan import FloorPlanConfig, floor_plan, floor_plans
    from floverse_lite.geometry.plan_accuracy import plan_accuracy
    from floverse_lite.geometry.scenes import ApartmentConfig, generate_apartment

    kit = FloorPlanConfig()
    configs = {f"kit defaults ({kit.resolution * 100:g} cm/px)": kit,
               f"paper preset ({kit.resolution * 100:g} cm/px)": FloorPlanConfig.paper(kit.resolution),
               "paper preset (1 cm/px)": FloorPlanConfig.paper(0.01)}
    scenes = [generate_apartment(args.seed + i) for i in range(args.n)]
    print(f"{args.n} apartments (seeds {args.seed}..{args.seed + args.n - 1}), "
          f"{sum(len(s.doors) for s in scenes)} doors; metrics at 10 cm")
    ok = True
    for name, cfg in configs.items():
        rows, n_open, n_doors, t = [], 0.0, 0, 0.0
        for s in scenes:
            t0 = time.perf_counter()
            plan = floor_plan(s, 0, cfg)
            t += time.perf_counter() - t0
            a = plan_accuracy(plan, s)
            rows.append([a["wall_recall"], a["wall_precision"], a["wall_growth"], a["floor_height_error"]])
            n_open += a["doors_open"] * a["n_doors"]
            n_doors += a["n_doors"]
        r = np.array(rows)
        opened = n_open / max(n_doors, 1)
        print(f"  {name:28s} recall {r[:, 0].mean():.3f} (min {r[:, 0].min():.3f})  precision "
              f"{r[:, 1].mean():.3f} (min {r[:, 1].min():.3f})  doors open {100 * opened:.1f} %  "
              f"wall growth {r[:, 2].mean():.3f} m  floor error {r[:, 3].max() * 1000:.1f} mm max  "
              f"{t / args.n * 1000:.0f} ms/plan")
        if cfg is kit:
            ok &= r[:, 0].mean() >= 0.95 and r[:, 1].mean() >= 0.95 and opened >= 0.95

    if args.two_storey:
        right, errs = 0, []
        for i in range(args.two_storey):
            s = generate_apartment(args.seed + i, ApartmentConfig(storeys=2))
            plans = floor_plans(s, kit)
            right += len(plans) == len(s.levels)
            errs += [abs(p.level_height - h) for p, h in zip(plans, s.levels)]
        print(f"two-storey apartments: {right}/{args.two_storey} with both levels found, "
              f"floor error {max(errs) * 1000:.1f} mm max")
        ok &= right == args.two_storey

    glb = args.house / "small_house_visual.glb"
    if glb.is_file():
        from floverse_lite.geometry.meshfile import load_mesh
        from floverse_lite.geometry.navmap import navigable_map
        from floverse_lite.geometry.objectgoals import object_goals

        t0 = time.perf_counter()
        house = load_mesh(glb, objects=args.house / "small_house_objects.json")
        t_load = time.perf_counter() - t0
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            plan = floor_plan(house, 0, kit)
            times.append(time.perf_counter() - t0)
        walls = plan.walls.sum() * plan.resolution ** 2
        print(f"real house ({house.n_faces} faces): floor plan {np.median(times):.2f} s (median of 3; "
              f"loading the GLB {t_load:.2f} s more), floor z = {plan.level_height:.3f} m, "
              f"{plan.image.shape[0]} x {plan.image.shape[1]} px, {walls:.1f} m^2 of wall")
        ok &= np.median(times) < 1.0
        t0 = time.perf_counter()
        nav = navigable_map(house, 0, level_height=plan.level_height)
        goals = object_goals(house, nav)
        t_maps = time.perf_counter() - t0
        pic = {}
        for label, max_px in (("cut to screen size", 1000), ("full-size rasters", 10 ** 6)):
            pic[label] = np.median([_picture_seconds(plan, nav, goals, max_px) for _ in range(3)])
            print(f"  overview picture ({label}; navigable map {nav.free.shape[0]} x {nav.free.shape[1]} px): "
                  f"{pic[label]:.2f} s (median of 3)")
        print(f"  the floorplan command's work on it: plan {np.median(times):.2f} s, navigable map and object "
              f"goals {t_maps:.2f} s, picture {pic['cut to screen size']:.2f} s")
        ok &= pic["cut to screen size"] < pic["full-size rasters"]
    else:
        print(f"real house not found under {args.house}; its timing is skipped")
    print("targets met" if ok else "TARGETS MISSED")
    return 0 if ok else 1


def _picture_seconds(plan, nav, goals, max_pixels: int) -> float:
    """Seconds to draw and save (PNG, 110 dpi) the overview picture as the floorplan command does."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from floverse_lite.plots import plot_overview

    t0 = time.perf_counter()
    fig, ax = plt.subplots(figsize=(9, 7))
    plot_overview(plan, nav, goals, ax=ax, max_pixels=max_pixels)
    fig.savefig(io.BytesIO(), format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return time.perf_counter() - t0
