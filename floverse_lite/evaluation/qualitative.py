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
    out = []
    with Simulator(scene, cam, level=0, level_height=level_height) as sim:
        for i, pose in enumerate(np.asarray(starts, float).reshape(-1, 3)):
            state = policy.reset(_policy_task(task))
            view = sim.render(*pose, segmentation=False)
            s = policy.sample(state, view.rgb, view.depth, pose, n, torch.Generator().manual_seed(seed + i),
                              refine=refine)
            out.append(to_world_frame(np.asarray(s, float).mean(axis=0), pose))     # (T, 2) world
    return np.stack(out)
