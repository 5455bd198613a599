"""The evaluation protocol of paper §6.1, run in the kit's simulator.

The paper: "At inference, ThreeDiff predicts the next 16 waypoints, and the
first 10 are selected as the next action sequence. [...] ThreeDiff and its
variants generate 30 trajectories per inference step and average them [...]
if a collision occurs, the agent returns to its previous state, reorients
itself toward the goal, and then infers the following action based on the
updated state. [...] An episode is considered successful if the agent reaches
within a distance d of the goal within at most T_max steps and incurs fewer
than delta_max collisions. [...] d = 1, T_max = 500, delta_max = 15."

The kit's reading, step by step (`run_episode`):

1. Inference. The agent gets RGB, depth and the pose it believes (the true
   pose plus `pose_noise_*`, drawn afresh at every inference) and returns K
   agent-frame waypoints (`predict` = 16 for the learned planner; how its
   `n_samples` samples (the kit's 16, the paper's 30) become one trajectory is the agent's
   aggregation, `floverse_lite.evaluation.aggregation`). The waypoints are in the frame of
   the pose the agent believes; the body executes them from where it really is.
2. Execution. The first `execute` = 10 waypoints are executed one by one, each
   a straight, collision-checked motion in `FloVerseEnv` (one env step each).
3. A step is one executed waypoint, not one inference (nor one `FloVerseEnv` action of 8 waypoints, the
   env's own step when it is used directly; this env takes one waypoint per action). Why: the expert's and
   the planner's waypoints are 10 cm apart, so 10 waypoints move about 1 m; if
   a step were one inference, T_max = 500 would allow ~500 m, never binding
   in an apartment, while 500 waypoints allow ~50 m, 5-10 times a typical
   geodesic distance: a limit that fails agents that wander, like habitat's
   500 primitive actions of 0.25 m. It also makes the success check run after
   every waypoint, so an agent passing through the goal region succeeds there.
4. Collisions and the safety mechanism. A waypoint motion that touches the
   scene stops at the last free pose and counts one collision (the env). Then
   the evaluator returns the agent to its previous state, the pose before that
   waypoint (the way back is added to the path length, as a real robot drives
   it; it is not a step), turns it toward the goal and infers again; the rest
   of the action is dropped. "Toward the goal" uses only what the agent was given:
   - point goals (and object/image goals run with `goal_position_given`):
     the heading from the pose the agent believes to its goal point; the body
     turns by that relative angle (under pose noise it turns by what it believes);
   - object and image goals without a goal position (the default): the agent is
     never told where the goal is, so the evaluator turns it toward the end of
     the trajectory it chose last (the agent's own estimate of where to go),
     again as a relative turn from the pose it believes. No oracle is used.
5. End. Success: within d = `success_distance` (1 m) of the goal (ObjectNav: of
   any instance's viewpoint) with at most delta_max = 15 collisions (§4 says
   "exceed", §6 "fewer than"; the env fails the 16th). Failure causes:
   "collisions" (more than delta_max), "steps" (T_max reached), "invalid_action"
   (the agent returned NaN or a wrong shape), or the reason an agent gives when it ends its
   episode itself: an answer of no waypoints ((0, 2)) with a non-empty `agent.stop_reason` (the
   search agents' "search_exhausted", `evaluation.explorer`). There is no stop action for success.
6. A privileged detector: an agent whose `segmentation_goals` names the episode's goal type is also
   given the simulator's segmentation of its view at every inference (`obs["seg"]`, (H, W) int32
   object ids, rendered at the true pose), and the episode's record says `privileged_detector: true`.

What is not done by default, unlike the released code (REFERENCE §6): no
episode starts from expert frames (the agent's history starts empty), and on a
collision nothing moves the agent along the true shortest path. That
`oracle_recovery` fallback exists only behind its flag: after a collision the
agent is returned, then driven `execute` waypoints along the true shortest path
(A* on the simulator's navigable map); every record it touches says
`oracle_recovery: true`.
"""
from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace

import numpy as np

from .. import validate
from ..errors import PlanningError
from ..geometry.astar import plan_path, resample_path
from ..geometry.frames import to_agent_frame, to_world_frame, wrap_angle
from ..sim.env import FloVerseEnv
from ..sim.episode import Episode
from .agent import Agent, Task
from .aggregation import AGGREGATIONS
from .metrics import difficulty, spl

SAMPLERS = ("ddpm", "ddim", "dpm")   # `models.diffusion.SAMPLERS`, named here without importing torch
# ProtocolConfig fields that older run manifests lack, with the value those runs used (`provenance.check_manifest`)
ADDED_DEFAULTS = {"sampler": "ddpm", "denoise_steps": None}
# the denoising steps a sampler takes when none are named (None: every trained step, 10 for the bundled planners)
SAMPLER_STEPS = {"ddpm": None, "ddim": 5, "dpm": 5}
# the paper's sampling (§6.1): 30 samples, each by DDPM in every trained step; a named preset. The kit's default
# draws 16, which held the paper's success in closed loop at about half the U-Net rows (docs/measured.md)
PAPER_SAMPLING = {"sampler": "ddpm", "denoise_steps": None, "n_samples": 30}
SAMPLING_LABELS = ("sampler", "denoise_steps", "n_samples")    # the labels that only a learned agent's run means


@dataclass(frozen=True)
class ProtocolConfig:
    """The §6.1 protocol's numbers (metres, radians) and the evaluator's flags."""

    predict: int = 16                  # waypoints the learned planner predicts per inference
    execute: int = 10                  # of which the first 10 are executed
    n_samples: int = 16                # sampled trajectories per inference (learned agents; the paper's 30)
    aggregation: str = "mean"          # how they become one: "mean" | "sample" | "safest" | "seen"
    success_distance: float = 1.0      # d
    max_steps: int = 500               # T_max, in executed 10 cm waypoints (FloVerseEnv's max_steps counts actions)
    max_collisions: int = 15           # delta_max: the 16th collision fails the episode
    safety: bool = True                # the safety mechanism (off: the agent stays where it stopped)
    oracle_recovery: bool = False      # the released code's fallback along the true shortest path (labelled)
    goal_position_given: bool = False  # object/image goals: also give the goal point (labelled)
    pose_noise_xy: float = 0.0         # m, std of the noise on each coordinate of the believed pose
    pose_noise_yaw: float = 0.0        # rad, std of the noise on its yaw
    max_step_distance: float = 2.0     # m, longest single waypoint motion (longer ones are shortened)
    sampler: str = "ddpm"              # learned agents' denoising sampler: "ddpm" (the paper's) | "ddim" | "dpm"
    denoise_steps: int | None = None   # reverse steps K' <= the trained ones (None: all of them, 10)

    def __post_init__(self):
        validate.positive_int("predict", self.predict)
        validate.positive_int("execute", self.execute, maximum=self.predict)
        validate.positive_int("n_samples", self.n_samples)
        validate.check_choice("aggregation", self.aggregation, AGGREGATIONS)
        validate.finite("success_distance", self.success_distance, above=0.0)
        validate.positive_int("max_steps", self.max_steps)
        validate.positive_int("max_collisions", self.max_collisions, minimum=0)
        for name in ("safety", "oracle_recovery", "goal_position_given"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, not {getattr(self, name)!r}")
        validate.finite("pose_noise_xy", self.pose_noise_xy, minimum=0.0)
        validate.finite("pose_noise_yaw", self.pose_noise_yaw, minimum=0.0)
        validate.finite("max_step_distance", self.max_step_distance, above=0.0)
        validate.check_choice("sampler", self.sampler, SAMPLERS)
        if self.denoise_steps is not None:       # its upper bound is the checkpoint's trained steps (at sampling)
            validate.positive_int("denoise_steps", self.denoise_steps)

    def paper_sampling(self) -> "ProtocolConfig":
        """This protocol with the paper's sampling (`PAPER_SAMPLING`: 30 samples x 10 DDPM steps)."""
        return replace(self, **PAPER_SAMPLING)

    def labels(self) -> dict:
        """The flags every output carries, so a result using privileged information says so; the sampler
        and its steps whenever they are not the paper's (DDPM, all trained steps), and the samples whenever
        they are not the paper's 30 (the kit's default: 16): records made with the paper's sampling carry
        none of them."""
        out = {"oracle_recovery": self.oracle_recovery, "goal_position_given": self.goal_position_given,
               "aggregation": self.aggregation, "pose_noise_xy": self.pose_noise_xy,
               "pose_noise_yaw": self.pose_noise_yaw}
        if (self.sampler, self.denoise_steps) != ("ddpm", None):
            out.update(sampler=self.sampler, denoise_steps=self.denoise_steps)
        if self.n_samples != PAPER_SAMPLING["n_samples"]:
            out["n_samples"] = self.n_samples
        return out

    def to_json(self) -> dict:
        return asdict(self)


class ProtocolEnv(FloVerseEnv):
    """`FloVerseEnv` with one waypoint per step and the two moves the evaluator makes itself.

    Constructed like FloVerseEnv (waypoints_per_action is fixed to 1, max_steps
    and max_collisions come from the protocol).
    """

    def __init__(self, scene, level: int = 0, protocol: ProtocolConfig | None = None, **kw):
        cfg = protocol or ProtocolConfig()
        super().__init__(scene, level, waypoints_per_action=1, max_step_distance=cfg.max_step_distance,
                         max_steps=cfg.max_steps, max_collisions=cfg.max_collisions, **kw)
        # The agent looks at a frame only when it infers (every 10 steps), so frames are rendered on first
        # use: the same images, about half the time per step.
        render = self.sim.render
        self.sim.render = lambda x, y, yaw, segmentation=None: _Deferred(render, (x, y, yaw, segmentation))

    def _observation(self):
        return _LazyObservation(super()._observation)

    def fork(self) -> "ProtocolEnv":
        """Another environment on the same simulator, with its own episode state (pose, counters, path).

        For running several episodes of a level at once (`evaluation.lockstep`): the simulator's
        queries (render, collision checks) are pure functions of the pose they are given, and every
        per-episode attribute is rebound, never changed in place, by reset and step. Close only the original.
        """
        other = copy.copy(self)
        other.episode, other._done = None, False
        return other

    def check_episode(self, ep: Episode) -> None:
        """Raise EpisodeError when `ep` cannot run here (e.g. the agent at its start touches scene geometry)."""
        self._check_episode(ep)

    def segmentation(self) -> np.ndarray:
        """(H, W) int32 object id per pixel of the current view (-1: none): the privileged detector's input."""
        return self.sim.render(*self.pose, segmentation=True).seg

    def return_to(self, pose) -> dict:
        """Put the agent back at world pose (3,) [x, y, yaw] (the safety mechanism); returns the observation.

        The distance back is walked (added to the path length); it is not a step.
        """
        pose = np.asarray(pose, float).reshape(3)
        self.path_length += float(np.linalg.norm(pose[:2] - self.pose[:2]))
        self.pose = np.array([pose[0], pose[1], float(wrap_angle(pose[2]))])
        self.path_xy = np.vstack([self.path_xy, self.pose[None, :2]])
        self._view = self.sim.render(*self.pose, segmentation=False)
        return self._observation()

    def shortest_path(self, xy) -> np.ndarray | None:
        """(N, 2) world waypoints every 10 cm of the true shortest path from `xy` to the goal, or None.

        Privileged information (the simulator's navigable map): only the oracle fallback uses it.
        """
        free, frame = self._planning_grid()
        cells = np.argwhere(free)                                        # (n, 2) row, col
        if not len(cells):
            return None
        # the agent stopped beside an obstacle: start from the nearest free 5 cm cell (a coarse cell is
        # free only when all its pixels are, so the agent's own cell may not be)
        near = frame.index_to_world(cells)
        first = near[int(np.argmin(np.linalg.norm(near - np.asarray(xy, float)[None], axis=1)))]
        try:
            res = plan_path(free, first, self.episode.goal, frame)
        except PlanningError:
            return None
        return resample_path(np.vstack([np.asarray(xy, float)[None], res.path_xy]), 0.10) if res.found else None


class _Deferred:
    """A simulator frame rendered when one of its fields (rgb, depth, seg, pose) is first read."""

    def __init__(self, render, args):
        self._render, self._args, self._frame = render, args, None

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        if self._frame is None:
            self._frame = self._render(*self._args)
        return getattr(self._frame, name)


class _LazyObservation(Mapping):
    """The env's observation dict, built on first access (see `ProtocolEnv`)."""

    def __init__(self, make):
        self._make, self._obs = make, None

    def _get(self) -> dict:
        if self._obs is None:
            self._obs = self._make()
        return self._obs

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


def run_episode(env: ProtocolEnv, agent: Agent, episode: Episode, task: Task, protocol: ProtocolConfig,
                rng: np.random.Generator, trace: list | None = None) -> dict:
    """Run one episode under the protocol; returns its record (see `record_fields`).

    rng: the episode's generator (pose noise; an agent with a `seed(int)` method is seeded from it). trace: when a list, one dict per
    inference is appended (rgb, depth, true and believed pose, the chosen
    trajectory in world coordinates, the step and the collisions so far) for an image strip of the episode.
    The protocol itself is `episode_steps`; this drives it with `agent.act`.
    """
    return drive(episode_steps(env, agent, episode, task, protocol, rng, trace), agent)


def drive(steps, agent):
    """Answer a protocol generator's inference requests (`episode_steps`, `sequences.sequence_steps`) with
    `agent.act` until it ends; returns what it returns (an episode's record, a sequence's records)."""
    try:
        obs = next(steps)
        while True:
            obs = steps.send(agent.act(obs))
    except StopIteration as end:
        return end.value


def episode_steps(env: ProtocolEnv, agent: Agent, episode: Episode, task: Task, protocol: ProtocolConfig,
                  rng: np.random.Generator, trace: list | None = None, carry: bool = False):
    """The protocol of one episode as a generator: it yields each inference request, the observation
    {"rgb", "depth" (H, W) m, "pose" believed (3,)} the agent must answer, and is sent the agent's
    (K, 2) waypoints; it returns the episode's record (`StopIteration.value`).

    Written once for both drivers: `run_episode` (one episode, `agent.act`) and the lock-step driver
    of `evaluation.lockstep` (B episodes, one batched inference for all of them). The agent is seeded
    and reset here; the generator never calls `agent.act`. The time in the record is the episode's
    wall time from its reset to its end (with a lock-step driver, including its batch mates' turns).

    carry: the episode is a later goal of a sequence (`evaluation.sequences`): the agent is given the new
    goal by `agent.next_goal(task)`, which keeps what it remembers (its map, its history), and is not seeded
    again; an agent without `next_goal` is reset. The record's `memory_kept` says which happened.
    """
    ep = replace(episode, success_distance=protocol.success_distance)
    obs, info = env.reset(options={"episode": ep})
    detector = task.goal_type in getattr(agent, "segmentation_goals", ())   # step 6 of the module docstring
    kept = carry and callable(getattr(agent, "next_goal", None))
    if kept:
        agent.next_goal(task)
    else:
        if hasattr(agent, "seed"):             # a sampling agent: its randomness is the episode's
            agent.seed(int(rng.integers(2 ** 31)))
        agent.reset(task)
    t0 = time.perf_counter()
    done, failure = False, ""
    inferences = recoveries = oracle_steps = 0
    while not done:
        true_pose = env.pose.copy()
        believed = believed_pose(true_pose, protocol, rng)
        ask = {"rgb": obs["rgb"], "depth": obs["depth"][..., 0], "pose": believed}
        if detector:
            ask["seg"] = env.segmentation()
        traj = np.asarray((yield ask), float)
        inferences += 1
        if traj.shape == (0, 2) and getattr(agent, "stop_reason", ""):
            failure = str(agent.stop_reason)                             # the agent ended its episode
            break
        if traj.ndim != 2 or traj.shape[-1] != 2 or len(traj) == 0 or not np.isfinite(traj).all():
            failure = "invalid_action"
            break
        chosen = traj[:protocol.execute]                                 # (k, 2) agent frame at `believed`
        world = to_world_frame(chosen, true_pose)                         # (k, 2) where the body goes
        if trace is not None:
            trace.append({"rgb": obs["rgb"].copy(), "depth": obs["depth"][..., 0].copy(), "pose": true_pose,
                          "believed": believed, "trajectory": world.copy(), "step": env.steps,
                          "collisions": env.collisions})
        for q in world:
            before = env.pose.copy()
            local = _bounded(to_agent_frame(q[None], env.pose), protocol.max_step_distance)  # (1, 2)
            obs, _, terminated, truncated, info = env.step(local)
            done = terminated or truncated
            if info["collided"] and not done:
                if protocol.safety or protocol.oracle_recovery:  # back to the previous pose, facing the goal
                    recoveries += 1
                    turn = recovery_turn(task, believed, true_pose, before, chosen)
                    obs = env.return_to([before[0], before[1], before[2] + turn])
                if protocol.oracle_recovery:
                    obs, done, n = _oracle_moves(env, protocol)
                    oracle_steps += n
                break
            if done:
                break
    if failure:
        success = False
    else:
        success = bool(info["success"])
        failure = "" if success else ("collisions" if env.collisions > env.max_collisions else "steps")
    out = record(env, ep, task, protocol, success, failure, inferences, recoveries, oracle_steps,
                 time.perf_counter() - t0)
    if detector:
        out["privileged_detector"] = True
    if carry:
        out["memory_kept"] = kept
    return out


def believed_pose(true_pose: np.ndarray, protocol: ProtocolConfig, rng: np.random.Generator) -> np.ndarray:
    """(3,) the pose the agent is given: the true one plus Gaussian noise (fresh at every inference)."""
    if protocol.pose_noise_xy == 0 and protocol.pose_noise_yaw == 0:
        return true_pose.copy()
    n = rng.normal(size=3) * [protocol.pose_noise_xy, protocol.pose_noise_xy, protocol.pose_noise_yaw]
    return np.array([true_pose[0] + n[0], true_pose[1] + n[1], float(wrap_angle(true_pose[2] + n[2]))])


def recovery_turn(task: Task, believed: np.ndarray, true_at_inference: np.ndarray, before: np.ndarray,
                  chosen: np.ndarray) -> float:
    """Radians to turn (counter-clockwise) at `before` (true world pose) to face "toward the goal".

    The agent's belief at `before` is its belief at the inference moved by the
    true motion since (odometry is exact; only the absolute pose is noisy). The
    target is the goal point when the agent was given one, else the end of the
    trajectory it chose (`chosen`, (k, 2) agent frame at `believed`).
    """
    rel = to_agent_frame(before[None], true_at_inference)[0]              # (3,) motion since the inference
    belief = to_world_frame(rel[None], believed)[0]                        # (3,) believed pose at `before`
    if task.goal_xy is not None:
        target = np.asarray(task.goal_xy, float)
    else:
        target = to_world_frame(chosen[-1:], believed)[0]
    d = target - belief[:2]
    if np.hypot(*d) < 1e-6:
        return 0.0
    return float(wrap_angle(math.atan2(d[1], d[0]) - belief[2]))


def _oracle_moves(env: ProtocolEnv, protocol: ProtocolConfig):
    """The released code's fallback: `execute` waypoints along the true shortest path. Returns (obs, done, n)."""
    path = env.shortest_path(env.pose[:2])
    obs, done, n = env._observation(), False, 0
    if path is None:
        return obs, done, n
    for q in path[1:protocol.execute + 1]:
        obs, _, terminated, truncated, info = env.step(_bounded(to_agent_frame(q[None], env.pose),
                                                                protocol.max_step_distance))
        n += 1
        done = terminated or truncated
        if done or info["collided"]:
            break
    return obs, done, n


def _bounded(local: np.ndarray, longest: float) -> np.ndarray:
    """(1, 2) agent-frame waypoint shortened to at most `longest` metres (the env refuses longer ones)."""
    d = float(np.linalg.norm(local[0]))
    return local * (longest / d) if d > longest else local


def record(env: ProtocolEnv, ep: Episode, task: Task, protocol: ProtocolConfig, success: bool, failure: str,
           inferences: int, recoveries: int, oracle_steps: int, seconds: float) -> dict:
    """One line of episodes.jsonl: what happened in the episode, and what the agent was given."""
    straight = float(np.linalg.norm(ep.goal - ep.start[:2]))
    r3 = lambda a: [round(float(v), 3) for v in a]  # noqa: E731 - millimetres are plenty
    reference = env.spl_reference()      # l: to the success region (metrics), measured once per episode
    return {"episode_id": ep.episode_id, "scene": ep.scene, "level": int(ep.level), "goal_type": ep.goal_type,
            "category": ep.category, "category_seen": ep.category_seen,
            "success": bool(success), "spl": spl(success, reference, env.path_length),
            "geodesic": round(float(ep.geodesic_distance), 4), "spl_reference": round(reference, 4),
            "straight": round(straight, 4), "difficulty": round(difficulty(ep.geodesic_distance, straight), 4),
            "path_length": round(float(env.path_length), 4), "collisions": int(env.collisions),
            "steps": int(env.steps), "inferences": int(inferences), "recoveries": int(recoveries),
            "oracle_steps": int(oracle_steps), "failure": failure,
            "final_distance": round(float(ep.distance_to_goal(env.pose[:2])), 4),
            "start": r3(ep.start), "goal": r3(ep.goal), "goal_given": task.goal_xy is not None,
            "positions": [r3(p) for p in env.path_xy], "seconds": round(seconds, 3), **protocol.labels()}
