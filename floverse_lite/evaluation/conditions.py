"""The conditions a planner meets in closed loop, recorded for distilling it (`train.distill`).

A few-step student learns the teacher's map from initial noise to trajectory for the conditions the
U-Net is asked about at test time: the global condition c (cond_dim numbers, `ThreeDiffPlanner.condition`)
of every inference of the teacher's own closed-loop episodes, in apartments of the training split (never the
development apartments, seeds 70000+, which judge the student, nor the evaluation ones, seeds 50000-50039).

    closed_loop_conditions(checkpoint, scenes_dir, eval_config)  ->  (N, cond_dim) float32, one row per
                                                                     episode-inference, in episode order

The episodes are the ones `evaluate` would draw in that folder (`runner.run_episodes`), run in this process
in lock-step batches; records are not written (the student is judged by its own evaluation).
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import FloverseError
from ..data.collect import find_scenes
from .development import DEV_SEED, check_not_evaluation
from .learned import LearnedAgent
from .runner import EvalConfig, run_episodes


def _recording_policy(checkpoint: str):
    """A `PlannerPolicy` of `checkpoint` that keeps every condition it computes in `.recorded` (CPU tensors)."""
    import torch

    from ..models.policy import PlannerPolicy

    class RecordingPolicy(PlannerPolicy):
        recorded: list

        def conditions(self, states, frames):
            cond, new = super().conditions(states, frames)
            self.recorded.append(cond.detach().to("cpu", torch.float32).clone())   # (B, cond_dim)
            return cond, new

    policy = RecordingPolicy.load(checkpoint, device="cpu")
    policy.recorded = []
    return policy


class _Factory:
    """factory(maps, camera, config) -> a `LearnedAgent` on one shared recording policy (in-process only)."""

    def __init__(self, policy, label: str):
        self.policy, self.label = policy, label

    def __call__(self, maps, camera, eval_config):
        return LearnedAgent(self.policy, eval_config.protocol, name=self.label, camera=camera)


def check_training_scenes(scenes_dir) -> None:
    """FloverseError when a scene of `scenes_dir` is an evaluation or a development apartment (by its seed)."""
    check_not_evaluation(scenes_dir)
    for sp in find_scenes(scenes_dir):
        meta = json.loads((sp / "scene.json").read_text()).get("meta") or {}
        seed = meta.get("seed") if "generate_apartment" in str(meta.get("generator", "")) else None
        if seed is not None and int(seed) >= DEV_SEED:
            raise FloverseError(f"{sp} is a development apartment (seed {seed} >= {DEV_SEED}): the student is "
                                "judged there; record the teacher's conditions in training apartments "
                                "(`scenes --seed 1000`)")


def closed_loop_conditions(checkpoint, scenes_dir, eval_config: EvalConfig, aggregations=None, rotate: int = 0,
                           batch: int = 8, progress: bool = True) -> np.ndarray:
    """(N, cond_dim) float32: the condition of every inference of `checkpoint`'s episodes in `scenes_dir`.

    eval_config: the episodes (goal types, episodes per scene, seed) and the protocol they run under (its
    sampling and aggregation decide which states are visited). aggregations: the i-th scene (in name order)
    runs with aggregations[(i + rotate) mod len] instead of the protocol's (so that the states of several
    aggregations are recorded, the mean's collisions and the seen check's longer walks alike); None: the
    protocol's. An episode that cannot be drawn is skipped, as `evaluate` skips it; a folder without
    scenes, or with evaluation or development apartments, is refused.
    """
    scenes = find_scenes(scenes_dir)
    if not scenes:
        raise FloverseError(f"no scenes in {scenes_dir} (make some with `python -m floverse_lite scenes`)")
    check_training_scenes(scenes_dir)
    policy = _recording_policy(str(Path(checkpoint).resolve()))
    factory = _Factory(policy, "teacher")
    it = scenes
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(scenes, desc="teacher episodes", unit="scene")
    aggregations = tuple(aggregations or (eval_config.protocol.aggregation,))
    for i, sp in enumerate(it):
        aggregation = aggregations[(i + rotate) % len(aggregations)]
        cfg = replace(eval_config, protocol=replace(eval_config.protocol, aggregation=aggregation))
        run_episodes(factory, sp, range(cfg.episodes_per_scene), cfg, batch=batch)
    if not policy.recorded:
        raise FloverseError(f"no inference ran in {scenes_dir}: no episode could be drawn")
    return np.concatenate([c.numpy() for c in policy.recorded]).astype(np.float32)
