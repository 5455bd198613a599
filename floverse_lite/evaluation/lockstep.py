"""Run a job's episodes one at a time, or B learned episodes in lock-step with one batched inference.

The §6.1 protocol is written once, as the generator `protocol.episode_steps`: it yields each
inference request and is sent the agent's waypoints. `run_lockstep(runs, make_agent, config, B)`:

- B = 1: each episode in turn, answered by its agent's `act` (`protocol.run_episode`);
- B > 1: up to B episodes at once, each in its own view of the level's environment
  (`ProtocolEnv.fork`: its own pose, counters and path over the one simulator, whose queries are
  pure functions of the pose they are given). At every round the pending requests of all running
  episodes are answered by one call of the agents' public batch method (`agent.act_batch`: for
  learned agents of one policy `LearnedAgent.act_batch`, one `PlannerPolicy.sample_batch` for all
  of them); an episode that ends frees its slot, which the next episode of the job takes.

Each episode keeps its own generators (pose noise, the policy's sampling), so its record is the
one it gets alone (tested), apart from `seconds`, its wall time including its batch mates' turns.
An episode the environment refuses at its start (`EpisodeError`) gives {"reason": ...} instead
of a record, and the others go on.
"""
from __future__ import annotations

from ..errors import EpisodeError
from .agent import act_batch
from .protocol import ProtocolConfig, drive, episode_steps


def run_lockstep(runs, make_agent, protocol: ProtocolConfig, batch: int = 1, traces: dict | None = None,
                 steps=episode_steps):
    """Yield (k, record or {"reason": str}) for each of `runs`, in the order the episodes end.

    runs: (k, episode, env, task, rng) tuples, env the level's `ProtocolEnv`; make_agent(episode) ->
    a fresh agent for one episode (learned agents of one policy when batch > 1).
    traces: {k: list} to fill with the per-inference trace of episode k (`protocol.run_episode`).
    steps: the protocol generator, `protocol.episode_steps` or `sequences.sequence_steps` (whose runs are
    sequences, each answered by a list of records).
    """
    traces = traces or {}
    if batch <= 1:
        for k, ep, env, task, rng in runs:
            try:
                agent = make_agent(ep)
                yield k, drive(steps(env, agent, ep, task, protocol, rng, traces.get(k)), agent)
            except EpisodeError as e:
                yield k, {"reason": str(e)}
        return
    pending = iter(runs)
    active: list = []                          # [k, agent, steps generator, request]

    def start():
        """Start the next episode that can start; returns its slot, or None when none is left."""
        for k, ep, env, task, rng in pending:
            agent = make_agent(ep)
            gen = steps(env.fork(), agent, ep, task, protocol, rng, traces.get(k))
            try:
                return [k, agent, gen, next(gen)]
            except EpisodeError as e:
                finished.append((k, {"reason": str(e)}))
        return None

    finished: list = []
    while len(active) < batch and (slot := start()) is not None:
        active.append(slot)
    yield from finished
    while active:
        finished = []
        answers = act_batch([s[1] for s in active], [s[3] for s in active])
        still = []
        for slot, answer in zip(active, answers):
            try:
                slot[3] = slot[2].send(answer)
                still.append(slot)
            except StopIteration as end:
                finished.append((slot[0], end.value))
                new = start()
                if new is not None:
                    still.append(new)
        active = still
        yield from finished

