"""Collect the FloVerse-lite dataset: expert episodes with RGB-D at every waypoint (paper §3.3).

`python -m floverse_lite collect --scenes DIR --episodes-per-scene K --out OUT`
writes, for every scene folder in DIR (a kit scene: `mesh.glb` + `scene.json`):

    OUT/dataset.json                      settings, the split of every scene, categories seen/unseen
    OUT/scenes/<scene>/floorplan_<L>.png/.json   floor plan of level L (supp. A)
    OUT/scenes/<scene>/navmap_<L>.png/.json      navigable map of level L (supp. B), + _raw
    OUT/scenes/<scene>/objects_<L>.json          object goals with viewpoints (supp. C)
    OUT/scenes/<scene>/rooms_<L>.json            the level's typed rooms, where the scene has them
    OUT/scenes/<scene>/episodes/<id>.npz         rgb (N, H, W, 3) uint8, depth (N, H, W) uint16 mm,
                                                 poses (N, 3) float32 world [x, y, yaw]; goal_rgb (H, W, 3)
                                                 uint8 for object and image episodes
    OUT/scenes/<scene>/episodes.jsonl            one `Episode` record per line
    OUT/scenes/<scene>/report.json               episodes made, and those that could not be, with why

Splits are by scene, so no eval scene is seen in training; categories in
`floverse_lite.geometry.catalogue.UNSEEN_CATEGORIES` are never goals in the train split.
A scene's split is decided by its name alone (`scene_split`: eval when
crc32(name) mod `eval_every` is `eval_every - 1`, about one scene in
`eval_every`), never by which other scenes are in the folder, and once
`dataset.json` records it, it is kept: adding scenes and rerunning never moves
an eval scene into training.

Every file is written atomically and every episode is a pure function of
(seed, scene, level, index), so a killed run rerun with the same command skips
what is done and ends with exactly the files an uninterrupted run writes.
`dataset.json` is also the dataset's manifest (`floverse_lite.provenance`):
its settings and the expert's fingerprint (the kit's version and the sources
that draw and render episodes). A rerun into an existing dataset folder
- refuses (EpisodeError, nothing touched, every difference named) when the
  settings or the expert differ from those in its `dataset.json`, except
  `episodes_per_scene`, which may grow or shrink: scenes are then redone,
  reusing every episode file that is still valid; a folder without episodes
  yet is fresh, and `overwrite` clears the dataset first;
- skips a finished scene only when its report was made with the same settings
  and each of its episode files reads back complete, of this very episode and
  of the right image size; a corrupt or stale file is remade;
- retries scenes that failed in an earlier run.
A scene that cannot be used (a bad scene folder, a simulator error, whatever
the cause) gets a `report.json` with `error` and is skipped; the run goes on.
`shard=(i, n)` takes every n-th scene starting at i, for cluster job arrays.
"""
from __future__ import annotations

import io
import json
import zipfile
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .. import validate
from ..errors import EpisodeError, FloverseError
from ..fileio import atomic_write, atomic_write_json
from ..provenance import check_manifest, clear_folder, kit_fingerprint, kit_version, write_manifest
from ..geometry.catalogue import UNSEEN_CATEGORIES
from ..geometry.level import LevelGeometry, save_level
from ..geometry.sceneio import load_scene
from ..sim.episode import GOAL_TYPES, Episode
from ..sim.simulator import SimConfig, Simulator
from .episodes import EpisodeConfig, LevelMaps, episode_rng, sample_episode

DATASET_FORMAT = "floverse-lite-dataset/1"


@dataclass(frozen=True)
class CollectConfig:
    """What to collect (image size in pixels, distances in metres)."""

    episodes_per_scene: int = 10
    goal_types: tuple[str, ...] = GOAL_TYPES       # cycled over the episodes of a scene
    resolution: int = 96                           # rendered images are resolution x resolution
    seed: int = 0
    eval_every: int = 5                            # about one scene in 5 goes to eval (see scene_split)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)

    def __post_init__(self):
        validate.positive_int("episodes_per_scene", self.episodes_per_scene)
        object.__setattr__(self, "goal_types", validate.choices("goal_types", self.goal_types, GOAL_TYPES))
        validate.image_size("resolution", self.resolution)
        validate.seed("seed", self.seed)
        validate.positive_int("eval_every", self.eval_every)
        if not isinstance(self.episode, EpisodeConfig):
            raise ValueError(f"episode must be an EpisodeConfig, not {type(self.episode).__name__}")


def scene_split(name: str, eval_every: int) -> str:
    """"eval" when crc32(name) mod `eval_every` == `eval_every` - 1, else "train".

    A function of the scene's name alone, so a scene's split never depends on
    which other scenes are collected with it (the sample scenes: apartment_0012
    is eval, the other four train).
    """
    eval_every = validate.positive_int("eval_every", eval_every)
    return "eval" if zlib.crc32(name.encode()) % eval_every == eval_every - 1 else "train"


def scene_splits(names: list[str], eval_every: int, recorded: dict | None = None) -> dict[str, str]:
    """{scene: "train" | "eval"}: the `recorded` split where there is one, else `scene_split`.

    Scenes in `recorded` but not in `names` keep their entry, so a split once written is never lost.
    """
    out = dict(recorded or {})
    for n in sorted(names):
        if out.get(n) not in ("train", "eval"):
            out[n] = scene_split(n, eval_every)
    return dict(sorted(out.items()))


def find_scenes(scenes_dir: str | Path) -> list[Path]:
    """Scene folders (those holding a scene.json) directly under `scenes_dir`, sorted by name."""
    d = Path(scenes_dir)
    if not d.is_dir():
        raise EpisodeError(f"scene folder {d} does not exist")
    found = sorted(p for p in d.iterdir() if (p / "scene.json").is_file())
    if not found:
        raise EpisodeError(f"{d} holds no scene folders (folders with a scene.json); make some with "
                           "`python -m floverse_lite scenes --n 10 --out DIR`")
    return found


def collect(scenes_dir, out_dir, config: CollectConfig | None = None, workers: int = 1,
            shard: tuple[int, int] = (0, 1), progress: bool = True, overwrite: bool = False) -> dict:
    """Collect episodes for the scenes of `scenes_dir` into `out_dir` (see the module docstring).

    overwrite: first clear the dataset (dataset.json and scenes/, with any recovery and DAgger files),
    and say so on stderr; without it a rerun with other settings or a changed expert is refused.

    Returns a summary: {"scenes": n, "episodes": n, "failed": n, "frames": n, "by_type": {...}}.
    """
    cfg = config or CollectConfig()
    if not isinstance(cfg, CollectConfig):
        raise ValueError(f"config must be a CollectConfig, not {type(cfg).__name__}")
    workers = validate.positive_int("workers", workers)
    try:
        i, n = (int(v) for v in shard)
    except (TypeError, ValueError):
        raise ValueError(f"shard must be a pair (i, N) of whole numbers, not {shard!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"shard must be i/N with 0 <= i < N, got {i}/{n}")
    if overwrite and n > 1:
        raise ValueError("overwrite would clear the scenes of the other shards: clear the dataset once before "
                         "starting the shards")
    scenes = find_scenes(scenes_dir)
    out = validate.writable_dir(out_dir, "dataset folder")
    if overwrite:
        clear_folder(out, DATASET_FILES)
    recorded = _check_existing(out / "dataset.json", cfg)
    for p in scenes:   # a scene finished before whose split dataset.json lacks (e.g. it was deleted): keep it
        if p.name not in recorded:
            old = _recorded_split(out / "scenes" / p.name / "report.json")
            if old:
                recorded[p.name] = old
    splits = scene_splits([p.name for p in scenes], cfg.eval_every, recorded)
    write_manifest(out / "dataset.json", {
        "format": DATASET_FORMAT, "config": _jsonable(asdict(cfg)), "fingerprint": expert_fingerprint(),
        "kit": kit_version(), "splits": splits,
        "unseen_categories": list(UNSEEN_CATEGORIES), "margin": cfg.episode.margin,
        "waypoint_spacing": cfg.episode.waypoint_spacing, "resolution": cfg.resolution})
    notes = []
    if "eval" not in splits.values():
        notes.append(f"note: none of the {len(splits)} scenes is in the eval split (a scene is eval when "
                     f"crc32(name) mod {cfg.eval_every} == {cfg.eval_every - 1}); add scenes for an eval split")
    mine = scenes[i::n]
    jobs = [(str(p), str(out / "scenes" / p.name), splits[p.name], cfg) for p in mine]
    results = []
    bar = _progress(len(jobs), progress)
    try:
        if workers > 1 and len(jobs) > 1:
            import multiprocessing as mp

            # workers ignore Ctrl-C: the main process alone gets it, stops them, and the user sees one line
            with mp.get_context("spawn").Pool(min(workers, len(jobs)), initializer=_ignore_sigint) as pool:
                for r in pool.imap_unordered(_collect_scene_job, jobs):
                    results.append(r)
                    bar.update(1)
                    bar.set_postfix(episodes=sum(x["episodes"] for x in results))
        else:
            for job in jobs:
                results.append(_collect_scene_job(job))
                bar.update(1)
                bar.set_postfix(episodes=sum(x["episodes"] for x in results))
    finally:   # close the bar before an error (Ctrl-C) is printed, so that it gets a line of its own
        bar.close()
    summary = {"scenes": len(results), "episodes": sum(r["episodes"] for r in results),
               "failed": sum(r["failed"] for r in results), "frames": sum(r["frames"] for r in results),
               "by_type": {g: sum(r["by_type"].get(g, 0) for r in results) for g in cfg.goal_types},
               "errors": [r["error"] for r in results if r.get("error")], "notes": notes}
    return summary


# settings that may differ between runs into one dataset folder (the rest must match dataset.json)
RESUMABLE_SETTINGS = ("episodes_per_scene",)
# what `overwrite` clears: the dataset's manifest and every scene's files (episodes, recovery, DAgger rounds)
DATASET_FILES = ("dataset.json", "scenes", "dagger_*.json")
# dataset.json fields that are derived from the config, grow with the scenes or say how it ran
DATASET_FREE = ("format", "kit", "splits", "unseen_categories", "margin", "waypoint_spacing", "resolution",
                *(f"config.{k}" for k in RESUMABLE_SETTINGS))


def expert_fingerprint() -> dict:
    """What identifies the expert that makes a dataset's episodes (`provenance.kit_fingerprint`): the
    kit's version and the sources of episode drawing (`data.episodes`) and rendering (this module)."""
    return kit_fingerprint("expert", (sample_episode, render_episode))


def _check_existing(meta_path: Path, cfg: CollectConfig) -> dict:
    """The splits recorded in an existing dataset.json ({} when there is none).

    Raises EpisodeError, before anything is written, when the file is not a dataset's, or when the
    dataset holds episodes made with other settings (see RESUMABLE_SETTINGS) or another expert
    (`provenance.check_manifest`: every difference named). A dataset without episodes yet is fresh.
    """
    if not meta_path.exists():
        return {}
    where = meta_path.parent
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise EpisodeError(f"{meta_path} is not valid JSON ({e}); delete it to recollect {where}, or give "
                           "another --out") from e
    if not isinstance(meta, dict) or meta.get("format") != DATASET_FORMAT:
        raise EpisodeError(f"{meta_path} is not a FloVerse-lite dataset's (format "
                           f"{meta.get('format') if isinstance(meta, dict) else None!r}); give another --out")
    if not isinstance(meta.get("config"), dict):
        raise EpisodeError(f"{meta_path} records no settings (no config), so nothing can be added to {where}: "
                           "give another --out for a new dataset, or rerun with --overwrite to clear it first")
    new = {"format": DATASET_FORMAT, "config": _jsonable(asdict(cfg)), "fingerprint": expert_fingerprint()}
    has_episodes = any(where.glob("scenes/*/report.json")) or any(where.glob("scenes/*/episodes/*.npz"))
    check_manifest(meta_path, new, has_episodes, ignore=DATASET_FREE, what="a dataset", error=EpisodeError)
    splits = meta.get("splits", {})
    return {k: v for k, v in splits.items() if v in ("train", "eval")} if isinstance(splits, dict) else {}


def _recorded_split(report_path: Path) -> str | None:
    """The split a scene's report.json records, or None."""
    try:
        split = json.loads(report_path.read_text())["summary"]["split"]
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
        return None
    return split if split in ("train", "eval") else None


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _collect_scene_job(job) -> dict:
    scene_path, out_dir, split, cfg = job
    name = Path(scene_path).name
    try:
        return collect_scene(scene_path, out_dir, split, cfg)
    except Exception as e:   # a scene that cannot be used is reported in its report.json, the run goes on
        why = str(e) if isinstance(e, FloverseError) else f"{type(e).__name__}: {e}"
        summary = {"scene": name, "split": split, "episodes": 0, "failed": cfg.episodes_per_scene, "frames": 0,
                   "by_type": {}, "error": f"{name}: {' '.join(why.split())}"}
        try:
            atomic_write_json(Path(out_dir) / "report.json", {"config": _jsonable(asdict(cfg)),
                                                              "error": summary["error"], "summary": summary})
        except OSError:
            pass   # the output folder itself is the problem: the summary still names the scene
        return summary


def collect_scene(scene_path, out_dir, split: str, cfg: CollectConfig) -> dict:
    """Collect one scene's maps and episodes into `out_dir`; resumes where a killed run stopped."""
    out = Path(out_dir)
    report_path = out / "report.json"
    if report_path.is_file() and _finished(out, cfg, split):   # finished before, and checked: skip it
        return json.loads(report_path.read_text())["summary"]
    for stale in out.glob("**/.*.tmp"):   # temporary files of a killed run: never part of the result
        stale.unlink()
    scene = load_scene(scene_path)
    n_levels = max(1, len(scene.levels))
    maps = {}
    for level in range(n_levels):
        m = LevelMaps.build(scene, level, cfg.episode, seed=cfg.seed)
        save_level(out, LevelGeometry(level, m.floor_plan, m.navmap, m.goals, m.rooms))   # as `floorplan` does
        maps[level] = m
    sim_cfg = SimConfig(width=cfg.resolution, height=cfg.resolution, segmentation=False)
    sims = {}
    records, failures, frames = [], [], 0
    try:
        for k in range(cfg.episodes_per_scene):
            level = k % n_levels
            goal_type = cfg.goal_types[k % len(cfg.goal_types)]
            eid = f"{scene.name}_L{level}_{k:04d}_{goal_type}"
            try:
                ep, poses = sample_episode(maps[level], goal_type, episode_rng(cfg.seed, scene.name, level, k),
                                           eid, split)
            except EpisodeError as e:
                failures.append({"index": k, "episode_id": eid, "goal_type": goal_type, "reason": str(e)})
                continue
            npz = out / "episodes" / f"{eid}.npz"
            if not _valid_npz(npz, ep, cfg.resolution):
                if level not in sims:
                    sims[level] = Simulator(scene, sim_cfg, level=level, level_height=maps[level].navmap.level_height)
                save_episode_npz(npz, ep, *render_episode(sims[level], ep, poses))
            records.append(ep)
            frames += len(poses)
    finally:
        for s in sims.values():
            s.close()
    lines = "".join(json.dumps(r.to_json()) + "\n" for r in records)
    atomic_write(out / "episodes.jsonl", lines.encode())
    by_type = {g: sum(r.goal_type == g for r in records) for g in cfg.goal_types}
    summary = {"scene": scene.name, "split": split, "episodes": len(records), "failed": len(failures),
               "frames": frames, "by_type": by_type}
    atomic_write_json(report_path, {"config": _jsonable(asdict(cfg)), "made": [r.episode_id for r in records],
                                    "failures": failures, "summary": summary})
    return summary


def render_episode(sim: Simulator, ep: Episode, poses: np.ndarray):
    """RGB-D at every expert pose, and the goal image for object/image episodes.

    Returns (rgb (N, H, W, 3) uint8, depth_mm (N, H, W) uint16, poses (N, 3) float32, goal_rgb or None).
    """
    rgb, depth = [], []
    for x, y, yaw in poses:
        o = sim.render(x, y, yaw, segmentation=False)
        rgb.append(o.rgb)
        depth.append(o.depth)
    goal_rgb = None
    if ep.goal_view is not None:
        goal_rgb = sim.render(*ep.goal_view, segmentation=False).rgb
    depth_mm = np.clip(np.rint(np.stack(depth) * 1000.0), 0, 65535).astype(np.uint16)
    return np.stack(rgb), depth_mm, poses.astype(np.float32), goal_rgb


def save_episode_npz(path, episode: Episode, rgb, depth_mm, poses, goal_rgb=None) -> None:
    """Write one episode's arrays as a compressed .npz, atomically and byte-for-byte reproducibly.

    The episode record is stored too (`episode`: its JSON as uint8 bytes), so a
    rerun can tell a finished file of this very episode from a stale one.
    """
    record = np.frombuffer(json.dumps(episode.to_json(), sort_keys=True).encode(), np.uint8)
    arrays = {"rgb": rgb, "depth": depth_mm, "poses": poses, "episode": record}
    if goal_rgb is not None:
        arrays["goal_rgb"] = goal_rgb
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, a in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))  # fixed time: same bytes
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w") as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(a), allow_pickle=False)
    atomic_write(path, buf.getvalue())


def load_episode_npz(path) -> dict[str, np.ndarray]:
    """Read an episode's arrays; EpisodeError names the file when it is missing, truncated or incomplete."""
    path = Path(path)
    if not path.is_file():
        raise EpisodeError(f"episode file {path} does not exist; rerun `python -m floverse_lite collect` to make it")
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except Exception as e:   # zipfile.BadZipFile, EOFError, ValueError, ... for damaged files
        raise EpisodeError(f"episode file {path} is truncated or corrupt ({type(e).__name__}: {e}); delete it "
                           "and rerun the same collect command to remake it") from e
    missing = {"rgb", "depth", "poses"} - set(out)
    if missing:
        raise EpisodeError(f"episode file {path} lacks {sorted(missing)}")
    n = len(out["poses"])
    if out["rgb"].shape[0] != n or out["depth"].shape[0] != n:
        raise EpisodeError(f"episode file {path}: rgb, depth and poses disagree in length")
    return out


def _finished(out: Path, cfg: CollectConfig, split: str) -> bool:
    """True when the scene in `out` was finished with these settings and every episode file checks out."""
    try:
        rep = json.loads((out / "report.json").read_text())
        if rep.get("error") or rep.get("config") != _jsonable(asdict(cfg)) or rep["summary"]["split"] != split:
            return False
        lines = (out / "episodes.jsonl").read_text().splitlines()
        records = [Episode.from_json(json.loads(line)) for line in lines]
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError):
        return False   # a damaged report or record list: redo the scene (valid episode files are kept)
    if [r.episode_id for r in records] != rep.get("made"):
        return False
    return all(_valid_npz(out / "episodes" / f"{r.episode_id}.npz", r, cfg.resolution) for r in records)


def _valid_npz(path: Path, episode: Episode, resolution: int | None = None) -> bool:
    """True when `path` is a complete file of exactly this episode (same record) at `resolution` px."""
    if not path.is_file():
        return False
    try:
        a = load_episode_npz(path)
    except EpisodeError:
        return False
    stored = a.get("episode")
    want = json.dumps(episode.to_json(), sort_keys=True).encode()
    if stored is None or stored.tobytes() != want or len(a["poses"]) != episode.n_waypoints:
        return False
    if resolution is not None:
        n, r = episode.n_waypoints, resolution
        if a["rgb"].shape != (n, r, r, 3) or a["depth"].shape != (n, r, r):
            return False
        if (episode.goal_view is not None) != ("goal_rgb" in a):
            return False
    return True


def _jsonable(d):
    return json.loads(json.dumps(d, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="scenes", unit="scene", disable=not enabled)
