"""Training samples for the planner, prepared once from a collected dataset and held in memory.

One sample is (episode, t) for t = 0, 4, 8, ... (supp. D, as `data.dataset.FloVerseDataset`),
with what `ThreeDiffPlanner` reads (see `models.planner` for the batch layout):

- the frames t, t - s, ..., t - (L-1) s (s = `history_stride`; before the episode start
  the history is masked), RGB and depth resized to the config's image size (INTER_AREA),
  their poses in the agent frame at t;
  all built by the functions the policy uses in closed loop (`models.inputs`), so a sample's
  condition is the one the evaluator computes from the same frames, poses and goal;
- the target: the next T = 16 positions p_{t+1} .. p_{t+16} in the agent frame at t
  (past the end of the episode the goal repeats, so the planner learns to stop);
- the goal point (agent frame), the goal image (object and image episodes), the label
  embedding of the category (object episodes), which modalities the episode has;
- the walked path (`path_points` > 0): the expert's last waypoints as `models.inputs.path_input` reads them;
- the floor-plan view: the route sub-goal (always computed: object and image samples
  get it only in half of the batches, as "goal position given"), the egocentric crop
  or the scene's global plan.

Only every 4th waypoint's frame is kept (history strides are multiples of 4), as uint8
RGB and float16 depth, so a few thousand episodes fit in memory.
`held_out_scenes` picks every 10th train scene (sorted) for the held-out loss: eval-split
scenes are never read here.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from .. import validate
from ..data.collect import load_episode_npz
from ..data.rooms import load_rooms
from ..errors import EpisodeError
from ..geometry.floorplan import FloorPlan
from ..geometry.frames import to_agent_frame
from ..geometry.typedrooms import goal_weights
from ..models.inputs import depth_input, goal_point_input, history_input, image_input, path_input, route_input
from ..models.labels import EMBED_DIM, LabelEmbeddings
from ..models.planner import PlannerConfig
from ..models.planviews import EgocentricView, RouteField, global_view, plan_image_view, uses_route
from ..sim.episode import Episode

DAGGER_PATHS = ("walked", "none")   # a DAgger state's walked-path input: its own path, or the position repeated

STRIDE = 4   # waypoints between samples (supp. D)


def train_scenes(root) -> list[str]:
    """The train-split scenes of a dataset that have episodes, sorted."""
    root = Path(root)
    meta_path = root / "dataset.json"
    if not meta_path.is_file():
        raise EpisodeError(f"{root} is not a FloVerse-lite dataset (no dataset.json); make one with "
                           "`python -m floverse_lite collect --scenes DIR --episodes-per-scene K --out DIR`")
    meta = json.loads(meta_path.read_text())
    return sorted(s for s, sp in meta["splits"].items()
                  if sp == "train" and (root / "scenes" / s / "episodes.jsonl").is_file())


def held_out_scenes(scenes: list[str], every: int = 10) -> list[str]:
    """Every `every`-th scene of the sorted train scenes (at least one when there are two or more)."""
    s = sorted(scenes)
    out = [n for i, n in enumerate(s) if i % every == every - 1]
    return out or (s[-1:] if len(s) >= 2 else [])


class PlannerSamples:
    """The samples of the given scenes of a dataset, as arrays (see the module docstring).

    root: a collected dataset; scenes: scene names (from `train_scenes`); config: the PlannerConfig.
    max_episodes: use at most this many episodes (None: all). progress: a tqdm bar.
    recovery: add the episodes' recovery samples (`data.recovery`, written by `python -m floverse_lite
        recovery`): each a sample with only its current frame (history masked) and the re-planned target.
    dagger: add DAgger rounds 1..dagger (`evaluation.dagger`, files in the recovery format under
        dagger_<K>/, written by `python -m floverse_lite dagger`), read as recovery samples.
    dagger_path: the walked-path input of a DAgger state (`path_points` > 0): "walked", the agent's own path
        (the poses of its inferences up to the state, as the policy keeps them in closed loop), or "none",
        the current position repeated as for recovery samples (how the round-1 planner of docs/threediff.md
        is trained).
    image_room_weights: {episode id: (len(ROOM_TYPES),) weights} of the image episodes, the rooms channel of an
        image goal (`train.roomguess.image_room_weights`); required with `PlannerConfig.image_rooms`, whose
        crops then hold one more channel: the rooms shaded by those weights (zeros for the other episodes),
        which `batch` swaps in for the category's where the image goal is drawn.
    """

    def __init__(self, root, scenes, config: PlannerConfig, max_episodes: int | None = None, progress=False,
                 recovery: bool = False, dagger: int = 0, dagger_path: str = "walked",
                 image_room_weights: dict | None = None):
        from ..data.recovery import load_recovery

        from tqdm import tqdm

        self.config = c = config
        self.dagger_path = validate.check_choice("dagger_path", dagger_path, DAGGER_PATHS)
        if c.image_rooms and image_room_weights is None:
            raise ValueError("a planner with image_rooms needs image_room_weights (train.roomguess) for its samples")
        root = Path(root)
        S, L, s = c.image_size, c.history, c.history_stride
        if s % STRIDE:
            raise ValueError(f"history_stride must be a multiple of {STRIDE}, got {s}")
        labels = LabelEmbeddings()
        episodes: list[Episode] = []
        for scene in scenes:
            path = root / "scenes" / scene / "episodes.jsonl"
            episodes += [Episode.from_json(json.loads(line)) for line in path.read_text().splitlines()]
        if max_episodes is not None:
            episodes = episodes[:max_episodes]
        if not episodes:
            raise EpisodeError(f"no episodes in scenes {list(scenes)[:5]}... of {root}")
        rgb, depth, plans, goal_images = [], [], [], [np.zeros((S, S, 3), np.uint8)]
        plan_index: dict = {}
        cols = {k: [] for k in ("frames", "hist_pose", "hist_mask", "target", "goal_point", "route", "ego",
                                "plan", "episode", "path")}
        ep_avail, ep_label, ep_goal_image = [], [], []
        n_recovery = n_dagger = 0
        folders = (["recovery"] if recovery else []) + [f"dagger_{k}" for k in range(1, dagger + 1)]
        if dagger < 0:
            raise ValueError(f"dagger must be >= 0 (the number of DAgger rounds to add), got {dagger}")
        missing = [f for f in folders[int(recovery):]
                   if not any((root / "scenes" / sc / f).is_dir() for sc in scenes)]
        if missing:
            raise EpisodeError(f"{root} has no {missing[0]}/ in these scenes: run `python -m floverse_lite dagger "
                               f"--round {missing[0].split('_')[1]}` first, or add fewer rounds")
        for e, ep in enumerate(tqdm(episodes, desc="samples", unit="ep", disable=not progress)):
            a = load_episode_npz(root / "scenes" / ep.scene / "episodes" / f"{ep.episode_id}.npz")
            poses = a["poses"].astype(np.float64)
            n = len(poses)
            keep = np.arange(0, n, STRIDE)                                  # waypoints whose frames are kept
            first = len(rgb)
            for i in keep:
                rgb.append(image_input(a["rgb"][i], S))
                depth.append(depth_input(a["depth"][i].astype(np.float32) / 1000.0, S).astype(np.float16))
            key = (ep.scene, ep.level)
            if key not in plan_index:
                plan = FloorPlan.load(root / "scenes" / ep.scene / f"floorplan_{ep.level}.png")
                plan_index[key] = (len(plans), plan)
                plans.append((global_view(plan, c.plan_size) * 255).astype(np.uint8) if c.plan_view == "global"
                             else None)
            pi, plan = plan_index[key]
            route = RouteField(plan, ep.goal[:2]) if uses_route(c.plan_view) else None
            ego = ego_image = None
            if plan_image_view(c.plan_view) == "egocentric":
                rooms, weights = _room_inputs(root, ep, c)
                ego = EgocentricView(plan, c.plan_size, c.ego_resolution, rooms, weights)
                if c.image_rooms and ep.goal_type == "image":     # the rooms the goal view suggests
                    if ep.episode_id not in image_room_weights:
                        raise EpisodeError(f"no image_room_weights for image episode {ep.episode_id}")
                    ego_image = EgocentricView(plan, c.plan_size, c.ego_resolution, rooms,
                                               image_room_weights[ep.episode_id])
            has_img = "goal_rgb" in a
            if has_img:
                goal_images.append(image_input(a["goal_rgb"], S))
            ep_goal_image.append(len(goal_images) - 1 if has_img else 0)
            ep_avail.append([True, bool(ep.category), has_img])
            ep_label.append(labels.vector(ep.category) if ep.category else np.zeros(EMBED_DIM, np.float32))
            for t in range(0, max(n - 1, 1), STRIDE):
                here = poses[t]
                hist = t - s * np.arange(L - 1, -1, -1)                     # (L,) oldest first
                hist = hist[hist >= 0]                                       # the frames the episode has
                index, mask, rel = history_input(poses[hist], L, here)       # padded as at inference
                cols["frames"].append(first + hist[index] // STRIDE)
                cols["hist_mask"].append(mask)
                cols["hist_pose"].append(rel)
                fut = np.clip(np.arange(t + 1, t + 1 + c.horizon), 0, n - 1)
                cols["target"].append(to_agent_frame(poses[fut, :2], here))
                cols["path"].append(path_input(poses[:t + 1, :2], here, c.path_points))
                _add_goal_and_plan(cols, here, ep.goal[:2], route, ego, c, pi, e, poses[:t + 1, :2], ego_image)
            for folder in folders:
                rec = load_recovery(root, ep, folder)
                m = 0 if rec is None else len(rec["poses"])
                n_dagger += m if folder != "recovery" else 0
                n_recovery += m
                self._add_current_frame_samples(cols, rgb, depth, rec, m, ep, route, ego, pi, e, ego_image)
        self.n_recovery = n_recovery                                        # recovery (and DAgger) samples among them
        self.n_dagger = n_dagger                                            # DAgger samples among those
        self.episodes = episodes
        self.rgb, self.depth = np.stack(rgb), np.stack(depth)               # (Nf, S, S, 3) u8, (Nf, S, S) f16
        self.goal_images = np.stack(goal_images)                            # (Ng, S, S, 3) u8
        self.global_plans = np.stack(plans) if c.plan_view == "global" else None
        self.ego = np.stack(cols.pop("ego")) if plan_image_view(c.plan_view) == "egocentric" else None
        cols.pop("ego", None)
        self.frames = np.stack(cols["frames"]).astype(np.int64)            # (N, L)
        self.hist_mask = np.stack(cols["hist_mask"])                        # (N, L) bool
        self.hist_pose = np.stack(cols["hist_pose"]).astype(np.float32)    # (N, L, 3)
        self.target = np.stack(cols["target"]).astype(np.float32)          # (N, T, 2)
        self.goal_point = np.stack(cols["goal_point"]).astype(np.float32)  # (N, 2)
        self.route = np.stack(cols["route"]).astype(np.float32)            # (N, 3)
        self.path = np.stack(cols["path"]).astype(np.float32)              # (N, K, 2), K = path_points (may be 0)
        self.plan_idx = np.asarray(cols["plan"], np.int64)
        self.episode = np.asarray(cols["episode"], np.int64)
        self.available = np.asarray(ep_avail, bool)[self.episode]          # (N, 3)
        self.label = np.asarray(ep_label, np.float32)                       # (E, 384)
        self.goal_image_idx = np.asarray(ep_goal_image, np.int64)          # (E,)

    def _add_current_frame_samples(self, cols, rgb, depth, rec, n, ep, route, ego, pi, e, ego_image=None):
        """Append the first n samples of a recovery-format file `rec` of episode ep (plan index pi, episode
        index e) to the columns and frame lists: current frame only, the history masked; the walked path is
        the closed-loop one for DAgger states (their file's `visited` poses), none for recovery samples."""
        c = self.config
        S, L = c.image_size, c.history
        for j in range(n):
            here = rec["poses"][j].astype(np.float64)
            f = len(rgb)
            rgb.append(image_input(rec["rgb"][j], S))
            depth.append(depth_input(rec["depth"][j].astype(np.float32) / 1000.0, S).astype(np.float16))
            index, mask, rel = history_input(here[None], L, here)        # only the current frame
            cols["frames"].append(np.full(L, f))
            cols["hist_mask"].append(mask)
            cols["hist_pose"].append(rel)
            cols["target"].append(to_agent_frame(rec["targets"][j].astype(np.float64), here))
            # the walked path: a DAgger state has the agent's own (the poses of its inferences up to this one, as
            # the policy keeps them in closed loop); a recovery sample has none, as its history
            own = "visited" in rec and self.dagger_path == "walked"
            walked = rec["visited"][:int(rec["source"][j]) + 1, :2] if own else here[None, :2]
            cols["path"].append(path_input(walked, here, c.path_points))
            _add_goal_and_plan(cols, here, ep.goal[:2], route, ego, c, pi, e, walked, ego_image)

    def __len__(self) -> int:
        return len(self.target)

    def batch(self, idx: np.ndarray, goal_mask: torch.Tensor, route_given: torch.Tensor | None = None,
              device="cpu") -> dict:
        """The batch of samples `idx` (see `models.planner` for the keys).

        goal_mask (B, 3) float one-hot: the modality drawn per sample (`models.goals.draw_modality`).
        route_given (B,) bool: which samples get the route sub-goal (None: all).
        """
        f = self.frames[idx]                                                # (B, L)
        rgb = torch.from_numpy(self.rgb[f]).permute(0, 1, 4, 2, 3).float() / 255.0
        depth = torch.from_numpy(self.depth[f].astype(np.float32))[:, :, None]
        ep = self.episode[idx]
        gm = goal_mask.float()
        b = {"rgb": rgb, "depth": depth, "hist_pose": torch.from_numpy(self.hist_pose[idx]),
             "hist_mask": torch.from_numpy(self.hist_mask[idx]), "target": torch.from_numpy(self.target[idx]),
             "goal_point": torch.from_numpy(self.goal_point[idx]) * gm[:, :1],
             "goal_label": torch.from_numpy(self.label[ep]) * gm[:, 1:2],
             "goal_image": torch.from_numpy(self.goal_images[self.goal_image_idx[ep]]).permute(0, 3, 1, 2).float()
             / 255.0, "goal_mask": gm}
        c = self.config
        if c.path_points:
            b["path"] = torch.from_numpy(self.path[idx])
        if uses_route(c.plan_view):
            r = torch.from_numpy(self.route[idx])
            if route_given is not None:
                r = r * route_given.float()[:, None]
            b["route"] = r
        view = plan_image_view(c.plan_view)
        if view == "global":
            b["plan"] = torch.from_numpy(self.global_plans[self.plan_idx[idx]]).float()[:, None] / 255.0
        elif view == "egocentric":
            b["plan"] = torch.from_numpy(self.ego[idx]).float() / 255.0                   # (B, C, P, P)
            if c.image_rooms:    # the category's rooms where the label is drawn, the goal view's where the image is
                p = b["plan"]
                rooms = p[:, -2] * gm[:, 1, None, None] + p[:, -1] * gm[:, 2, None, None]
                b["plan"] = torch.cat([p[:, :-2], rooms[:, None]], dim=1)
            elif c.plan_rooms:   # the goal's rooms say its category: gone where the category is masked
                b["plan"][:, -1] *= gm[:, 1, None, None]
        return {k: v.to(device) for k, v in b.items()}


def _add_goal_and_plan(cols: dict, here, goal_xy, route, ego, config: PlannerConfig, plan_index: int, episode: int,
                       walked, ego_image=None):
    """Append the goal and floor-plan columns of one sample at world pose `here` (3,): the point goal in
    its agent frame, the route sub-goal (or zeros), the egocentric crop (when that view is used; (C, P, P)
    u8, with `plan_visited` the band of `walked`, (k, 2) world positions, as its second channel; with
    `image_rooms` one more channel, `ego_image`'s rooms or zeros), the plan's index and the episode's."""
    cols["goal_point"].append(goal_point_input(goal_xy, here))
    cols["route"].append(route_input(route, here, config.route_lookahead))
    if ego is not None:
        chans = ego.channels(here, walked if config.plan_visited else None, config.plan_rooms)
        if config.image_rooms:
            extra = ego_image.rooms(here) if ego_image is not None else np.zeros_like(chans[-1])
            chans = np.concatenate([chans, extra[None]], axis=0)
        cols["ego"].append((chans * 255).astype(np.uint8))
    cols["plan"].append(plan_index)
    cols["episode"].append(episode)


def _room_inputs(root, ep, config: PlannerConfig) -> tuple:
    """(typed rooms, weights per room type) of episode `ep`'s level for its egocentric view: the rooms and
    the weights of its category, where it has one (`geometry.typedrooms.goal_weights`), with `plan_rooms`,
    else (None, None). EpisodeError when a plan_rooms planner meets a level without typed rooms."""
    if not config.plan_rooms:
        return None, None
    rooms = load_rooms(root, ep.scene, ep.level)
    if rooms is None:
        raise EpisodeError(f"{ep.scene} level {ep.level} of {root} has no rooms_{ep.level}.json, which plan_rooms "
                           f"needs: collect it again, or run floverse_lite.data.rooms.add_typed_rooms(dataset, scenes)")
    return rooms, goal_weights(config.room_prior, ep.category or None)   # `batch` masks it with the category
