"""Recovery samples: the expert's answer from poses off its path (DAgger-like data).

An agent that imitates the expert drifts off the expert's path and meets states the
expert never visited (too close to furniture, facing the wrong way). A recovery sample
is such a state with the expert's answer from it: a pose near an expert waypoint,
perturbed in position (Gaussian, `position_sigma` metres per axis) and heading (uniform
in +-`yaw_range` radians), free for the agent, with the RGB-D view rendered there and the
target re-planned by the same A* expert (with its clearance margin) from the perturbed
position to the episode's goal. With `contact_share` > 0 that share of the poses is drawn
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


def recovery_path(root, ep: Episode, folder: str = "recovery") -> Path:
    """DS/scenes/<scene>/<folder>/<episode_id>.npz (folder "recovery", or a DAgger round's "dagger_<K>")."""
    return Path(root) / "scenes" / ep.scene / folder / f"{ep.episode_id}.npz"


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


def expert_sample(maps: LevelMaps, sim: Simulator, goal_xy, xy, yaw: float) -> dict | None:
    """One labelled sample at world pose (xy (2,), yaw rad), or None where the agent cannot stand or the
    expert finds no way: {"rgb" (H, W, 3) u8, "depth" (H, W) u16 mm, "poses" [x, y, yaw], "targets" (16, 2)
    world positions of the next 16 waypoints of the A* expert (`expert_poses`, with its clearance margin)
    re-planned from xy to goal_xy, the last one repeated past the goal}."""
    if sim.collides(*xy):
        return None
    try:
        path, _, _ = expert_poses(maps, xy, np.asarray(goal_xy, float))
    except FloverseError:
        return None              # off the planning grid, in an obstacle, or cut off from the goal
    if len(path) < 2:
        return None
    fut = np.clip(np.arange(1, HORIZON + 1), 0, len(path) - 1)
    view = sim.render(float(xy[0]), float(xy[1]), yaw, segmentation=False)
    return {"rgb": view.rgb, "depth": np.clip(np.round(view.depth * 1000.0), 0, 65535).astype(np.uint16),
            "poses": [xy[0], xy[1], yaw], "targets": path[fut, :2]}


def save_samples(path, arrays: dict) -> None:
    """Write `arrays` as a compressed .npz, atomically and byte-for-byte reproducibly (fixed zip times)."""
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    atomic_write(path, buf.getvalue())


def train_split(root) -> tuple[dict, int, EpisodeConfig, list[str]]:
    """(dataset.json, its image resolution px, the expert's EpisodeConfig (its clearance margin), the sorted
    train-split scenes with episodes) of the dataset `root`."""
    root = Path(root)
    meta_path = root / "dataset.json"
    if not meta_path.is_file():
        raise EpisodeError(f"{root} is not a FloVerse-lite dataset (no dataset.json)")
    meta = json.loads(meta_path.read_text())
    res = int(meta["config"]["resolution"])
    margin = float(meta["config"].get("episode", {}).get("margin", EpisodeConfig().margin))
    names = sorted(s for s, sp in meta["splits"].items()
                   if sp == "train" and (root / "scenes" / s / "episodes.jsonl").is_file())
    return meta, res, EpisodeConfig(margin=margin), names


def scene_episodes(root, name: str) -> list[Episode]:
    """The episodes of scene `name` in the dataset `root` (its episodes.jsonl)."""
    return [Episode.from_json(json.loads(line))
            for line in (Path(root) / "scenes" / name / "episodes.jsonl").read_text().splitlines()]


def dataset_level_maps(root, scene, level: int, cfg: EpisodeConfig, seed: int = 0) -> LevelMaps:
    """The expert's maps of `scene`'s level, built from the navigable map and floor plan the dataset stored."""
    d = Path(root) / "scenes" / scene.name
    return LevelMaps.build(scene, level, cfg, seed=seed, navmap=NavMap.load(d / f"navmap_{level}.png"),
                           floor_plan=FloorPlan.load(d / f"floorplan_{level}.png"))


def recovery_samples(maps: LevelMaps, sim: Simulator, ep: Episode, poses: np.ndarray, k: int,
                     rng: np.random.Generator, position_sigma: float = 0.3, yaw_range: float = np.pi / 3,
                     max_tries: int = 40, contact_share: float = 0.0) -> dict | None:
    """Up to k recovery samples of one episode (see the module docstring); None when none could be made.

    contact_share: the share of draws made by `contact_pose` (next to an obstacle after a blocked
    motion, facing the goal or the obstacle) instead of the Gaussian perturbation; 0 (the default)
    makes every draw a Gaussian one, from the same generator draws as a dataset collected with it.
    """
    items, source = [], []
    tries = 0
    while len(items) < k and tries < max_tries:
        tries += 1
        i = int(rng.integers(0, max(len(poses) - 1, 1)))
        if contact_share > 0 and rng.random() < contact_share:
            c = contact_pose(sim, poses[i, :2], ep.goal[:2], rng)
            if c is None:
                continue
            xy, yaw = c
        else:
            xy = poses[i, :2] + rng.normal(0.0, position_sigma, 2)
            yaw = float(poses[i, 2] + rng.uniform(-yaw_range, yaw_range))
        got = expert_sample(maps, sim, ep.goal[:2], xy, yaw)
        if got is None:
            continue
        items.append(got)
        source.append(i)
    return pack_samples(items, source) if items else None


def pack_samples(items: list[dict], source, image_hw: tuple[int, int] | None = None) -> dict:
    """The file's arrays (module docstring) from `expert_sample` results and their `source` indices;
    image_hw (H, W) gives the image shape when `items` is empty (K = 0)."""
    H, W = items[0]["depth"].shape if items else image_hw
    stack = lambda key, shape, dt: (np.stack([it[key] for it in items]).astype(dt) if items  # noqa: E731
                                    else np.zeros((0, *shape), dt))
    return {"rgb": stack("rgb", (H, W, 3), np.uint8), "depth": stack("depth", (H, W), np.uint16),
            "poses": stack("poses", (3,), np.float32), "targets": stack("targets", (HORIZON, 2), np.float32),
            "source": np.asarray(source, np.int64).reshape(-1)}


def add_recovery(root, scenes_dir, per_episode: int = 4, seed: int = 0, position_sigma: float = 0.3,
                 yaw_range: float = np.pi / 3, progress: bool = True, contact_share: float = 0.0) -> dict:
    """Write recovery samples for every train-split episode of the dataset `root`; returns counts.

    contact_share: share of samples drawn next to obstacles (`contact_pose`), in [0, 1].
    """
    from tqdm import tqdm

    from .collect import load_episode_npz

    if per_episode < 1:
        raise ValueError(f"per_episode must be >= 1, got {per_episode}")
    if not 0.0 <= contact_share <= 1.0:
        raise ValueError(f"contact_share must lie in [0, 1], got {contact_share}")
    root, scenes_dir = Path(root), Path(scenes_dir)
    _, res, cfg, names = train_split(root)
    made = skipped = 0
    for name in tqdm(names, desc="recovery", unit="scene", disable=not progress):
        if not (scenes_dir / name / "scene.json").is_file():
            raise EpisodeError(f"scene folder {scenes_dir / name} not found: give --scenes the folder the dataset "
                               "was collected from")
        eps = scene_episodes(root, name)
        todo = [e for e in eps if not recovery_path(root, e).is_file()]
        if not todo:
            continue
        scene = load_scene(scenes_dir / name)
        maps, sims = {}, {}
        try:
            for ep in todo:
                L = ep.level
                if L not in maps:
                    maps[L] = dataset_level_maps(root, scene, L, cfg, seed)
                    sims[L] = Simulator(scene, SimConfig(width=res, height=res, segmentation=False), level=L,
                                        level_height=maps[L].navmap.level_height)
                poses = load_episode_npz(root / "scenes" / name / "episodes" / f"{ep.episode_id}.npz")["poses"]
                r = recovery_samples(maps[L], sims[L], ep, poses.astype(float), per_episode,
                                     _rng(seed, ep.episode_id), position_sigma, yaw_range,
                                     contact_share=contact_share)
                if r is None:
                    skipped += 1
                    continue
                save_samples(recovery_path(root, ep), r)
                made += len(r["poses"])
        finally:
            for s in sims.values():
                s.close()
    return {"scenes": len(names), "samples": made, "episodes_without": skipped}


def load_recovery(root, ep: Episode, folder: str = "recovery") -> dict | None:
    """The recovery samples of an episode (folder "recovery", or a DAgger round's "dagger_<K>"), or None
    when it has none."""
    p = recovery_path(root, ep, folder)
    if not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:
        raise EpisodeError(f"recovery file {p} is truncated or corrupt ({type(e).__name__}: {e}); delete it and "
                           "rerun `python -m floverse_lite recovery`") from e
