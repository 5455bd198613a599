"""The paper's qualitative figure (§6.2): mean initial trajectories, with and without the floor plan.

"We visualize the mean initial predicted trajectories ... In each scene, an
object is selected as the target, its rendered view is used as the image goal,
and multiple starting points are randomly sampled." `initial_trajectories`
does exactly that for any agent given as a policy (the `PlannerPolicy`
interface): at each start it renders the first RGB-D frame, draws `n`
samples and returns their mean, in world coordinates, so trajectories of
ThreeDiff and ThreeDiff w/o F can be drawn on one plan.
"""
from __future__ import annotations

import numpy as np

from ..geometry.frames import to_world_frame
from ..sim.simulator import SimConfig, Simulator
from .agent import Task


def initial_trajectories(policy, scene, level_height: float, task: Task, starts: np.ndarray, n: int = 30,
                         seed: int = 0, camera: SimConfig | None = None, refine: bool = True) -> np.ndarray:
    """(S, T, 2) world (x, y) mean first trajectories of `policy` from each start pose (S, 3) world.

    task: what the policy is told (goal type, plan, goal image or category). The policy's generator is
    seeded with `seed` + the start's index.
    """
    import torch

    from .learned import _policy_task

    cam = camera or SimConfig(segmentation=False)
    poses = np.asarray(starts, float).reshape(-1, 3)
    with Simulator(scene, cam, level=0, level_height=level_height) as sim:
        views = [sim.render(*pose, segmentation=False) for pose in poses]
    states = [policy.reset(_policy_task(task)) for _ in poses]                      # one episode per start
    samples = policy.sample_batch(states, [(v.rgb, v.depth, pose) for v, pose in zip(views, poses)], n,
                                  [torch.Generator().manual_seed(seed + i) for i in range(len(poses))],
                                  refine=refine)                                    # (S, n, T, 2) agent frames
    return np.stack([to_world_frame(np.asarray(s, float).mean(axis=0), pose) for s, pose in zip(samples, poses)])
