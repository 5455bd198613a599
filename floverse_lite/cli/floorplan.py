"""`floorplan`: floor plans, navigable maps and object goals of a scene folder or a mesh file."""
from __future__ import annotations

from .common import add_mesh_input, add_output, add_plan

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("floorplan", help="floor plans, navigable maps and object goals of a scene or mesh")
    p.add_argument("path", help="a scene folder (with scene.json) or a mesh file (GLB, OBJ, PLY, ...)")
    add_output(p, "floorplan_L, navmap_L (PNG + JSON), objects_L.json and overview_L.png per level L")
    add_mesh_input(p, "a mesh file")
    add_plan(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import validate
    from ..geometry.floorplan import FloorPlanConfig
    from ..geometry.meshfile import load_mesh
    from ..geometry.sceneio import load_scene

    src = Path(args.path)
    out = validate.writable_dir(args.out, create=False)   # made once the input has loaded
    if src.is_dir():
        if args.objects is not None or args.up != "auto":
            raise ValueError(f"{src} is a scene folder (Z-up, objects in its scene.json): --up and --objects "
                             "apply to a mesh file only; leave them out")
        scene = load_scene(src)
    else:
        scene = load_mesh(src, up=args.up, objects=args.objects)
        print(f"up axis: {scene.meta['up']} ({scene.meta['up_reason']})")
    plan_config = FloorPlanConfig.paper() if args.plan == "paper" else FloorPlanConfig()
    levels = write_level_maps(scene, validate.writable_dir(out), plan_config)
    print(f"wrote {len(levels)} level(s) to {args.out}")
    return 0


def write_level_maps(scene, out: Path, plan_config=None, verbose: bool = True) -> list:
    """Per level L: floorplan_L, navmap_L (PNG + JSON), objects_L.json and overview_L.png in `out`.

    Returns [(plan, navmap, goals), ...] for the levels, lowest first: `geometry.level.build_level`'s maps,
    those `collect` writes and `evaluate` runs on.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..geometry.floorplan import FloorPlanConfig
    from ..geometry.level import build_level, level_indices, save_level
    from ..plots import plot_overview

    cfg = plan_config or FloorPlanConfig()
    result = []
    for L in level_indices(scene, cfg):
        maps = build_level(scene, L, cfg)            # the maps collect and evaluate use (geometry.level)
        save_level(out, maps)
        plan, nav, goals = maps.floor_plan, maps.navmap, maps.goals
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
