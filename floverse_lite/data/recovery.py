"""Recovery samples: the expert's answer from poses off its path (issue 8, item 6; DAgger-like data).

An agent that imitates the expert drifts off the expert's path and meets states the
expert never visited (too close to furniture, facing the wrong way). A recovery sample
is such a state with the expert's answer from it: a pose near an expert waypoint,
perturbed in position (Gaussian, `position_sigma` metres per axis) and heading (uniform
in +-`yaw_range` radians), free for the agent, with the RGB-D view rendered there and the
target re-planned by the same A* expert (with its clearance margin) from the perturbed
position to the episode's goal. With `contact_fraction` > 0 that share of the poses is drawn
where the evaluation's safety mechanism leaves an agent after a collision instead: stopped just
short of an obstacle it walked into, turned toward the goal or still facing the obstacle
(`contact_pose`); the expert's answer from there backs off or slides along it, a move the
expert's own episodes, which keep clear of everything, never show.

    python -m floverse_lite recovery --data DS --scenes SCENES --per-episode 4

writes, for every train-split episode of the dataset DS (collected from the scene folders
in SCENES), `DS/scenes/<scene>/recovery/<episode_id>.npz` with

    rgb      (K, H, W, 3) uint8       the view at each perturbed pose
    depth    (K, H, W) uint16, mm
    poses    (K, 3) float32            world [x, y, yaw] of the perturbed poses
    targets  (K, 16, 2) float32        world positions of the next 16 expert waypoints from there (the last one
                                       repeated past the goal)
    source   (K,) int64                the expert waypoint each was drawn near

Eval-split scenes get none. `train --recovery` adds them to the training samples
(`train.samples.PlannerSamples`): each is a sample with only its current frame (the
history is masked). Every draw comes from a generator seeded by (seed, episode id), so a
rerun writes the same files; existing files are kept.
"""
from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import numpy as np

from ..errors import EpisodeError, FloverseError
from ..fileio import atomic_write
from ..geometry.floorplan import FloorPlan
from ..geometry.navmap import NavMap
from ..geometry.sceneio import load_scene
from ..sim.episode import Episode
from ..sim.simulator import SimConfig, Simulator
from .episodes import EpisodeConfig, LevelMaps, expert_poses

HORIZON = 16


def recovery_path(root, ep: Episode) -> Path:
    return Path(root) / "scenes" / ep.scene / "recovery" / f"{ep.episode_id}.npz"


def _rng(seed: int, episode_id: str) -> np.random.Generator:
    h = hashlib.sha256(f"{seed}/{episode_id}".encode()).digest()
    return np.random.default_rng(int.from_bytes(h[:8], "little"))


def contact_pose(sim: Simulator, start_xy, goal_xy, rng: np.random.Generator, reach: float = 1.5,
                 yaw_noise: float = np.radians(20.0)):
    """A pose like the one the §6.1 safety mechanism leaves the agent in, or None.

    From `start_xy` (world, m) the agent moves in a random direction until it would touch the scene
    (at most `reach` m; the env's collision check, 5 cm steps) and stops at the last free pose, as
    the env does on a collision. Its heading is then, with equal chance, toward `goal_xy` (what the
    safety mechanism turns a point-goal agent to) or along the blocked motion (still facing the
    obstacle), plus Gaussian noise of `yaw_noise` rad. None when that direction hits nothing.
    """
    a = float(rng.uniform(-np.pi, np.pi))
    d = np.array([np.cos(a), np.sin(a)])
    start = np.asarray(start_xy, float)
    hit = sim.motion_collides(start, start + reach * d)
    if not hit.collided or hit.free_fraction <= 0.0:
        return None
    xy = hit.stop_xy
    g = np.asarray(goal_xy, float) - xy
    yaw = float(np.arctan2(g[1], g[0])) if rng.random() < 0.5 else a
    return xy, yaw + float(rng.normal(0.0, yaw_noise))


def recovery_samples(maps: LevelMaps, sim: Simulator, ep: Episode, poses: np.ndarray, k: int,
                     rng: np.random.Generator, position_sigma: float = 0.3, yaw_range: float = np.pi / 3,
                     max_tries: int = 40, contact_fraction: float = 0.0) -> dict | None:
    """Up to k recovery samples of one episode (see the module docstring); None when none could be made.

    contact_fraction: the share of draws made by `contact_pose` (next to an obstacle after a blocked
    motion, facing the goal or the obstacle) instead of the Gaussian perturbation; 0 (the default)
    draws exactly what earlier versions drew.
    """
    out = {"rgb": [], "depth": [], "poses": [], "targets": [], "source": []}
    tries = 0
    while len(out["poses"]) < k and tries < max_tries:
        tries += 1
        i = int(rng.integers(0, max(len(poses) - 1, 1)))
        if contact_fraction > 0 and rng.random() < contact_fraction:
            c = contact_pose(sim, poses[i, :2], ep.goal[:2], rng)
            if c is None:
                continue
            xy, yaw = c
        else:
            xy = poses[i, :2] + rng.normal(0.0, position_sigma, 2)
            yaw = float(poses[i, 2] + rng.uniform(-yaw_range, yaw_range))
        if sim.collides(*xy):
            continue
        try:
            path, _, _ = expert_poses(maps, xy, np.asarray(ep.goal[:2], float))
        except FloverseError:
            continue             # off the planning grid, in an obstacle, or cut off from the goal
        if len(path) < 2:
            continue
        fut = np.clip(np.arange(1, HORIZON + 1), 0, len(path) - 1)
        view = sim.render(float(xy[0]), float(xy[1]), yaw, segmentation=False)
        out["rgb"].append(view.rgb)
        out["depth"].append(np.clip(np.round(view.depth * 1000.0), 0, 65535).astype(np.uint16))
        out["poses"].append([xy[0], xy[1], yaw])
        out["targets"].append(path[fut, :2])
        out["source"].append(i)
    if not out["poses"]:
        return None
    return {"rgb": np.stack(out["rgb"]).astype(np.uint8), "depth": np.stack(out["depth"]),
            "poses": np.asarray(out["poses"], np.float32), "targets": np.asarray(out["targets"], np.float32),
            "source": np.asarray(out["source"], np.int64)}


def add_recovery(root, scenes_dir, per_episode: int = 4, seed: int = 0, position_sigma: float = 0.3,
                 yaw_range: float = np.pi / 3, progress: bool = True, contact_fraction: float = 0.0) -> dict:
    """Write recovery samples for every train-split episode of the dataset `root`; returns counts.

    contact_fraction: share of samples drawn next to obstacles (`contact_pose`), in [0, 1].
    """
    from tqdm import tqdm

    from .collect import load_episode_npz

    if per_episode < 1:
        raise ValueError(f"per_episode must be >= 1, got {per_episode}")
    if not 0.0 <= contact_fraction <= 1.0:
        raise ValueError(f"contact_fraction must lie in [0, 1], got {contact_fraction}")
    root, scenes_dir = Path(root), Path(scenes_dir)
    meta_path = root / "dataset.json"
    if not meta_path.is_file():
        raise EpisodeError(f"{root} is not a FloVerse-lite dataset (no dataset.json)")
    meta = json.loads(meta_path.read_text())
    res = int(meta["config"]["resolution"])
    margin = float(meta["config"].get("episode", {}).get("margin", EpisodeConfig().margin))
    cfg = EpisodeConfig(margin=margin)
    names = sorted(s for s, sp in meta["splits"].items()
                   if sp == "train" and (root / "scenes" / s / "episodes.jsonl").is_file())
    made = skipped = 0
    for name in tqdm(names, desc="recovery", unit="scene", disable=not progress):
        if not (scenes_dir / name / "scene.json").is_file():
            raise EpisodeError(f"scene folder {scenes_dir / name} not found: give --scenes the folder the dataset "
                               "was collected from")
        eps = [Episode.from_json(json.loads(line))
               for line in (root / "scenes" / name / "episodes.jsonl").read_text().splitlines()]
        todo = [e for e in eps if not recovery_path(root, e).is_file()]
        if not todo:
            continue
        scene = load_scene(scenes_dir / name)
        maps, sims = {}, {}
        try:
            for ep in todo:
                L = ep.level
                if L not in maps:
                    d = root / "scenes" / name
                    nav = NavMap.load(d / f"navmap_{L}.png")
                    maps[L] = LevelMaps.build(scene, L, cfg, seed=seed, navmap=nav,
                                              plan=FloorPlan.load(d / f"floorplan_{L}.png"))
                    sims[L] = Simulator(scene, SimConfig(width=res, height=res, segmentation=False), level=L,
                                        level_height=nav.level_height)
                poses = load_episode_npz(root / "scenes" / name / "episodes" / f"{ep.episode_id}.npz")["poses"]
                r = recovery_samples(maps[L], sims[L], ep, poses.astype(float), per_episode,
                                     _rng(seed, ep.episode_id), position_sigma, yaw_range,
                                     contact_fraction=contact_fraction)
                if r is None:
                    skipped += 1
                    continue
                buf = io.BytesIO()
                np.savez_compressed(buf, **r)
                atomic_write(recovery_path(root, ep), buf.getvalue())
                made += len(r["poses"])
        finally:
            for s in sims.values():
                s.close()
    return {"scenes": len(names), "samples": made, "episodes_without": skipped}


def load_recovery(root, ep: Episode) -> dict | None:
    """The recovery samples of an episode, or None when it has none."""
    p = recovery_path(root, ep)
    if not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:
        raise EpisodeError(f"recovery file {p} is truncated or corrupt ({type(e).__name__}: {e}); delete it and "
                           "rerun `python -m floverse_lite recovery`") from e
