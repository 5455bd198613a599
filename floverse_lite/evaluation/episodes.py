"""One episode set-up for every closed loop of the kit: evaluate, replay, DAgger, demo and the benches.

    level_maps = build_level_maps(scene, seed=cfg.seed)              # {level: LevelMaps}, every level
    with SceneSetup(scene, level_maps, cfg) as setup:
        runs, not_made = prepare_episodes(setup, indices)            # [ReadyEpisode], [{"episode_id", "reason"}]
        for k, episode, env, task, rng in runs:
            record = run_episode(env, agent, episode, task, cfg.protocol, rng)

What an episode's set-up is, written once here:

1. Draw (`draw_episodes`): episode k of a scene is on level k mod levels with goal type
   `goal_types[k mod len]`, drawn by `data.episodes.sample_episode` with the generator
   `episode_rng(seed, scene, level, k)` in the "eval" split: a pure function of (seed, scene, level, k).
2. Check (`SceneSetup.draw`): the level's simulator must accept the episode (`ProtocolEnv.check_episode`:
   the agent at its start touches no scene geometry, ...). A refused episode is drawn again, up to
   MAX_REDRAWS times, from the same generator continued past the refused draw (so still a pure function
   of seed, scene, level and k); one never accepted is not made, with the reason.
3. Ready (`SceneSetup.ready`): the level's environment (one `ProtocolEnv` per level, opened on first
   use and shared by the level's episodes), the plan the agent gets (`perturb.agent_plan`), the goal
   image rendered at the episode's goal view (image goals), the `Task` (`make_task`) and the episode's
   generator `episode_rng(seed + 1, scene, level, k)` (pose noise, the agent's seed).

Replaying episode k therefore runs the episode `evaluate` ran, redrawn or not. DAgger and the demo
bring their own episodes (the dataset's, the demo's) and use step 3 alone.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..data.episodes import Episode, EpisodeConfig, LevelMaps, episode_rng, sample_episode
from ..errors import EpisodeError
from ..sim.simulator import SimConfig
from .agent import Task
from .protocol import ProtocolEnv

MAX_REDRAWS = 5   # draws after the first when the simulator refuses an episode (its start touches geometry)


class ReadyEpisode(NamedTuple):
    """One episode ready to run (unpacks as (key, episode, env, task, rng), what `lockstep.run_lockstep` takes).

    key: the caller's name for it (the episode index k in its scene); env: its level's `ProtocolEnv`;
    task: what the agent is told; rng: the episode's generator (pose noise, the agent's seed).
    """

    key: object
    episode: Episode
    env: ProtocolEnv
    task: Task
    rng: np.random.Generator


def build_level_maps(scene, seed: int = 0, config: EpisodeConfig | None = None) -> dict[int, LevelMaps]:
    """{level: LevelMaps} for every level of `scene` (one for a scene without levels), as the evaluator
    draws its episodes on them; `seed` seeds the object goals' sampling (`LevelMaps.build`)."""
    cfg = config or EpisodeConfig()
    return {lv: LevelMaps.build(scene, lv, cfg, seed=seed) for lv in range(max(1, len(scene.levels)))}


def episode_id(scene_name: str, k: int, cfg) -> str:
    """SCENE_KKKK_GOALTYPE: the id of episode k of a scene under EvalConfig `cfg`."""
    return f"{scene_name}_{k:04d}_{cfg.goal_types[k % len(cfg.goal_types)]}"


def parse_episode_id(eid: str) -> tuple[str, int, str]:
    """(scene name, k, goal type) of an `episode_id`; ValueError when `eid` is not one."""
    try:
        scene_name, k, goal_type = eid.rsplit("_", 2)
        return scene_name, int(k), goal_type
    except ValueError:
        raise ValueError(f"{eid!r} is not an episode id of an evaluation (SCENE_KKKK_GOALTYPE)") from None


def draw_episodes(level_maps: dict[int, LevelMaps], scene_name: str, indices, eval_config) -> list:
    """[(k, Episode | None, reason)]: the first draw of each episode k of `indices` in a scene (step 1 of the
    module docstring; `SceneSetup.draw` adds the simulator's check and the redraws).

    level_maps: {level: LevelMaps} of every level of the scene (`build_level_maps`).
    """
    _check_level_maps(level_maps)
    out = []
    for k in indices:
        level, gt = k % len(level_maps), eval_config.goal_types[k % len(eval_config.goal_types)]
        try:
            ep, _ = sample_episode(level_maps[level], gt, episode_rng(eval_config.seed, scene_name, level, k),
                                   episode_id(scene_name, k, eval_config), "eval")
            out.append((k, ep, ""))
        except EpisodeError as e:
            out.append((k, None, str(e)))
    return out


def make_task(ep, maps: LevelMaps, floor_plan, goal_image, eval_config, rooms=None) -> Task:
    """What the agent is given for episode `ep` (see `agent`): own modality only, unless goal position given.
    rooms: the typed rooms given with the plan (`perturb.agent_rooms`; for `plan_rooms`)."""
    given = ep.goal_type == "point" or eval_config.protocol.goal_position_given
    return Task(ep.goal_type, floor_plan, ep.goal.copy() if given else None,
                ep.category if ep.goal_type == "object" else None,
                goal_image if ep.goal_type == "image" else None, rooms)


class SceneSetup:
    """A scene's episodes under one EvalConfig: the level maps, and per level (opened on first use) one
    `ProtocolEnv` and the plan the agent gets. A context manager: leaving it closes the environments.

    camera: the agents' camera (default: `eval_config.resolution` square, no segmentation, as the evaluator's).
    """

    def __init__(self, scene, level_maps: dict[int, LevelMaps], eval_config, camera: SimConfig | None = None):
        _check_level_maps(level_maps)
        self.scene, self.level_maps, self.cfg = scene, level_maps, eval_config
        res = eval_config.resolution
        self.camera = camera or SimConfig(width=res, height=res, segmentation=False)
        self._envs: dict = {}
        self._plans: dict = {}

    def env(self, level: int) -> ProtocolEnv:
        """The level's environment (one per level, shared by its episodes)."""
        if level not in self._envs:
            m = self.level_maps[level]
            self._envs[level] = ProtocolEnv(self.scene, level, self.cfg.protocol, sim_config=self.camera,
                                            floor_plan=m.floor_plan, navmap=m.navmap)
        return self._envs[level]

    def plan(self, level: int):
        """The floor plan the agent gets on the level (`perturb.agent_plan`: the kit's or paper's, transformed)."""
        from .perturb import agent_plan

        if level not in self._plans:
            self._plans[level] = agent_plan(self.scene, self.level_maps[level], self.cfg)
        return self._plans[level]

    def draw(self, k: int) -> tuple[Episode | None, str]:
        """(episode k, "") as the simulator accepts it, drawn again when refused; (None, reason) when not made."""
        [(_, ep, reason)] = draw_episodes(self.level_maps, self.scene.name, [k], self.cfg)
        if ep is None:
            return None, reason
        env = self.env(ep.level)
        try:
            env.check_episode(ep)
            return ep, ""
        except EpisodeError as e:
            first = str(e)
        rng = episode_rng(self.cfg.seed, self.scene.name, ep.level, k)
        maps, eid = self.level_maps[ep.level], episode_id(self.scene.name, k, self.cfg)
        try:
            sample_episode(maps, ep.goal_type, rng, eid, "eval")                  # the first draw, refused
            for _ in range(MAX_REDRAWS):
                again, _ = sample_episode(maps, ep.goal_type, rng, eid, "eval")
                try:
                    env.check_episode(again)
                    return again, ""
                except EpisodeError:
                    continue
        except EpisodeError as e:
            return None, f"{first}; drawing it again failed: {e}"
        return None, f"{first}; {MAX_REDRAWS} more draws were refused too"

    def ready(self, key, ep: Episode, rng: np.random.Generator | None = None, k: int | None = None) -> ReadyEpisode:
        """Episode `ep` ready to run (step 3 of the module docstring) under the name `key`.

        rng: its generator; None: the evaluator's, `episode_rng(seed + 1, scene, level, k)` with k = `k`
        (default: `key`).
        """
        from .perturb import agent_rooms

        env = self.env(ep.level)
        goal_image = env.sim.render(*ep.goal_view, segmentation=False).rgb if ep.goal_type == "image" else None
        task = make_task(ep, self.level_maps[ep.level], self.plan(ep.level), goal_image, self.cfg,
                         agent_rooms(self.level_maps[ep.level], self.cfg))
        if rng is None:
            rng = episode_rng(self.cfg.seed + 1, self.scene.name, ep.level, key if k is None else k)
        return ReadyEpisode(key, ep, env, task, rng)

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()

    def __enter__(self) -> "SceneSetup":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def prepare_episodes(setup: SceneSetup, indices) -> tuple[list, list]:
    """The episodes `indices` of the setup's scene drawn, checked, redrawn where refused, and made ready.

    Returns (runs [ReadyEpisode keyed by k], not made [{"episode_id", "scene", "reason"}]), in the order of
    `indices`.
    """
    runs, not_made = [], []
    name = setup.scene.name
    for k in indices:
        ep, reason = setup.draw(k)
        if ep is None:
            not_made.append({"episode_id": episode_id(name, k, setup.cfg), "scene": name, "reason": reason})
        else:
            runs.append(setup.ready(k, ep))
    return runs, not_made


def _check_level_maps(level_maps) -> None:
    if isinstance(level_maps, LevelMaps):
        raise TypeError("level_maps must be {level: LevelMaps} for every level of the scene (build_level_maps), "
                        f"not one LevelMaps: give {{{level_maps.level}: maps}} for a one-level scene")
    if not isinstance(level_maps, dict) or not level_maps:
        raise TypeError(f"level_maps must be a non-empty dict {{level: LevelMaps}}, not {type(level_maps).__name__}")
