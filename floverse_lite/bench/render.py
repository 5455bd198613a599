"""Benchmark: RGB-D (+ segmentation) frames per second of `floverse_lite.sim.simulator` at 96 x 96 (paper §3.3).

Targets: >= 150 frames/s per process on a generated apartment, and varied
apartments (textures, per-scene light: `ApartmentConfig(appearance="varied")`)
within 20 % of flat ones. Prints, for generated apartments
(`floverse_lite.geometry.scenes.generate_apartment`), flat and varied, and the
bundled real house (collision mesh, visual mesh of 146k faces, and the visual
mesh drawn from a copy simplified as `import --simplify` does), the time per
frame from random free poses with and without the segmentation image and with
frustum culling off (the plain TinyRenderer cost) and on (the simulator's
default). A seed's flat and varied apartments share their geometry, so they
are timed on the same poses.

Run: python -m floverse_lite.bench render [--frames 100] [--seeds 0 1 2] [--size 96] [--simplify 30000]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..samples import REAL_HOUSE as HOUSE
from ..sim.simulator import SimConfig, Simulator


def free_poses(sim: Simulator, n: int, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """n random (x, y, yaw) inside the scene's bounds where the agent does not collide (world, m, rad)."""
    lo, hi = sim.scene.bounds()
    out = []
    for _ in range(200 * n):
        x, y = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
        if not sim.collides(x, y):
            out.append((x, y, rng.uniform(-np.pi, np.pi)))
            if len(out) == n:
                break
    return out


def frame_ms(sim: Simulator, poses, segmentation: bool) -> float:
    sim.render(*poses[0], segmentation=segmentation)   # warm-up
    t0 = time.perf_counter()
    for pose in poses:
        sim.render(*pose, segmentation=segmentation)
    return (time.perf_counter() - t0) / len(poses) * 1e3


def report(name: str, scene, size: int, frames: int, level_height=None) -> float:
    """Print one scene's figures; return frames/s with segmentation, culling on."""
    rng = np.random.default_rng(0)
    best = 0.0
    drawn = sum(len(p.faces) for p in scene.render_parts or scene.parts)
    print(f"{name}: {drawn} faces drawn, {len(scene.parts)} parts")
    for cull in (False, True):
        cfg = SimConfig(width=size, height=size, cull=cull, chunk_size=2.0 if cull else 0.0)
        with Simulator(scene, cfg, level_height=level_height) as sim:
            poses = free_poses(sim, frames, rng)
            for seg in (True, False):
                ms = frame_ms(sim, poses, seg)
                print(f"  culling {'on ' if cull else 'off'} ({sim.n_chunks:3d} chunks), segmentation "
                      f"{'on ' if seg else 'off'}: {ms:6.2f} ms/frame = {1e3 / ms:6.0f} frames/s")
                if cull and seg:
                    best = 1e3 / ms
    return best


def flat_vs_varied(generate, config, seed: int, size: int, frames: int, rounds: int = 3) -> tuple[float, float]:
    """Frames/s of a seed's flat and varied apartment (same geometry, same poses), one frame of each in turn,
    so that a change in the machine's load hits both alike; prints and returns (flat, varied)."""
    cfg = SimConfig(width=size, height=size)
    with Simulator(generate(seed, config(appearance="flat")), cfg) as flat, \
            Simulator(generate(seed, config(appearance="varied")), cfg) as varied:
        poses = free_poses(flat, frames, np.random.default_rng(seed))
        flat.render(*poses[0]), varied.render(*poses[0])                          # warm-up
        spent = np.zeros(2)
        for _ in range(rounds):
            for pose in poses:
                for k, sim in enumerate((flat, varied)):
                    t0 = time.perf_counter()
                    sim.render(*pose)
                    spent[k] += time.perf_counter() - t0
    fps = rounds * len(poses) / spent
    print(f"  apartment seed {seed}: flat {fps[0]:6.0f} frames/s, varied {fps[1]:6.0f} frames/s "
          f"({fps[1] / fps[0]:.2f})")
    return float(fps[0]), float(fps[1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="floverse_lite.bench render", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100, help="frames per setting (random free poses)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="apartment seeds")
    ap.add_argument("--size", type=int, default=96, help="image width = height, pixels")
    ap.add_argument("--simplify", type=int, default=30000, help="face budget of the simplified real house")
    args = ap.parse_args(argv)
    print(f"{args.size}x{args.size} RGB-D frames, TinyRenderer (CPU), one process")

    try:
        from ..geometry.scenes import ApartmentConfig, generate_apartment
    except ImportError:
        generate_apartment = None
    if generate_apartment is not None:
        fps = [report(f"apartment seed {s}", generate_apartment(s), args.size, args.frames) for s in args.seeds]
        two = generate_apartment(args.seeds[0], ApartmentConfig(storeys=2))
        report(f"two-storey apartment seed {args.seeds[0]} (level 0)", two, args.size, args.frames)
        print(f"apartments, segmentation on: {min(fps):.0f}-{max(fps):.0f} frames/s "
              f"(target >= 150: {'PASS' if min(fps) >= 150 else 'FAIL'})")
        print("flat vs varied appearance (simulator defaults: culling and segmentation on; frames interleaved)")
        both = np.array([flat_vs_varied(generate_apartment, ApartmentConfig, s, args.size, args.frames)
                         for s in args.seeds])                                   # (seeds, 2) frames/s
        ratio = float(np.mean(both[:, 1] / both[:, 0]))
        print(f"apartments: flat {both[:, 0].min():.0f}-{both[:, 0].max():.0f} frames/s, varied "
              f"{both[:, 1].min():.0f}-{both[:, 1].max():.0f} frames/s; varied / flat {ratio:.2f} "
              f"(target >= 0.80: {'PASS' if ratio >= 0.8 else 'FAIL'})")
    else:
        print("floverse_lite.geometry.scenes is not available: no generated apartments measured")

    from ..geometry.meshfile import load_mesh

    from ..geometry.simplify import simplify_parts

    for fname in ("small_house_collision.glb", "small_house_visual.glb"):
        report(f"real house {fname}", load_mesh(HOUSE / fname), args.size, args.frames, level_height=0.0)
    # `import --simplify FACES`: the simulator draws a decimated copy, maps and collisions keep the full mesh
    house = load_mesh(HOUSE / "small_house_visual.glb")
    t0 = time.perf_counter()
    house.render_parts = simplify_parts(house.parts, args.simplify)
    drawn = sum(len(p.faces) for p in house.render_parts)
    print(f"simplify_parts(max_faces={args.simplify}): {house.n_faces} -> {drawn} faces drawn in "
          f"{time.perf_counter() - t0:.1f} s")
    report("real house small_house_visual.glb drawn simplified", house, args.size, args.frames, level_height=0.0)


if __name__ == "__main__":
    main()
