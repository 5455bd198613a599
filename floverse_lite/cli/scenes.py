"""`scenes`: generate procedural apartments as scene folders."""
from __future__ import annotations

from .common import add_output, add_seed


def register(sub) -> None:
    p = sub.add_parser("scenes", help="generate N procedural apartments")
    p.add_argument("--n", type=int, required=True, help="number of apartments")
    add_seed(p, "the first apartment; the i-th gets seed+i")
    add_output(p, "one scene folder per apartment (SCENES of the other commands)")
    p.add_argument("--storeys", type=int, default=1, choices=(1, 2), help="levels per apartment (default %(default)s)")
    p.add_argument("--appearance", default="flat", choices=("flat", "varied"),
                   help="flat: one colour per category; varied: colours, textures and light drawn per instance and "
                        "apartment, geometry unchanged (default %(default)s)")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from .. import validate
    from ..geometry.sceneio import save_scene
    from ..geometry.scenes import ApartmentConfig, generate_apartment

    validate.positive_int("--n", args.n)
    validate.seed("--seed", args.seed)
    out = validate.writable_dir(args.out)
    cfg = ApartmentConfig(storeys=args.storeys, appearance=args.appearance)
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
