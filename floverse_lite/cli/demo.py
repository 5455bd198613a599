"""`demo`: the main job on a sample apartment (scene, floor plan, navigable map, object goals, experts), then
the method itself: one closed-loop PointNav episode of the bundled ThreeDiff beside A* on plan + depth."""
from __future__ import annotations

import numpy as np

from .common import add_output, add_seed
from .floorplan import write_level_maps


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the main job on a sample apartment, pictures to --out")
    add_output(p, "the demo's scene folder and pictures", required=False, default="outputs")
    add_seed(p, "the apartment, its expert episodes and the closed-loop runs")
    p.set_defaults(func=run)


def run(args) -> int:
    """The main job, on a sample apartment: scene, floor plan, navigable map, object goals, expert episodes,
    and ThreeDiff in closed loop (`closed_loop`)."""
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
    maps = LevelMaps.build(scene, 0, navmap=nav, floor_plan=plan)
    fig, axes = plt.subplots(3, 7, figsize=(16, 7.5), gridspec_kw={"width_ratios": [3, 1, 1, 1, 1, 1, 1]})
    with Simulator(scene, SimConfig(segmentation=False)) as sim:
        for row, goal_type in enumerate(("point", "object", "image")):
            ep, poses = sample_episode(maps, goal_type, episode_rng(args.seed, scene.name, 0, row), goal_type)
            if goal_type == "point":
                point_episode, point_expert = ep, poses
            ax = axes[row, 0]
            plot_overview(maps.floor_plan, maps.navmap, ax=ax)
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
    # 4. the method (§5, §6.1): ThreeDiff in closed loop on the PointNav episode above, beside A* on plan + depth
    closed_loop(scene, maps, point_episode, out / "closed_loop_pointnav.png", args.seed, point_expert)
    print(f"wrote {out / scene.name}/, apartment_topdown.png, apartment_3d.png, floorplan_0.png, navmap_0.png, "
          f"objects_0.json, overview_0.png, expert_episodes.png, closed_loop_pointnav.png in {out}")
    return 0


def closed_loop(scene, maps, episode, png, seed: int, expert=None) -> list[dict]:
    """Run `episode` (PointNav) under the §6.1 protocol with the bundled ThreeDiff (data_samples/
    threediff.pt, 30 samples averaged, the paper's reading), the same planner with the kit's seen check
    (`--aggregation seen`) and A* on plan + depth; draw the three on the plan the agents get (executed path, the
    trajectory chosen at each inference, collisions, the 1 m success circle, and the expert's path `expert`
    (N, 3) world when given) with success and SPL in the titles. The agents' randomness is the evaluator's for
    episode 0 of this scene and seed. Returns the three records."""
    import matplotlib.pyplot as plt

    from dataclasses import replace

    from ..data.episodes import episode_rng
    from ..evaluation.baselines import make_baseline
    from ..evaluation.episodes import SceneSetup
    from ..evaluation.learned import learned_factory
    from ..evaluation.protocol import ProtocolConfig, run_episode
    from ..evaluation.runner import EvalConfig
    from ..plots import plot_episode
    from ..samples import THREEDIFF_CHECKPOINT

    # the evaluation's settings (96 px, mean, d = 1 m) at the paper's sampling: 30 samples x 10 DDPM steps
    cfg = EvalConfig(protocol=ProtocolConfig().paper_sampling())
    seen = replace(cfg, protocol=replace(cfg.protocol, aggregation="seen"))
    hits: list = []                                  # where each collision stopped the agent (the record has none)
    fig, axes = plt.subplots(1, 3, figsize=(18, 6.2))
    records = []
    with SceneSetup(scene, {maps.level: maps}, cfg) as setup:
        env, camera, step = setup.env(maps.level), setup.camera, setup.env(maps.level).step

        def step_and_mark(action):
            result = step(action)
            if result[4]["collided"]:
                hits[-1].append(env.pose[:2].copy())
            return result

        env.step = step_and_mark
        agents = (("ThreeDiff", learned_factory(THREEDIFF_CHECKPOINT)(maps, camera, cfg), cfg),
                  ("ThreeDiff, seen check", learned_factory(THREEDIFF_CHECKPOINT)(maps, camera, seen), seen),
                  ("A* on plan + depth", make_baseline("astar-plan-depth", maps, camera, cfg), cfg))
        for ax, (name, agent, c) in zip(axes, agents):
            hits.append([])
            trace: list = []
            _, ep, _, task, rng = setup.ready(0, episode, episode_rng(seed + 1, scene.name, maps.level, 0))
            r = run_episode(env, agent, ep, task, c.protocol, rng, trace=trace)
            records.append(r)
            plot_episode(r, task.floor_plan, ax=ax, trace=trace)
            if expert is not None:
                ax.plot(expert[:, 0], expert[:, 1], "--", color="0.45", lw=1.0, zorder=2)
            if hits[-1]:
                xy = np.asarray(hits[-1])
                ax.plot(xy[:, 0], xy[:, 1], "x", color="#d35400", mew=2, ms=9, zorder=6)
            verdict = "success" if r["success"] else f"failure ({r['failure']})"
            ax.set_title(f"{name}: {verdict}, SR {100 * r['success']:.0f}, SPL {r['spl']:.2f}\n"
                         f"{r['collisions']} collisions, walked {r['path_length']:.1f} m, "
                         f"shortest to the success region l = {r['spl_reference']:.1f} m", fontsize=9)
            print(f"closed loop, {name}: {verdict}, SPL {r['spl']:.3f} (walked {r['path_length']:.2f} m, shortest "
                  f"{r['spl_reference']:.2f} m to within 1 m of the goal), {r['collisions']} collisions, "
                  f"{r['steps']} steps, {r['inferences']} inferences, {r['seconds']:.1f} s")
        plan = setup.plan(maps.level)
    x0, x1, y0, y1 = plan.frame.extent
    for ax in axes:                                  # the same window on all: the whole level
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    handles = [plt.Line2D([], [], color="tab:red", lw=1.5, marker="o", ms=5, label="executed path (dot: start)"),
               plt.Line2D([], [], color="tab:blue", lw=1, label="trajectory chosen at each inference"),
               plt.Line2D([], [], color="#d35400", ls="", marker="x", mew=2, ms=8, label="collision (agent sent back)"),
               plt.Line2D([], [], color="tab:green", ls="", marker="o", mfc="none", ms=10,
                          label="goal and its 1 m success region"),
               plt.Line2D([], [], color="0.45", ls="--", lw=1, label="expert (A* on the true map)")]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle(f"{scene.name}: the demo's PointNav episode ({episode.geodesic_distance:.1f} m geodesic) in "
                 "closed loop under the §6.1 protocol", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return records
