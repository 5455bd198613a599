"""The command line: `python -m floverse_lite COMMAND ...` (see `--help`).

Commands
- demo        the main job on the bundled samples: writes pictures to outputs/
- scenes      generate procedural apartments as scene folders
- floorplan   floor plans, navigable maps and object goals of a scene or mesh
- collect     expert episodes and RGB-D for a folder of scenes (the dataset)
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import FloverseError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m floverse_lite", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="run the main job on a sample apartment, pictures to --out")
    p.add_argument("--out", default="outputs", help="output folder (default: outputs)")
    p.add_argument("--seed", type=int, default=0, help="apartment seed (default: 0)")
    p.set_defaults(func=_demo)

    p = sub.add_parser("scenes", help="generate N procedural apartments")
    p.add_argument("--n", type=int, required=True, help="number of apartments")
    p.add_argument("--seed", type=int, default=0, help="seed of the first apartment; the i-th gets seed+i")
    p.add_argument("--out", required=True, help="folder to write scene folders into")
    p.add_argument("--storeys", type=int, default=1, choices=(1, 2), help="levels per apartment")
    p.set_defaults(func=_scenes)

    p = sub.add_parser("floorplan", help="floor plans, navigable maps and object goals of a scene or mesh")
    p.add_argument("path", help="a scene folder (with scene.json) or a mesh file (GLB, OBJ, PLY, ...)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--up", default="z", choices=("z", "y"), help="up axis of a mesh file (default z)")
    p.add_argument("--objects", default=None, help="object list (JSON) for a mesh file")
    p.add_argument("--paper", action="store_true", help="use the paper's pixel morphology preset for floor plans")
    p.set_defaults(func=_floorplan)

    p = sub.add_parser("collect", help="expert episodes with RGB-D for a folder of scenes (the dataset)")
    p.add_argument("--scenes", required=True, help="folder of scene folders")
    p.add_argument("--episodes-per-scene", type=int, required=True, help="episodes per scene")
    p.add_argument("--out", required=True, help="dataset folder to write (rerun the same command to resume)")
    p.add_argument("--resolution", type=int, default=96, help="image width and height, pixels (default 96)")
    p.add_argument("--goal-types", default="point,object,image", help="comma-separated, cycled per scene")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (one scene each)")
    p.add_argument("--shard", default="0/1", help="i/N: collect every N-th scene starting at i (job arrays)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    p.add_argument("--margin", type=float, default=0.10,
                   help="expert clearance margin beyond the agent radius, m (0 = plain shortest path)")
    p.set_defaults(func=_collect)

    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FloverseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def _scenes(args) -> int:
    from tqdm import tqdm

    from .sceneio import save_scene
    from .scenes import ApartmentConfig, generate_apartment

    if args.n < 1:
        raise SystemExit("--n must be at least 1")
    out = Path(args.out)
    cfg = ApartmentConfig(storeys=args.storeys)
    areas, rooms = [], []
    for i in tqdm(range(args.n), desc="apartments", unit="scene"):
        seed = args.seed + i
        scene = generate_apartment(seed, cfg)
        save_scene(scene, out / scene.name)
        areas.append(scene.meta["area_m2"])
        rooms.append(len(scene.rooms))
    print(f"wrote {args.n} scenes to {out}: mean area {sum(areas) / len(areas):.1f} m2, "
          f"mean rooms {sum(rooms) / len(rooms):.2f}")
    return 0


def _demo(args) -> int:
    """The main job, on a sample apartment: scene, floor plan, navigable map, object goals, expert episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .episodes import LevelMaps, episode_rng, sample_episode
    from .plots import plot_overview, plot_scene_topdown, render_scene_3d
    from .sceneio import save_scene
    from .scenes import generate_apartment
    from .sim import SimConfig, Simulator

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # 1. a procedural apartment (paper §3: the kit's stand-in for HM3D / Gibson scenes)
    scene = generate_apartment(args.seed)
    save_scene(scene, out / scene.name)
    fig, ax = plt.subplots(figsize=(9, 6))
    plot_scene_topdown(scene, ax=ax)
    ax.set_title(f"{scene.name}: {scene.meta['area_m2']:.0f} m2, {len(scene.rooms)} rooms, "
                 f"{len(scene.objects)} objects")
    fig.tight_layout()
    fig.savefig(out / "apartment_topdown.png", dpi=120)
    plt.close(fig)
    fig = plt.figure(figsize=(9, 7))
    render_scene_3d(scene, ax=fig.add_subplot(111, projection="3d"))
    fig.savefig(out / "apartment_3d.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"{scene.name}: {scene.meta['area_m2']:.1f} m2, {len(scene.rooms)} rooms, {len(scene.doors)} doors, "
          f"{len(scene.objects)} objects, {scene.n_faces} triangles")
    # 2. floor plan, navigable map and object goals of every level (§3.1-3.2, supp. A-C)
    plan, nav, _ = write_level_maps(scene, out)[0]
    # 3. one A* expert episode per goal type with RGB-D along it (§3.3)
    maps = LevelMaps.build(scene, 0, navmap=nav, plan=plan)
    fig, axes = plt.subplots(3, 7, figsize=(16, 7.5), gridspec_kw={"width_ratios": [3, 1, 1, 1, 1, 1, 1]})
    with Simulator(scene, SimConfig(segmentation=False)) as sim:
        for row, goal_type in enumerate(("point", "object", "image")):
            ep, poses = sample_episode(maps, goal_type, episode_rng(args.seed, scene.name, 0, row), goal_type)
            ax = axes[row, 0]
            plot_overview(maps.floorplan, maps.navmap, ax=ax)
            ax.plot(poses[:, 0], poses[:, 1], "-", color="#c0392b", lw=1.5)
            ax.plot(*poses[0, :2], "o", color="#c0392b")
            ax.plot(ep.success_xy[:, 0], ep.success_xy[:, 1], "*", color="#8e44ad", ms=6)
            what = ep.category if goal_type == "object" else "a point" if goal_type == "point" else "an image"
            ax.set_title(f"{goal_type}: to {what}, {ep.geodesic_distance:.1f} m geodesic", fontsize=8)
            ax.set_xlabel("")
            ax.set_ylabel("")
            picks = np.linspace(0, len(poses) - 1, 3).round().astype(int)
            for k, i in enumerate(picks):
                o = sim.render(*poses[i])
                axes[row, 1 + 2 * k].imshow(o.rgb)
                axes[row, 2 + 2 * k].imshow(o.depth, cmap="viridis", vmin=0, vmax=6)
                axes[row, 1 + 2 * k].set_title(f"RGB, waypoint {i}", fontsize=7)
                axes[row, 2 + 2 * k].set_title("depth (0-6 m)", fontsize=7)
            print(f"{goal_type:>6} episode: {len(poses)} waypoints, geodesic {ep.geodesic_distance:.2f} m, "
                  f"expert {ep.expert_length:.2f} m" + (f", goal {ep.category}" if ep.category else ""))
    for ax in axes[:, 1:].ravel():
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(out / "expert_episodes.png", dpi=110)
    plt.close(fig)
    print(f"wrote {out / scene.name}/, apartment_topdown.png, apartment_3d.png, floorplan_0.png, navmap_0.png, "
          f"objects_0.json, overview_0.png, expert_episodes.png in {out}")
    return 0


def _floorplan(args) -> int:
    from .floorplan import FloorPlanConfig
    from .sceneio import load_mesh, load_scene

    src = Path(args.path)
    scene = load_scene(src) if src.is_dir() else load_mesh(src, up=args.up, objects=args.objects)
    levels = write_level_maps(scene, Path(args.out), FloorPlanConfig.paper() if args.paper else None)
    print(f"wrote {len(levels)} level(s) to {args.out}")
    return 0


def write_level_maps(scene, out: Path, plan_config=None, verbose: bool = True) -> list:
    """Per level L: floorplan_L, navmap_L (PNG + JSON), objects_L.json and overview_L.png in `out`.

    Returns [(plan, navmap, goals), ...] for the levels, lowest first.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .fileio import atomic_write_json
    from .floorplan import FloorPlanConfig, estimate_levels, floor_plan
    from .navmap import navigable_map
    from .objectgoals import object_goals
    from .plots import plot_overview

    out.mkdir(parents=True, exist_ok=True)
    cfg = plan_config or FloorPlanConfig()
    result = []
    for lv in estimate_levels(scene, cfg):
        L = lv.index
        plan = floor_plan(scene, L, cfg)
        plan.save(out / f"floorplan_{L}.png")
        nav = navigable_map(scene, L, level_height=plan.level_height)
        nav.save(out / f"navmap_{L}.png")
        goals = object_goals(scene, nav)
        atomic_write_json(out / f"objects_{L}.json", {"level": L, "kept": goals.to_json(),
                                                       "counts": goals.counts()})
        fig, ax = plt.subplots(figsize=(9, 7))
        plot_overview(plan, nav, goals, ax=ax)
        c = goals.counts()
        ax.set_title(f"{scene.name} level {L} (floor z = {plan.level_height:.2f} m): "
                     f"{nav.free_area:.0f} m2 navigable, {c['kept']} object goals")
        fig.savefig(out / f"overview_{L}.png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        if verbose:
            dropped = ", ".join(f"{k} {v}" for k, v in c.items() if k != "kept" and v)
            print(f"level {L}: floor z = {plan.level_height:.2f} m, plan {plan.image.shape[1]}x{plan.image.shape[0]} px"
                  f" at {plan.resolution * 100:g} cm, navigable {nav.free_area:.1f} m2, "
                  f"{c['kept']} object goals kept" + (f" (dropped: {dropped})" if dropped else ""))
        result.append((plan, nav, goals))
    return result


def _collect(args) -> int:
    from dataclasses import replace

    from .collect import CollectConfig, collect
    from .episodes import EpisodeConfig

    try:
        i, n = (int(v) for v in args.shard.split("/"))
    except ValueError:
        raise SystemExit(f"--shard must look like i/N (e.g. 0/4), not {args.shard!r}")
    cfg = CollectConfig(episodes_per_scene=args.episodes_per_scene,
                        goal_types=tuple(g.strip() for g in args.goal_types.split(",") if g.strip()),
                        resolution=args.resolution, seed=args.seed,
                        episode=replace(EpisodeConfig(), margin=args.margin))
    summary = collect(args.scenes, args.out, cfg, workers=args.workers, shard=(i, n))
    by = ", ".join(f"{k} {v}" for k, v in summary["by_type"].items())
    print(f"{summary['scenes']} scenes, {summary['episodes']} episodes ({by}), {summary['frames']} frames; "
          f"{summary['failed']} episodes could not be made (see report.json in each scene folder)")
    for e in summary["errors"]:
        print(f"skipped scene {e}")
    return 0
