"""Benchmark: one ThreeDiff inference under the §6 protocol, timed by stage (supp. "Inference speed": the paper
reports 0.18 s per step on an RTX 4090, about 0.09 s for each of its two stages).

    python -m floverse_lite.bench stages [--repeats 20] [--samples N] [--threads 1]

It times the bundled ThreeDiff (data_samples/threediff.pt) with the bundled refiner
(data_samples/checkpoints/refiner.pt) attached, so that the refine stage is the paper's.

One inference, in the order the evaluator runs it (`evaluation.learned.LearnedAgent.act`, `protocol.run_episode`):

- encode: the new RGB-D frame's encoders and the condition (`PlannerPolicy.conditions`, then `observe`);
- plan: N trajectories by the kit's sampling (16 by DDPM in K = 10 steps; the paper's 30) in one batch
  (`ThreeDiffPlanner.sample_actions`);
- refine: depth -> BEV -> SDF and the refiner's denoising of the N samples (`TrajectoryRefiner.refine_frame`),
  then the mean of the N (`evaluation.aggregation.aggregate`, the paper's choice);
- simulator: executing the first `execute` = 10 waypoints as the protocol does (a motion checked every 5 cm
  per waypoint; after a collision the agent is put back, as the safety mechanism does) and rendering the
  frame the next inference sees.

These are the calls `PlannerPolicy.sample_batch` makes for one episode, timed apart: the policy is driven closed loop through an
episode of a bundled apartment (restarted, untimed, when the episode ends). The paper's figure covers the
first three stages; its simulator (Habitat) is not in it.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

STAGES = ("encode", "plan", "refine", "simulator")


def time_stages(policy, task, env, episode, repeats: int = 20, n: int | None = None, execute: int = 10, seed: int = 0,
                warmup: int = 1, sampler: str | None = None, denoise_steps: int | None = None) -> dict:
    """Seconds of each stage of `repeats` inferences (after `warmup` untimed ones), closed loop in `env`.

    policy: a `PlannerPolicy`; task: the episode's `Task` (the policy is reset with it at every start);
    env: a `ProtocolEnv`; episode: the `Episode` it restarts from. Returns {stage: (repeats,) float64 seconds, "waypoints": (repeats,) int
    waypoints executed per inference (fewer than `execute` when a collision or the episode's end stops it)}.
    n, sampler, denoise_steps: the samples and the planner's and refiner's sampling (default: the kit's,
    `ProtocolConfig()`; `ProtocolConfig().paper_sampling()` gives the paper's 30 x 10 DDPM steps).
    """
    import torch

    from ..evaluation.aggregation import aggregate
    from ..geometry.frames import to_agent_frame, to_world_frame

    from ..evaluation.protocol import ProtocolConfig

    if sampler is None:
        sampler, denoise_steps = ProtocolConfig().sampler, ProtocolConfig().denoise_steps
    n = ProtocolConfig().n_samples if n is None else n
    kw = {"sampler": sampler, "denoise_steps": denoise_steps}
    g = torch.Generator().manual_seed(seed)
    obs, _ = env.reset(options={"episode": episode})
    state = policy.reset(task)
    out = {k: [] for k in (*STAGES, "waypoints")}
    for i in range(warmup + repeats):
        rgb, depth, pose = obs["rgb"], obs["depth"][..., 0], env.pose.copy()     # rendered here, before timing
        t0 = time.perf_counter()
        cond, feats = policy.conditions([state], [(rgb, depth, pose)])           # (1, cond_dim)
        policy.observe(state, feats[0], pose, depth)
        t1 = time.perf_counter()
        coarse = policy.model.sample_actions(cond, n, g, **kw)                   # (n, 16, 2) agent frame, m
        t2 = time.perf_counter()
        if policy.refiner is not None:
            samples, _ = policy.refiner.refine_frame(coarse.cpu(), depth, g, **kw)
        else:
            samples = coarse.double().cpu().numpy()
        traj = aggregate(np.asarray(samples, float), "mean", execute=execute)    # (16, 2)
        t3 = time.perf_counter()
        done, k = False, 0
        for q in to_world_frame(traj[:execute], pose):
            before = env.pose.copy()
            obs, _, terminated, truncated, info = env.step(to_agent_frame(q[None], env.pose))
            k += 1
            done = terminated or truncated
            if done:
                break
            if info["collided"]:
                obs = env.return_to(before)
                break
        obs["rgb"], obs["depth"]                                                   # the next frame, rendered
        t4 = time.perf_counter()
        if i >= warmup:
            for name, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                out[name].append(dt)
            out["waypoints"].append(k)
        if done:
            obs, _ = env.reset(options={"episode": episode})
            state = policy.reset(task)
    return {k: np.asarray(v, int if k == "waypoints" else float) for k, v in out.items()}


def setup(scene_name: str = "apartment_0003", size: int = 96, seed: int = 0):
    """(policy, task, env, episode, maps): the bundled ThreeDiff (data_samples/threediff.pt) with the bundled
    refiner (data_samples/checkpoints/refiner.pt) and a point-goal episode of a
    bundled apartment under the protocol (`size` x `size` frames, no segmentation), with its task."""
    from .. import samples
    from ..data.episodes import LevelMaps
    from ..evaluation.episodes import SceneSetup, prepare_episodes
    from ..evaluation.protocol import ProtocolConfig
    from ..evaluation.runner import EvalConfig
    from ..models.policy import PlannerPolicy

    scene = samples.load_sample_scene(scene_name)
    setup = SceneSetup(scene, {0: LevelMaps.build(scene, 0)}, EvalConfig(resolution=size, seed=seed,
                                                                         protocol=ProtocolConfig()))
    try:
        [(_, ep, env, task, _)], _ = prepare_episodes(setup, [0])      # the evaluator's episode 0, a point goal
    except BaseException:
        setup.close()
        raise
    policy = PlannerPolicy.load(samples.THREEDIFF_CHECKPOINT, refiner=samples.REFINER_CHECKPOINT)
    return policy, task, env, ep, setup.level_maps[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m floverse_lite.bench stages", description=__doc__.split("\n\n")[0],
                                 epilog="It times the bundled ThreeDiff, data_samples/threediff.pt, with the bundled "
                                        "refiner data_samples/checkpoints/refiner.pt attached.")
    ap.add_argument("--repeats", type=int, default=20,
                    help="timed inferences; the median is reported (default %(default)s)")
    ap.add_argument("--samples", type=int, default=None,
                    help="trajectories sampled per inference (default: ProtocolConfig().n_samples, the kit's 16)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as the notebooks)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    policy, task, env, ep, _ = setup()
    try:
        t = time_stages(policy, task, env, ep, args.repeats, args.samples)
    finally:
        env.close()
    print(f"{args.repeats} inferences of {args.samples} samples, torch threads {torch.get_num_threads()}; "
          f"{t['waypoints'].mean():.1f} waypoints executed per inference")
    for name in STAGES:
        v = 1000 * t[name]
        print(f"  {name:9s} median {np.median(v):7.1f} ms  (p10-p90 {np.percentile(v, 10):.1f}-{np.percentile(v, 90):.1f} ms)")
    total = 1000 * sum(t[s] for s in STAGES[:3])
    print(f"  planner + refiner (the paper's 0.18 s per step on a GPU): median {np.median(total):.0f} ms")
    return 0
