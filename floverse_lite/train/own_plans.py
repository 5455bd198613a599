"""The refiner trained behind a frozen planner, on that planner's own coarse plans (paper §5.2-§5.3).

§5.3 trains the planner first, then planner and refiner together. What a refiner learns depends on
the coarse plans it is shown: the joint stage (`train.joint`) shows it the plans of a planner that is
still moving, and `train.refiner` shows it stand-ins (the expert turned towards obstacles). This
module answers the other question: the bundled planner frozen, what does a refiner learn from the
plans that planner really draws, in the states it really meets?

Samples (`own_plan_arrays`), one per planner training state of a collected dataset
(`train.samples.PlannerSamples`: the expert's states every 4 waypoints and, with `dagger` K, the
states of DAgger rounds 1..K, where the planner drove itself, half of them right after a collision):

- coarse (N, n, T, 2) m: n plans the frozen planner draws at the state (its DDPM, as the evaluator
  samples it; each goal type told only what the evaluator tells it: the goal point for point goals,
  the category or the goal view otherwise, the route sub-goal for point goals only);
- target (N, T, 2) m: the expert's next T positions from there (for a DAgger state, re-planned);
- sdf (N, rows, cols) m: the refiner's map at the state, of the current frame (`sdf_source="frame"`,
  the paper) or of the episode's depth memory (`"memory"`, `models.memory`): for an expert state the
  frames at waypoints t, t - 10, t - 20, ... (one per 10 executed waypoints, as the protocol infers),
  for a DAgger state the frames at the poses of its episode's inferences up to it, rendered again in
  the scene (the round keeps their poses, not their frames);
- kind (N,) int8: 0 expert, 1 DAgger, 2 DAgger right after a collision.

All plans and maps are in the agent frame of the state (x forward, y left, metres).
`train_on_plans` trains a refiner on them with the §5.2 loss (noise MSE + alpha * collision term),
one of the n plans drawn per sample and step, and keeps a snapshot every `snapshot_every` steps
(`refiner_<step>.pt`), so that closed-loop success can be read per checkpoint (a curve, not a guess).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ..data.collect import load_episode_npz
from ..data.recovery import dataset_level_maps, load_recovery, train_split
from ..errors import EpisodeError
from ..fileio import atomic_save_npz
from ..geometry.frames import to_agent_frame
from ..geometry.sceneio import load_scene
from ..models.checkpoint import load_planner, save_refiner
from ..provenance import file_sha256
from ..sim.episode import GOAL_TYPES
from ..models.memory import DepthMemory
from ..models.refiner import RefinerConfig, TrajectoryRefiner
from ..sim.simulator import SimConfig, Simulator
from .refiner import refiner_logger
from .samples import STRIDE, PlannerSamples, train_scenes
from .stage import Stage, run_stage

KINDS = ("expert", "dagger", "contact")
INFER_EVERY = 10     # executed waypoints between two inferences of the protocol (ProtocolConfig.execute)


def _goal_inputs(samples: PlannerSamples, idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """(goal mask (B, 3) one-hot of each sample's own goal type, route given (B,) for point goals only)."""
    kinds = np.array([GOAL_TYPES.index(samples.episodes[e].goal_type) for e in samples.episode[idx]])
    mask = torch.zeros(len(idx), 3)
    mask[torch.arange(len(idx)), torch.from_numpy(kinds)] = 1.0
    return mask, torch.from_numpy(kinds == 0)


@torch.no_grad()
def draw_coarse(planner, samples: PlannerSamples, n: int, generator: torch.Generator, batch: int = 32,
                progress=None) -> np.ndarray:
    """(N, n, T, 2) float32 agent-frame plans the frozen planner draws at every sample (DDPM, trained steps)."""
    out = []
    for start in range(0, len(samples), batch):
        idx = np.arange(start, min(start + batch, len(samples)))
        mask, route = _goal_inputs(samples, idx)
        cond = planner.condition_from_batch(samples.batch(idx, mask, route))              # (b, C)
        x = planner.sample_actions(cond.repeat_interleave(n, 0), len(idx) * n, generator)  # (b n, T, 2)
        out.append(x.view(len(idx), n, *x.shape[1:]).float().numpy())
        if progress is not None:
            progress(len(idx))
    return np.concatenate(out)


class _Frames:
    """Per episode, the world obstacle cells of each depth frame, computed once (memory maps reuse them)."""

    def __init__(self, camera):
        self.camera, self.cache = camera, {}

    def cells(self, key, depth, pose) -> np.ndarray:
        if key not in self.cache:
            m = DepthMemory(self.camera)
            m.add(depth, pose)
            self.cache[key] = m.cells
        return self.cache[key]

    def map(self, refiner: TrajectoryRefiner, parts: list, pose) -> torch.Tensor:
        """(rows, cols) SDF of the union of the frames' cells `parts`, in the agent frame of `pose`."""
        m = DepthMemory(self.camera)
        m.cells = np.unique(np.concatenate(parts), axis=0)
        return refiner.sdf_from_memory(m, pose)[0]


def state_maps(root, scenes_dir, samples: PlannerSamples, refiner: TrajectoryRefiner, dagger: int,
               progress=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sdf (N, rows, cols), target (N, T, 2), kind (N,)) in the order of `samples` (module docstring).

    The targets are recomputed here and checked equal to the samples' (the two walks agree).
    """
    root = Path(root)
    cfg = refiner.config
    _, res, ep_cfg, _ = train_split(root)
    sdfs, targets, kinds = [], [], []
    memory = cfg.sdf_source == "memory"
    sims: dict = {}
    try:
        for ep in samples.episodes:
            a = load_episode_npz(root / "scenes" / ep.scene / "episodes" / f"{ep.episode_id}.npz")
            poses = a["poses"].astype(np.float64)
            depth = a["depth"].astype(np.float32) / 1000.0                              # (n, H, W) m
            n = len(poses)
            frames = _Frames(refiner.camera)
            for t in range(0, max(n - 1, 1), STRIDE):
                if memory:
                    seen = [frames.cells(i, depth[i], poses[i]) for i in range(t, -1, -INFER_EVERY)]
                    sdfs.append(frames.map(refiner, seen, poses[t]))
                else:
                    sdfs.append(refiner.sdf_from_depth(depth[t])[0])
                fut = np.clip(np.arange(t + 1, t + 1 + cfg.horizon), 0, n - 1)
                targets.append(to_agent_frame(poses[fut, :2], poses[t]))
                kinds.append(0)
            for k in range(1, dagger + 1):
                rec = load_recovery(root, ep, f"dagger_{k}")
                if rec is None or not len(rec["poses"]):
                    continue
                if memory:
                    sim = _simulator(sims, root, scenes_dir, ep, res, ep_cfg)
                for j in range(len(rec["poses"])):
                    here = rec["poses"][j].astype(np.float64)
                    now = rec["depth"][j].astype(np.float32) / 1000.0
                    if memory:
                        src = int(rec["source"][j])
                        seen = [frames.cells(("v", k, i), sim.render(*rec["visited"][i].astype(float),
                                                                     segmentation=False).depth, rec["visited"][i])
                                for i in range(src)]
                        seen.append(frames.cells(("s", k, j), now, here))
                        sdfs.append(frames.map(refiner, seen, here))
                    else:
                        sdfs.append(refiner.sdf_from_depth(now)[0])
                    targets.append(to_agent_frame(rec["targets"][j].astype(np.float64), here))
                    kinds.append(2 if bool(rec["contact"][j]) else 1)
            if progress is not None:
                progress(1)
    finally:
        for s in sims.values():
            s.close()
    target = np.stack(targets).astype(np.float32)
    if target.shape != samples.target.shape or not np.allclose(target, samples.target, atol=1e-5):
        raise EpisodeError("the refiner's states and the planner's samples disagree: the dataset changed while "
                           "they were read")
    return torch.stack(sdfs).numpy(), target, np.asarray(kinds, np.int8)


def _simulator(sims: dict, root, scenes_dir, ep, res: int, ep_cfg) -> Simulator:
    """The episode's scene and level in the simulator at the dataset's resolution, opened once (one scene open)."""
    key = (ep.scene, ep.level)
    if key not in sims:
        for s in sims.values():
            s.close()
        sims.clear()
        scene = load_scene(Path(scenes_dir) / ep.scene)
        maps = dataset_level_maps(root, scene, ep.level, ep_cfg)
        sims[key] = Simulator(scene, SimConfig(width=res, height=res, segmentation=False), level=ep.level,
                              level_height=maps.navmap.level_height)
    return sims[key]


def own_plan_arrays(root, scenes_dir, checkpoint, config: RefinerConfig, out, n: int = 4, dagger: int = 0,
                    seed: int = 0, progress: bool = True, reuse=None) -> Path:
    """Write `out` (.npz: sdf, coarse, target, kind; module docstring) for the dataset's train scenes.

    root: a collected dataset (with dagger_1 .. dagger_K when `dagger` K > 0); scenes_dir: the scene folders it
    was collected from (memory maps render the DAgger episodes' inference poses again); checkpoint: the frozen
    planner; n: plans drawn per state. reuse: another such file of the same planner, n, rounds and seed (made
    for the other map source): its plans are taken, not drawn again. Returns `out`; an existing file is kept
    (delete it to redraw).
    """
    from tqdm import tqdm

    out = Path(out)
    if out.is_file():
        return out
    planner, _ = load_planner(checkpoint)
    planner = planner.float().eval()
    refiner = TrajectoryRefiner(config)
    if planner.config.horizon != config.horizon:
        raise ValueError(f"planner horizon {planner.config.horizon} and refiner horizon {config.horizon} differ")
    scenes = train_scenes(root)
    samples = PlannerSamples(root, scenes, planner.config, dagger=dagger, progress=progress)
    with tqdm(total=len(samples.episodes), desc="maps", unit="ep", disable=not progress) as bar:
        sdf, target, kind = state_maps(root, scenes_dir, samples, refiner, dagger, bar.update)
    made = {"checkpoint": file_sha256(checkpoint), "n": n, "dagger": dagger, "seed": seed}
    coarse = _reused_plans(reuse, made, target) if reuse is not None else None
    if coarse is None:
        gen = torch.Generator().manual_seed(seed)
        with tqdm(total=len(samples), desc="plans", unit="state", disable=not progress) as bar:
            coarse = draw_coarse(planner, samples, n, gen, progress=bar.update)
    atomic_save_npz(out, sdf=sdf.astype(np.float32), coarse=coarse, target=target, kind=kind,
                    config=np.array(json.dumps({**made, "refiner": config.to_dict()})))
    return out


def _reused_plans(path, made: dict, target: np.ndarray) -> np.ndarray:
    """The plans of another `own_plan_arrays` file drawn as `made` says, at the states of `target`; else ValueError."""
    z = np.load(path, allow_pickle=False)
    other = json.loads(str(z["config"]))
    if {k: other.get(k) for k in made} != made or z["target"].shape != target.shape \
            or not np.allclose(z["target"], target, atol=1e-5):
        theirs = {k: other.get(k) for k in made}
        raise ValueError(f"{path} holds plans of another planner, dataset or setting ({theirs} against {made}); "
                         "its plans cannot be reused")
    return z["coarse"]


def plans_record(z) -> dict:
    """What an `own_plan_arrays` file holds, for a snapshot's "train" record: the planner's sha256, the plans per
    state, the DAgger rounds, and the states of each kind (expert, DAgger, DAgger right after a collision)."""
    made = json.loads(str(z["config"]))
    counts = np.bincount(z["kind"].astype(np.int64), minlength=len(KINDS))
    return {"planner": made["checkpoint"], "plans": int(made["n"]), "dagger": int(made["dagger"]),
            "states": {k: int(c) for k, c in zip(KINDS, counts)}}


def _map_of(config: RefinerConfig) -> dict:
    """The settings a state's map and target depend on (the network's own may differ between the arrays and a run)."""
    return {k: getattr(config, k) for k in ("rows", "cols", "cell", "x0", "sdf_source", "camera", "horizon")}


def train_on_plans(arrays, out_dir, config: RefinerConfig, steps: int = 3000, batch_size: int = 64,
                   lr: float = 1e-3, seed: int = 0, snapshot_every: int = 500, log_every: int = 50,
                   kind_weights=(1.0, 1.0, 4.0), progress=print) -> list[Path]:
    """Train a refiner on `own_plan_arrays`' file; returns the snapshots OUT_DIR/refiner_<step>.pt written.

    A folder that holds the last snapshot is finished and left as it is; otherwise training starts from step 0
    (a snapshot holds no optimiser state) and overwrites the folder's snapshots.

    AdamW with cosine annealing over `steps` (§5.3's optimiser); each step draws `batch_size` states and one of
    each state's n plans (a refiner of `coarse="mean"`: their mean, the trajectory the protocol would execute).
    States are drawn in proportion to `kind_weights` (expert, DAgger, DAgger after a collision; by default a state
    after a collision 4 times as often: they are a few per cent of the states, and the ones where the planner's
    plans run into what depth shows). The map source of `config` must be the one the arrays were made with.
    """
    z = np.load(arrays, allow_pickle=False)
    made = json.loads(str(z["config"]))
    if _map_of(RefinerConfig.from_dict(made["refiner"])) != _map_of(config):
        raise ValueError(f"{arrays} holds maps of another refiner config ({made['refiner']}); make them again")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    done = sorted(out_dir.glob("refiner_*.pt"), key=lambda f: int(f.stem.split("_")[1]))
    if (out_dir / f"refiner_{steps}.pt").is_file():
        progress(f"{out_dir} has its last snapshot (step {steps}): nothing to train")
        return done
    sdf, coarse, target = (torch.from_numpy(z[k]) for k in ("sdf", "coarse", "target"))
    N, n = coarse.shape[:2]
    w = np.asarray(kind_weights, float)
    if w.shape != (len(KINDS),) or (w < 0).any() or not w.sum() > 0:
        raise ValueError(f"kind_weights must be {len(KINDS)} weights >= 0 for {KINDS}, not {kind_weights}")
    p_state = torch.from_numpy(w[z["kind"].astype(np.int64)])                       # (N,) drawing weights
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    refiner = TrajectoryRefiner(config)
    opt = torch.optim.AdamW(refiner.parameters(), lr=lr, weight_decay=1e-6)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
    log, saved = [], []

    def loss():
        idx = torch.multinomial(p_state, batch_size, replacement=True, generator=gen)
        pick = torch.randint(0, n, (batch_size,), generator=gen)
        plans = coarse[idx].mean(1) if config.coarse == "mean" else coarse[idx, pick]        # (B, T, 2) m
        return refiner.loss(target[idx], plans, sdf[idx], generator=gen)

    on_log = refiner_logger(log, steps, progress)

    record = {**plans_record(z), "kind_weights": [float(v) for v in w], "batch_size": int(batch_size),
              "lr": float(lr), "steps": int(steps), "seed": int(seed)}

    def on_save(at):
        saved.append(save_refiner(out_dir / f"refiner_{at}.pt", refiner, None, None, at, log, train=record))

    run_stage(Stage("refiner", refiner, loss, opt, sched, steps, 0, clip=1.0,
                    record={"noise": "noise", "collision": "collision"}, log_every=log_every, on_log=on_log,
                    save_every=snapshot_every, on_save=on_save))
    return saved
