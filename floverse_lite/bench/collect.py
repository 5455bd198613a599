"""Collection speed: RGB-D frames per second per process, and episodes per minute end to end.

Frames/s renders the expert poses of real episodes (RGB + depth, no
segmentation, as `collect` does) at 96 x 96 on generated apartments; episodes
per minute times `collect` itself (maps, planning, rendering, compressed
writing) in one process.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench collect")
    ap.add_argument("--scenes", type=int, default=3, help="generated apartments to use")
    ap.add_argument("--episodes-per-scene", type=int, default=6,
                    help="expert episodes per scene (default %(default)s)")
    ap.add_argument("--resolution", type=int, default=96,
                    help="image width and height, pixels (default %(default)s)")
    args = ap.parse_args(argv)

    from floverse_lite.data.collect import CollectConfig, collect
    from floverse_lite.data.episodes import LevelMaps, episode_rng, sample_episode
    from floverse_lite.geometry.sceneio import save_scene
    from floverse_lite.geometry.scenes import generate_apartment
    from floverse_lite.sim.simulator import SimConfig, Simulator

    with tempfile.TemporaryDirectory() as tmp:
        scenes = [generate_apartment(1000 + i) for i in range(args.scenes)]
        for s in scenes:
            save_scene(s, Path(tmp) / "in" / s.name)
        frames, t_render = 0, 0.0
        for s in scenes:
            maps = LevelMaps.build(s, 0)
            poses = [sample_episode(maps, "point", episode_rng(0, s.name, 0, k), "b")[1] for k in range(2)]
            cfg = SimConfig(width=args.resolution, height=args.resolution, segmentation=False)
            with Simulator(s, cfg) as sim:
                sim.render(*poses[0][0])   # warm-up
                t0 = time.perf_counter()
                for p in poses:
                    for x, y, yaw in p:
                        sim.render(x, y, yaw)
                t_render += time.perf_counter() - t0
                frames += sum(len(p) for p in poses)
        print(f"render: {frames} RGB-D frames at {args.resolution}x{args.resolution} on {args.scenes} generated "
              f"apartments ({sum(s.n_faces for s in scenes) / len(scenes):.0f} triangles each): "
              f"{frames / t_render:.0f} frames/s per process")
        t0 = time.perf_counter()
        summary = collect(Path(tmp) / "in", Path(tmp) / "out",
                          CollectConfig(episodes_per_scene=args.episodes_per_scene, resolution=args.resolution),
                          progress=False)
        dt = time.perf_counter() - t0
        print(f"collect: {summary['episodes']} episodes ({summary['frames']} frames) in {dt:.1f} s, one process: "
              f"{summary['episodes'] / dt * 60:.0f} episodes/min, {summary['frames'] / dt:.0f} frames/s end to end")
    return 0
