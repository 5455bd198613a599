"""The learned agent: ThreeDiff's `PlannerPolicy` under the §6.1 protocol.

At every inference the policy draws `ProtocolConfig.n_samples` (16 by default, the paper's 30)
trajectories of 16 agent-frame waypoints from the RGB-D frame and the
believed pose (the planner, then the refiner when the checkpoint has one and
`refine` is on; the w/o refiner ablation turns it off), and
`aggregation.aggregate` turns them into the one trajectory the protocol
executes: "mean" (the paper), "sample", "safest" by the SDF of the last
depth frame (`PlannerPolicy.sdf(state)`, the released code's choice), or "seen", the
mean checked against every obstacle depth has shown in the episode (the agent
keeps an `occupancy.ObstacleGrid` on the plan's planning grid, as A* on plan +
depth does; its camera model is the one the runner gives every agent).

The policy's generator is seeded per episode from the episode's generator,
so an evaluation is reproducible and independent of order, shards and workers.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry.frames import to_world_frame
from ..provenance import checkpoint_fingerprint, file_sha256, run_name
from .agent import Agent, Task
from .aggregation import aggregate
from .baselines import plan_blocked
from .occupancy import ObstacleGrid, depth_obstacles
from .protocol import ProtocolConfig

_POLICIES: dict = {}   # (checkpoint sha256, device) -> its loaded policy, one per content and process: jobs reuse it
_HASHES: dict = {}     # (path, size, mtime_ns, inode) -> the file's sha256, so an unchanged file is hashed once
_LOADED: dict = {}     # path -> the sha256 of its last loaded content


class LearnedAgent(Agent):
    """Wraps a `PlannerPolicy`-like object (`floverse_lite.models.policy`: reset(task) -> state,
    sample_batch(states, frames, n, generators, refine[, sampler, denoise_steps]), sdf(state)) as an `Agent`;
    the protocol's `sampler` and `denoise_steps` are passed when they are not the defaults (DDPM, trained steps).

    The agent owns its episode: `reset` keeps the `EpisodeState` the policy returns, and every
    inference passes it, so many agents can share one loaded policy (`act_batch`: one batched
    inference for several of them) without sharing a history.
    """

    def __init__(self, policy, protocol: ProtocolConfig, refine: bool = True, name: str = "learned", camera=None):
        if protocol.aggregation == "seen" and camera is None:
            raise ValueError("aggregation 'seen' needs the agent's camera (a SimConfig) to place depth points")
        self.policy, self.protocol, self.refine, self.name, self.camera = policy, protocol, refine, name, camera
        self.privileged = False
        self._rng = np.random.default_rng(0)
        self.generator = None         # the policy's sampling generator (torch), seeded per episode by `seed`
        self.state = None
        self.seen = None              # "seen": the obstacles depth has shown this episode (world grid)

    def seed(self, seed: int) -> None:
        """Seed the policy's sampling and the "sample" aggregation (the protocol calls it per episode)."""
        import torch

        self._rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(int(seed))

    def reset(self, task: Task) -> None:
        if self.generator is None:
            self.seed(0)
        self.state = self.policy.reset(_policy_task(task))
        if self.protocol.aggregation == "seen":
            self.seen = ObstacleGrid(plan_blocked(task.floor_plan)[1])     # the planning grid's frame, 5 cm

    def next_goal(self, task: Task) -> None:
        """The next goal of a sequence (`evaluation.sequences`) in the same level: a new task for the policy,
        keeping the episode's memory: the frame features and poses of its history, the walked path and
        (aggregation "seen") every obstacle depth has shown."""
        old, seen = self.state, self.seen
        if old is None:                  # no goal before: a first goal
            self.reset(task)
            return
        self.state = self.policy.reset(_policy_task(task))
        for name in ("frames", "poses", "walked"):
            getattr(self.state, name).extend(getattr(old, name))
        self.state.memory = getattr(old, "memory", None)       # a memory refiner's obstacles stay too
        self.seen = seen

    def act(self, obs: dict) -> np.ndarray:
        return LearnedAgent.act_batch([self], [obs])[0]

    @staticmethod
    def act_batch(agents: list, observations: list) -> list:
        """Each agent's answer to its observation, with one batched inference per policy they share.

        agents: reset `LearnedAgent`s (one per episode); observations: their requests
        (`protocol.episode_steps`). Agents of one policy, refine flag and sample count are answered by one
        `policy.sample_batch` (each episode sampling with its own generator), so the answers are those each
        agent's `act` gives alone; each then aggregates its own samples. (Sampler and denoising steps
        split groups too.)
        """
        if len(agents) != len(observations):
            raise ValueError(f"{len(agents)} agents need {len(observations)} observations")
        if any(a.state is None for a in agents):
            raise RuntimeError("a LearnedAgent answers only after reset(task)")
        groups: dict = {}
        for i, a in enumerate(agents):
            p = a.protocol
            groups.setdefault((id(a.policy), a.refine, p.n_samples, p.sampler, p.denoise_steps), []).append(i)
        out: list = [None] * len(agents)
        for idx in groups.values():
            group, obs = [agents[i] for i in idx], [observations[i] for i in idx]
            a0, p = group[0], group[0].protocol
            kw = {} if (p.sampler, p.denoise_steps) == ("ddpm", None) else \
                {"sampler": p.sampler, "denoise_steps": p.denoise_steps}
            samples = a0.policy.sample_batch([a.state for a in group], [(o["rgb"], o["depth"], o["pose"]) for o in obs],
                                             p.n_samples, [a.generator for a in group], refine=a0.refine, **kw)
            for i, a, s, o in zip(idx, group, samples, obs):
                out[i] = a.aggregate(s, o)
        return out

    def aggregate(self, samples: np.ndarray, obs: dict) -> np.ndarray:
        """The one trajectory (K, 2) this agent executes from its policy's samples (n, K, 2) at `obs`
        (`ProtocolConfig.aggregation`; "seen" adds this frame's depth obstacles to the episode's grid)."""
        cfg = self.protocol
        sdf = _sdf_function(self.policy, self.state) if cfg.aggregation == "safest" else None
        if cfg.aggregation == "seen":
            sdf = self._seen_clearance(obs)
        return aggregate(np.asarray(samples, float), cfg.aggregation, rng=self._rng, sdf=sdf, execute=cfg.execute,
                         radius=getattr(self.camera, "agent_radius", 0.18))

    def _seen_clearance(self, obs: dict):
        """Add this frame's depth obstacles to the episode's grid; (M, 2) agent-frame points -> (M,) metres."""
        if obs is None or self.seen is None:
            raise ValueError("aggregation 'seen' needs the observation and a reset agent")
        pose = np.asarray(obs["pose"], float)                       # the believed pose: all the agent knows
        self.seen.add(depth_obstacles(obs["depth"], pose, self.camera))
        return lambda pts: self.seen.clearance(to_world_frame(np.asarray(pts, float), pose))


def _policy_task(task: Task) -> Task:
    """The task as the policy takes it (`Task` is the policy's own type: nothing to convert)."""
    return task


def _sdf_function(policy, state):
    """A function (M, 2) agent-frame points -> (M,) metres from what `policy.sdf(state)` returns.

    A `models.sdf.LocalSDF` (what `PlannerPolicy.sdf(state)` returns: read with its `clearance`), a
    function already, or an SDF map the policy's refiner reads (`refiner.clearance(sdf, xy)`).
    """
    s = policy.sdf(state)
    if hasattr(s, "clearance"):
        return s.clearance
    if callable(s):
        return s
    refiner = getattr(policy, "refiner", None)
    if refiner is None or not hasattr(refiner, "clearance"):
        raise ValueError("aggregation 'safest' needs the policy's SDF: this checkpoint has no refiner "
                         "(use --aggregation mean or sample)")
    import torch

    def read(points: np.ndarray) -> np.ndarray:
        xy = torch.as_tensor(np.asarray(points, np.float32))[None]           # (1, M, 2)
        with torch.no_grad():
            return refiner.clearance(s, xy)[0].cpu().numpy()

    return read


class learned_factory:
    """A picklable `factory(maps, camera, config) -> LearnedAgent` for the runner (spawned workers load once).

    label: the agent's name in records and tables; by default the run's name (`provenance.run_name`:
    the checkpoint's stem, or its folder's name for a generic stem such as checkpoint.pt, so that
    `runs/abl_no_plan/checkpoint.pt` is "abl_no_plan"), with "-no-refiner" when `refine` is off.
    Loaded policies are shared within a process by the checkpoint's content and device (`_policy`): a
    file rewritten by training is loaded again, an unchanged one is not.

    device: where each process runs the policy's networks, "cpu" (the default), "cuda" or "auto"
    (`models.device.resolve_device`, resolved in the process that loads it). With CUDA, the evaluation's
    worker processes each load the policy onto the one GPU and share it; the simulator, the rendering
    and the aggregation stay on the CPU, one core per worker. The device is not part of the records
    (`fingerprint`): one seed draws the same noise on every device (`models.device`).
    """

    def __init__(self, checkpoint, refine: bool = True, label: str | None = None, device: str = "cpu"):
        from ..models.device import resolve_device

        resolve_device(device)              # refused here, before any worker starts: an unknown name, cuda without one
        self.checkpoint, self.refine, self.device = str(Path(checkpoint).resolve()), refine, str(device)
        self.label = label or (run_name(checkpoint) + ("" if refine else "-no-refiner"))

    def check(self, eval_config) -> None:
        """ValueError, before any episode, when the checkpoint cannot sample as `eval_config.protocol` asks (a
        distilled student samples only in its own DDIM steps: `PlannerConfig.check_sampling`)."""
        from ..models.checkpoint import peek
        from ..models.planner import PlannerConfig

        p = eval_config.protocol
        PlannerConfig.from_dict(peek(self.checkpoint).config).check_sampling(p.sampler, p.denoise_steps)

    def fingerprint(self) -> dict:
        """What identifies this agent in a run folder: the checkpoint's sha256 and size, and `refine`."""
        return {**checkpoint_fingerprint(self.checkpoint), "refine": bool(self.refine)}

    def __call__(self, maps, camera, eval_config):
        return LearnedAgent(_policy(self.checkpoint, self.device), eval_config.protocol, refine=self.refine,
                            name=self.label, camera=camera)


def _policy(checkpoint: str, device: str = "cpu"):
    """The `PlannerPolicy` of a checkpoint file on `device`, loaded once per content, device and process.

    The file's sha256 and the device are the key (`_POLICIES`); the sha256 is computed again only when the file's size,
    modification time or inode changed (`_HASHES`), so a checkpoint retrained in place is read anew
    and every episode of an unchanged one costs one `stat`.
    """
    st = Path(checkpoint).stat()
    key = (checkpoint, st.st_size, st.st_mtime_ns, st.st_ino)
    digest = _HASHES.get(key)
    if digest is None:
        digest = _HASHES[key] = file_sha256(checkpoint)
    stale = _LOADED.get(checkpoint)
    if stale is not None and stale != digest and stale not in {d for c, d in _LOADED.items() if c != checkpoint}:
        for key in [k for k in _POLICIES if k[0] == stale]:
            del _POLICIES[key]                       # the file's old weights: no path names them any more
    _LOADED[checkpoint] = digest
    if (digest, device) not in _POLICIES:
        import torch

        from ..models.policy import PlannerPolicy

        # one thread per process: an evaluation parallelises over worker processes, and torch's
        # thread pool fighting other processes for the cores made inference ~10x slower (measured)
        torch.set_num_threads(1)
        _POLICIES[digest, device] = PlannerPolicy.load(checkpoint, device=device)
    return _POLICIES[digest, device]
