"""Episodes with a sequence of goals in one apartment (GOAT-Bench's setting, the paper's Table 6).

One sequence is one agent in one level of one apartment given K goals one after the other (`evaluate
--sequence K`, default `SEQUENCE_GOALS` = 5), of mixed modalities: goal i of sequence k has the goal type
`goal_types[(k + i) mod len]`, so with point, object and image every type comes in turn.

Drawing (a pure function of seed, scene, level and k, like a single episode):

- goal 0 is single episode k of the scene (`episodes.SceneSetup.draw`: its start, checked by the simulator);
- goal i > 0 is drawn as a single goal is (`data.episodes.draw_goal`, the "eval" split) with the generator
  `goal_rng(seed, scene, level, k, i)`, kept when every one of its success positions lies at least
  `EpisodeConfig.min_geodesic` (5 m) geodesically from every success position of goal i - 1 (so wherever
  the agent reached that goal, the next is 4 m or more beyond its success region), and reachable;
  `max_tries` draws, then the sequence is not made (`not_made.jsonl`, with the reason: a level without
  object goals, a level too small for goals 5 m apart).

Running (`sequence_steps`, driven like one episode by `lockstep.run_lockstep`):

- each goal is an episode of the §6.1 protocol with its own limits (500 steps, the 16th collision, success
  within 1 m) counted from where the previous goal ended; goal i > 0 starts where the agent stands then,
  facing the way it faces, whether the previous goal succeeded or not (GOAT-Bench's rule: a failed goal
  does not end the sequence); its geodesic distance and SPL's l are measured from there;
- the agent is given each later goal by `agent.next_goal(task)`, which keeps its memory: its map (A* on
  plan + depth and the search agents keep every obstacle and free cell depth showed, the search agents
  also where the detector saw each object), its history and walked path (the learned planner), the
  obstacles of the seen check. An agent without `next_goal` is reset, and the records say so
  (`memory_kept`);
- if the simulator refuses the start of a later goal (the agent ended against geometry), the goal starts
  from the nearest free cell of the planning grid instead (`start_moved`, metres); if that is refused too
  (or no success position is reachable from there) the goal, and every goal after it, is recorded as
  failed with the failure "start_refused" (or "unreachable") and no steps.

Records: one per goal, as `protocol.record` writes them, plus `sequence_id`, `goal_index`, `goals` (K),
`planned_geodesic` (metres from the previous goal's expert end) and `start_moved`; `episode_id` is
SCENE_KKKK_gI_GOALTYPE. `sequence_summary` scores them as GOAT-Bench does: SR and SPL over the goals of
each type and of all types (each goal one trial), and per sequence the fraction of its goals reached and
whether all were.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, replace

import numpy as np

from ..data.episodes import LevelMaps, draw_goal, goal_episode
from ..errors import EpisodeError, PlanningError
from ..geometry.pathlength import geodesic_field
from ..sim.episode import Episode
from .episodes import SceneSetup, make_task
from .protocol import ProtocolConfig, episode_steps

SEQUENCE_GOALS = 5        # goals per sequence, GOAT-Bench's episodes hold 5 to 10


@dataclass
class GoalSequence:
    """K goals drawn in one level (the module docstring). goals: [Episode] as drawn: goal 0 the single
    episode k, goal i > 0 planned from goal i - 1's expert end (its start is replaced when it runs);
    specs: goal i's drawn spec and success cells ((dict, [(row, col)]), None for goal 0), to rebuild it
    from where the agent stands; plan: the floor plan the agent gets; maps: the level's LevelMaps;
    eval_config: the run's EvalConfig."""

    sequence_id: str
    scene: str
    level: int
    goals: list
    specs: list
    plan: object
    maps: LevelMaps
    eval_config: object

    @property
    def goal_types(self) -> list[str]:
        return [g.goal_type for g in self.goals]


def sequence_id(scene_name: str, k: int) -> str:
    """SCENE_KKKK_seq: the id of sequence k of a scene (what `not_made.jsonl` and resuming name)."""
    return f"{scene_name}_{k:04d}_seq"


def goal_id(scene_name: str, k: int, i: int, goal_type: str) -> str:
    """SCENE_KKKK_gI_GOALTYPE: the episode id of goal i of sequence k."""
    return f"{scene_name}_{k:04d}_g{i}_{goal_type}"


def goal_rng(seed: int, scene_name: str, level: int, k: int, i: int) -> np.random.Generator:
    """The generator that draws goal i > 0 of sequence k (pure in its arguments, like `episode_rng`)."""
    return np.random.default_rng([int(seed), zlib.crc32(scene_name.encode()), int(level), int(k), int(i)])


def draw_sequence(setup: SceneSetup, k: int, n_goals: int) -> tuple[GoalSequence | None, str]:
    """(sequence k of the setup's scene, "") or (None, the reason it could not be drawn)."""
    cfg, name = setup.cfg, setup.scene.name
    first, reason = setup.draw(k)
    if first is None:
        return None, f"goal 1 of {n_goals}: {reason}"
    maps = setup.level_maps[first.level]
    goals, specs = [replace(first, episode_id=goal_id(name, k, 0, first.goal_type))], [None]
    for i in range(1, n_goals):
        gt = cfg.goal_types[(k + i) % len(cfg.goal_types)]
        try:
            ep, spec = _next_goal(maps, gt, goal_rng(cfg.seed, name, first.level, k, i), goals[-1],
                                  goal_id(name, k, i, gt))
        except EpisodeError as e:
            return None, f"goal {i + 1} of {n_goals} ({gt}): {e}"
        goals.append(ep)
        specs.append(spec)
    return GoalSequence(sequence_id(name, k), name, first.level, goals, specs, setup.plan(first.level), maps,
                        cfg), ""


def _next_goal(maps: LevelMaps, goal_type: str, rng: np.random.Generator, previous: Episode, eid: str) -> tuple:
    """(a goal whose success positions lie at least min_geodesic from every success position of the
    `previous` goal, as an Episode starting at the previous goal's expert end, (its spec, its success
    cells)); EpisodeError after `max_tries` draws."""
    cfg = maps.config
    here = _free_cell(maps, previous.goal)
    before = [rc for rc in (maps.cell_of(p) for p in previous.success_xy) if rc is not None] or [here]
    rows, cols = np.array(before).T
    last = "no attempt made"
    for _ in range(cfg.max_tries):
        spec, targets = draw_goal(maps, goal_type, rng, "eval")
        if not targets:
            last = "the goal's positions are not on the planning grid"
            continue
        field = geodesic_field(maps.graph, maps.plan_free.shape, targets, maps.plan_frame.resolution)
        if not (np.isfinite(field[here]) and field[rows, cols].min() >= cfg.min_geodesic):
            last = f"no goal {cfg.min_geodesic} m (geodesic) or more from the previous one and reachable from it"
            continue
        try:
            ep, _ = goal_episode(maps, goal_type, spec, targets, here, eid, "eval")
            return ep, (spec, targets)
        except PlanningError as e:
            last = str(e)
    raise EpisodeError(f"could not draw it in {cfg.max_tries} tries: {last}")


def _free_cell(maps: LevelMaps, xy) -> tuple[int, int]:
    """The planning-grid cell (row, col) of world `xy`, or the nearest free one when it is not free."""
    rc = maps.cell_of(xy)
    if rc is not None:
        return rc
    cells = np.argwhere(maps.plan_free)                                 # (n, 2)
    near = maps.plan_frame.index_to_world(cells)
    return tuple(int(v) for v in cells[int(np.argmin(np.linalg.norm(near - np.asarray(xy, float)[None], axis=1)))])


def prepare_sequences(setup: SceneSetup, indices, n_goals: int) -> tuple[list, list]:
    """Sequences `indices` of the setup's scene drawn and made ready: ([`episodes.ReadyEpisode` (k, the
    GoalSequence, env, task of goal 0, rng)], not made [{"episode_id": sequence id, "scene", "reason"}]), the
    runs as `lockstep.run_lockstep` takes them with `steps=sequence_steps`."""
    runs, not_made = [], []
    for k in indices:
        seq, reason = draw_sequence(setup, k, n_goals)
        if seq is None:
            not_made.append({"episode_id": sequence_id(setup.scene.name, k), "scene": setup.scene.name,
                             "reason": reason})
            continue
        runs.append(setup.ready(k, seq.goals[0])._replace(episode=seq))
    return runs, not_made


def sequence_steps(env, agent, seq: GoalSequence, task, protocol: ProtocolConfig, rng: np.random.Generator,
                   trace: list | None = None):
    """The protocol of a whole sequence as one generator (the signature of `protocol.episode_steps`, for the
    lock-step driver): it yields every inference request of every goal in turn and returns the list of the
    goals' records (the module docstring). task: goal 0's."""
    records: list = []
    for i, planned in enumerate(seq.goals):
        moved, ep = 0.0, planned
        if i:
            ep, moved, failure = _start_here(env, seq, i)
            if failure:
                records += [{**_unrun(g, failure, protocol), **_extra(seq, j, 0.0)}
                            for j, g in enumerate(seq.goals[i:], start=i)]
                break
            image = env.sim.render(*ep.goal_view, segmentation=False).rgb if ep.goal_type == "image" else None
            task = make_task(ep, seq.maps, seq.plan, image, seq.eval_config, task.rooms)   # the same level's rooms
        r = yield from episode_steps(env, agent, ep, task, protocol, rng, trace, carry=i > 0)
        records.append({**r, **_extra(seq, i, moved)})
    return records


def _extra(seq: GoalSequence, i: int, moved: float) -> dict:
    """A goal record's sequence fields (the module docstring)."""
    return {"sequence_id": seq.sequence_id, "goal_index": i, "goals": len(seq.goals),
            "planned_geodesic": round(float(seq.goals[i].geodesic_distance), 4), "start_moved": round(float(moved), 4)}


def _start_here(env, seq: GoalSequence, i: int) -> tuple[Episode | None, float, str]:
    """(goal i as an episode from where the agent stands, metres its start was moved, "") or (None, 0,
    failure) when no start near the agent is accepted or no success position is reachable from it.

    The geodesic (and the expert) are measured from the planning-grid cell nearest the agent, at most a
    cell's half diagonal (3.5 cm) off where it stands, unless the agent stands in no free cell."""
    maps, pose, planned = seq.maps, env.pose.copy(), seq.goals[i]
    spec, targets = seq.specs[i]
    cell = _free_cell(maps, pose[:2])
    centre = maps.plan_frame.index_to_world(np.array(cell))
    try:
        ep, _ = goal_episode(maps, planned.goal_type, spec, targets, cell, planned.episode_id, "eval")
    except PlanningError:
        return None, 0.0, "unreachable"
    for xy in (pose[:2], centre):
        start = replace(ep, start=np.array([xy[0], xy[1], pose[2]]))
        try:
            env.check_episode(start)
            return start, float(np.linalg.norm(xy - pose[:2])), ""
        except EpisodeError:
            continue
    return None, 0.0, "start_refused"


def _unrun(ep: Episode, failure: str, protocol: ProtocolConfig) -> dict:
    """The record of a goal that could not start: failed, no steps (the fields `protocol.record` writes)."""
    return {"episode_id": ep.episode_id, "scene": ep.scene, "level": int(ep.level), "goal_type": ep.goal_type,
            "category": ep.category, "category_seen": ep.category_seen, "success": False, "spl": 0.0,
            "geodesic": round(float(ep.geodesic_distance), 4), "spl_reference": None,
            "straight": 0.0, "difficulty": 1.0, "path_length": 0.0, "collisions": 0, "steps": 0,
            "inferences": 0, "recoveries": 0, "oracle_steps": 0, "failure": failure, "final_distance": None,
            "start": [], "goal": [round(float(v), 3) for v in ep.goal], "goal_given": ep.goal_type == "point",
            "positions": [], "seconds": 0.0, **protocol.labels()}


def sequence_summary(records: list[dict]) -> dict:
    """GOAT-Bench's scores of sequence records (fractions): {"goals": per goal type and "all", each
    {"n", "sr", "spl"} over the goals (each goal one trial); "sequences": n, "all_reached" (the fraction
    of sequences whose every goal was reached) and "goals_reached" (the mean fraction of a sequence's
    goals reached)}."""
    by: dict = {}
    for r in records:
        for key in (r["goal_type"], "all"):
            by.setdefault(key, []).append(r)
    goals = {k: {"n": len(rs), "sr": float(np.mean([r["success"] for r in rs])),
                 "spl": float(np.mean([r["spl"] for r in rs]))} for k, rs in sorted(by.items())}
    seqs: dict = {}
    for r in records:
        seqs.setdefault(r["sequence_id"], []).append(bool(r["success"]))
    reached = [np.mean(v) for v in seqs.values()]
    return {"goals": goals, "sequences": {"n": len(seqs), "all_reached": float(np.mean([all(v) for v in seqs.values()]))
                                          if seqs else 0.0, "goals_reached": float(np.mean(reached)) if seqs else 0.0}}
