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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import plot_scene_topdown, render_scene_3d
    from .sceneio import save_scene
    from .scenes import generate_apartment

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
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
    print(f"wrote {out / scene.name}/, {out / 'apartment_topdown.png'}, {out / 'apartment_3d.png'}")
    return 0
