"""`demo`: the main job on a sample apartment (scene, floor plan, navigable map, object goals, experts)."""
from __future__ import annotations

import numpy as np

from .floorplan import write_level_maps


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the main job on a sample apartment, pictures to --out")
    p.add_argument("--out", default="outputs", help="output folder (default: outputs)")
    p.add_argument("--seed", type=int, default=0, help="apartment seed (default: 0)")
    p.set_defaults(func=run)


def run(args) -> int:
    """The main job, on a sample apartment: scene, floor plan, navigable map, object goals, expert episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..data.episodes import LevelMaps, episode_rng, sample_episode
    from ..geometry.sceneio import save_scene
    from ..geometry.scenes import generate_apartment
    from ..plots import plot_overview, plot_scene_topdown, render_scene_3d
    from ..sim.simulator import SimConfig, Simulator

    from .. import validate

    validate.seed("--seed", args.seed)
    out = validate.writable_dir(args.out)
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
