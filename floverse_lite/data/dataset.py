"""Training samples from collected episodes, as in supp. D (a torch `Dataset`).

"For each waypoint sequence, we sample a starting point every four waypoints,
and each selected start point is then paired with the final waypoint of the
trajectory ... we extract the past 8 waypoints as the historical context and
the next 16 waypoints as the future supervision signal." (supp. D)

One sample is one (episode, t) with t = 0, 4, 8, ... Before the first waypoint
the history repeats state 0; past the last one the future repeats the goal
(`history_mask` and `target_mask` say which entries are real).

The **agent frame** at t: origin at the agent's position p_t, x forward
(along its yaw), y to its left, metres; yaw relative to the agent's yaw.

Shapes of one sample (B is added by a DataLoader; L = history = 8, T = horizon = 16,
H x W the image size, S the floor-plan size):

    rgb            (L, 3, H, W) float32 in [0, 1], states t-7 .. t (oldest first)
    depth          (L, 1, H, W) float32, metres
    history_pose   (L, 3) float32, agent frame at t: [x, y, yaw]
    history_mask   (L,) bool, False where the history was padded
    target         (T, 2) float32, agent frame: positions p_t .. p_t+15 (target[0] = 0)
    target_mask    (T,) bool, False where the future was padded with the goal
    floor_plan     (1, S, S) float32, 1 free, 0 wall (the level's plan resized to S x S)
    pose_world     (3,) float32, world [x, y, yaw] at t
    pose_plan      (3,) float32, [u, v, yaw]: the agent on the resized plan, u = col / S, v = row / S
    goal_point     (2,) float32, agent frame: the episode's goal position
    goal_image     (3, H, W) float32 in [0, 1] (zeros when the episode has none)
    goal_category  str ("" when none)
    goal_mask      (3,) bool, which modalities the episode has, in GOAL_TYPES order (point, object, image)
    goal_type      int, index of the episode's own goal type in GOAL_TYPES
    index          (2,) int64, [episode number in this dataset, t]
"""
from __future__ import annotations

import json
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from .. import validate
from ..errors import EpisodeError
from ..geometry.frames import to_agent_frame
from ..sim.episode import GOAL_TYPES, Episode
from .collect import DATASET_FORMAT, load_episode_npz


class FloVerseDataset(Dataset):
    """Samples of supp. D from a dataset written by `floverse_lite.data.collect` (loaded lazily).

    root: the collect output folder (holding dataset.json). split: "train", "eval" or None (all).
    goal_types: keep only episodes of these goal types (None: all).
    """

    def __init__(self, root, split: str | None = "train", goal_types=None, history: int = 8,
                 horizon: int = 16, stride: int = 4, plan_size: int = 96, cache_episodes: int = 16):
        if split not in (None, "train", "eval"):
            raise ValueError(f"split must be 'train', 'eval' or None (all), not {split!r}")
        if goal_types is not None:
            goal_types = validate.choices("goal_types", goal_types, GOAL_TYPES)
        history, horizon = validate.positive_int("history", history), validate.positive_int("horizon", horizon)
        stride, plan_size = validate.positive_int("stride", stride), validate.image_size("plan_size", plan_size)
        cache_episodes = validate.positive_int("cache_episodes", cache_episodes, minimum=0)
        self.root = Path(root)
        meta_path = self.root / "dataset.json"
        if not meta_path.is_file():
            raise EpisodeError(f"{self.root} is not a FloVerse-lite dataset (no dataset.json); make one with "
                               "`python -m floverse_lite collect --scenes DIR --episodes-per-scene K --out DIR`")
        try:
            self.meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as e:
            raise EpisodeError(f"{meta_path} is not valid JSON ({e})") from e
        if not isinstance(self.meta, dict) or self.meta.get("format") != DATASET_FORMAT:
            raise EpisodeError(f"{meta_path} has format "
                               f"{self.meta.get('format') if isinstance(self.meta, dict) else None!r}, "
                               f"expected {DATASET_FORMAT!r}")
        if not isinstance(self.meta.get("splits"), dict):
            raise EpisodeError(f"{meta_path} has no 'splits' of its scenes; recollect the dataset")
        self.history, self.horizon, self.stride, self.plan_size = history, horizon, stride, plan_size
        self.episodes: list[Episode] = []
        for scene, sp in sorted(self.meta["splits"].items()):
            if split is not None and sp != split:
                continue
            path = self.root / "scenes" / scene / "episodes.jsonl"
            if not path.is_file():
                continue   # not collected (yet), e.g. another shard's scene
            for k, line in enumerate(path.read_text().splitlines()):
                try:
                    ep = Episode.from_json(json.loads(line))
                except (json.JSONDecodeError, AttributeError, EpisodeError) as e:
                    raise EpisodeError(f"{path} line {k + 1} is not an episode record ({type(e).__name__}: {e});"
                                       " rerun the collect command to remake it") from e
                if goal_types is None or ep.goal_type in goal_types:
                    self.episodes.append(ep)
        # (episode number, t) for t = 0, stride, 2 * stride, ... before the last waypoint
        self.index = [(e, t) for e, ep in enumerate(self.episodes)
                      for t in range(0, max(ep.n_waypoints - 1, 1), stride)]
        self._cache: OrderedDict = OrderedDict()
        self._cache_size = cache_episodes
        self._plans: dict = {}

    def __len__(self) -> int:
        return len(self.index)

    def episode_arrays(self, e: int) -> dict[str, np.ndarray]:
        """The arrays of episode number `e` (rgb, depth in mm, poses, goal_rgb), cached."""
        if e in self._cache:
            self._cache.move_to_end(e)
            return self._cache[e]
        ep = self.episodes[e]
        arrays = load_episode_npz(self.root / "scenes" / ep.scene / "episodes" / f"{ep.episode_id}.npz")
        if len(arrays["poses"]) != ep.n_waypoints:
            raise EpisodeError(f"episode {ep.episode_id}: its file has {len(arrays['poses'])} waypoints, "
                               f"episodes.jsonl says {ep.n_waypoints}")
        self._cache[e] = arrays
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def floor_plan(self, scene: str, level: int) -> tuple[np.ndarray, dict]:
        """(S, S) float32 plan (1 free, 0 wall) and its JSON (resolution, origin, shape), cached."""
        key = (scene, level)
        if key not in self._plans:
            import cv2

            from ..geometry.grid import load_raster

            img, frame, _ = load_raster(self.root / "scenes" / scene / f"floorplan_{level}.png")
            small = cv2.resize(img, (self.plan_size, self.plan_size), interpolation=cv2.INTER_AREA)
            self._plans[key] = (small.astype(np.float32) / 255.0, frame)
        return self._plans[key]

    def __getitem__(self, i: int) -> dict:
        e, t = self.index[i]
        ep = self.episodes[e]
        a = self.episode_arrays(e)
        n, L, T = ep.n_waypoints, self.history, self.horizon
        hist = np.arange(t - L + 1, t + 1)                       # (L,) waypoint numbers, oldest first
        hist_mask = hist >= 0
        hist = np.clip(hist, 0, n - 1)
        fut = np.arange(t, t + T)                                 # (T,)
        fut_mask = fut < n
        fut = np.clip(fut, 0, n - 1)
        poses = a["poses"].astype(np.float64)                     # (N, 3) world
        here = poses[t]
        rgb = a["rgb"][hist].astype(np.float32).transpose(0, 3, 1, 2) / 255.0       # (L, 3, H, W)
        depth = a["depth"][hist].astype(np.float32)[:, None] / 1000.0                # (L, 1, H, W) metres
        hist_pose = to_agent_frame(poses[hist], here)                                # (L, 3)
        target = to_agent_frame(poses[fut], here)[:, :2]                             # (T, 2)
        plan, frame = self.floor_plan(ep.scene, ep.level)
        rc = frame.world_to_pixel(here[:2])                                          # full-size pixel (row, col)
        pose_plan = np.array([rc[1] / frame.shape[1], rc[0] / frame.shape[0], here[2]])
        goal = to_agent_frame(np.array([[ep.goal[0], ep.goal[1], 0.0]]), here)[0, :2]
        h, w = rgb.shape[-2:]
        goal_rgb = a.get("goal_rgb")
        goal_image = (goal_rgb.astype(np.float32).transpose(2, 0, 1) / 255.0 if goal_rgb is not None
                      else np.zeros((3, h, w), np.float32))
        has = np.array([True, bool(ep.category), goal_rgb is not None])
        return {
            "rgb": torch.from_numpy(rgb), "depth": torch.from_numpy(depth),
            "history_pose": torch.from_numpy(hist_pose.astype(np.float32)),
            "history_mask": torch.from_numpy(hist_mask),
            "target": torch.from_numpy(target.astype(np.float32)), "target_mask": torch.from_numpy(fut_mask),
            "floor_plan": torch.from_numpy(plan[None].copy()),
            "pose_world": torch.from_numpy(here.astype(np.float32)),
            "pose_plan": torch.from_numpy(pose_plan.astype(np.float32)),
            "goal_point": torch.from_numpy(goal.astype(np.float32)),
            "goal_image": torch.from_numpy(goal_image), "goal_category": ep.category,
            "goal_mask": torch.from_numpy(has), "goal_type": GOAL_TYPES.index(ep.goal_type),
            "index": torch.tensor([e, t], dtype=torch.int64),
        }

