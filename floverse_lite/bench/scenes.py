"""Time the apartment generator: N apartments generated and written as scene folders."""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench scenes")
    ap.add_argument("--n", type=int, default=100,
                    help="apartments to generate (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the first apartment (default %(default)s)")
    args = ap.parse_args(argv)
    from floverse_lite.geometry.sceneio import save_scene
    from floverse_lite.geometry.scenes import generate_apartment

    areas, rooms, objects, faces = [], [], [], []
    t_gen = t_save = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.n):
            t0 = time.perf_counter()
            s = generate_apartment(args.seed + i)
            t1 = time.perf_counter()
            save_scene(s, f"{tmp}/{s.name}")
            t_save += time.perf_counter() - t1
            t_gen += t1 - t0
            areas.append(s.meta["area_m2"])
            rooms.append(len(s.rooms))
            objects.append(len(s.objects))
            faces.append(s.n_faces)
    print(f"{args.n} apartments (seeds {args.seed}..{args.seed + args.n - 1})")
    print(f"  generate {t_gen:.1f} s, write {t_save:.1f} s, total {t_gen + t_save:.1f} s "
          f"({(t_gen + t_save) / args.n * 1000:.0f} ms per apartment)")
    print(f"  area {np.mean(areas):.1f} m2 (min {np.min(areas):.1f}, max {np.max(areas):.1f}); "
          f"rooms {np.mean(rooms):.2f} (min {np.min(rooms)}, max {np.max(rooms)}); "
          f"objects {np.mean(objects):.1f}; triangles {np.mean(faces):.0f}")
    return 0
