"""Lock-step evaluation (issue 19 item 3) and unusable starts (item 5): the protocol written once as a
generator, classical records as before, learned records with batch B equal to batch 1."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from floverse_lite.evaluation import episodes, runner
from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.evaluation.runner import EvalConfig, evaluate, read_records
from floverse_lite.samples import SAMPLES_DIR

REFERENCE = Path(__file__).parent / "data" / "classical_records_apartment_0000.json"


@pytest.fixture()
def scenes(tmp_path):
    root = tmp_path / "scenes"
    root.mkdir()
    shutil.copytree(SAMPLES_DIR / "scenes" / "apartment_0000", root / "apartment_0000")
    return root


def _records(out):
    recs = read_records(Path(out) / "episodes.jsonl")
    for r in recs:
        r.pop("seconds")
    return recs


def test_classical_agents_give_the_records_of_the_code_before_the_generator_protocol(scenes, tmp_path):
    """tests/data/classical_records_apartment_0000.json was written by the evaluator before the protocol
    became a generator (`run_episode` calling `agent.act` itself), with the same command; spl and
    spl_reference were rewritten with the region SPL. (astar-plan is not among them: it now follows a
    per-episode goal field, `geometry.astar.GoalField`, whose paths cost what A*'s do but may break ties
    otherwise; `test_goal_field.py`.) The file comes from one machine; classical agents compute in float64
    and records round to 0.1 mm, so another CPU's last-bit differences would have to fall on a rounding boundary
    or a decision (a collision, a grid cell) to show."""
    ref = json.loads(REFERENCE.read_text())
    for agent in ("astar-plan-depth", "straight"):
        # the reference was written at the paper's sampling, whose records carry no sampling labels
        cfg = EvalConfig(episodes_per_scene=2, resolution=32, protocol=ProtocolConfig(max_steps=120).paper_sampling())
        evaluate(agent, scenes, tmp_path / agent, cfg, progress=False, batch=4)     # batch: learned agents only
        assert _records(tmp_path / agent) == ref[agent]
        assert "batch" not in json.loads((tmp_path / agent / "run.json").read_text())


@pytest.mark.parametrize("how", ["mean", "seen"])
def test_learned_records_with_batch_b_equal_one_episode_at_a_time(scenes, tmp_path, how, batch_invariant,
                                                                   refined_threediff):
    """Each episode's records do not depend on its batch mates; "seen" keeps one obstacle grid per episode.

    Bit for bit on one machine only, one whose U-Net kernels round an episode's 30 rows alone as among its mates'
    (`batch_invariant`; the machine that made the kit's records does). Elsewhere a difference of ~1e-7 m may
    send a closed-loop episode another way (an obstacle met a step later), so only the episodes, their number
    and the run's settings are compared there."""
    from floverse_lite.evaluation.learned import learned_factory

    factory = learned_factory(refined_threediff)                   # the bundled ThreeDiff with the refiner inside
    cfg = EvalConfig(episodes_per_scene=3, resolution=32, protocol=ProtocolConfig(max_steps=40, aggregation=how))
    evaluate(factory, scenes, tmp_path / "b1", cfg, progress=False, batch=1)
    evaluate(factory, scenes, tmp_path / "b2", cfg, progress=False, batch=2)     # a slot is refilled
    one, two = _records(tmp_path / "b1"), _records(tmp_path / "b2")
    assert len(one) == len(two) == 3
    drawn = lambda recs: sorted((r["episode_id"], r["start"], r["goal"]) for r in recs)  # noqa: E731
    assert drawn(one) == drawn(two)
    assert len({json.dumps(r["positions"]) for r in one}) == 3
    assert json.loads((tmp_path / "b2" / "run.json").read_text())["batch"] == 2
    assert json.loads((tmp_path / "b1" / "run.json").read_text())["batch"] == 1
    if not batch_invariant(cfg.protocol.n_samples):
        pytest.skip(f"this CPU's U-Net kernels round an episode's {cfg.protocol.n_samples} rows in a batch otherwise "
                    "than alone: records with batch B equal one episode at a time on such a CPU only by chance")
    assert one == two


def _wall_start(scenes):
    """(x, y) in apartment_0000 inside the mapped area where the agent touches scene geometry."""
    from floverse_lite.data.episodes import EpisodeConfig, LevelMaps
    from floverse_lite.evaluation.protocol import ProtocolEnv
    from floverse_lite.geometry.sceneio import load_scene

    scene = load_scene(scenes / "apartment_0000")
    m = LevelMaps.build(scene, 0, EpisodeConfig(), seed=0)
    env = ProtocolEnv(scene, 0, ProtocolConfig(), floor_plan=m.floor_plan, navmap=m.navmap)
    try:
        x0, x1, y0, y1 = env.bounds
        for x in np.linspace(x0 + 0.5, x1 - 0.5, 40):
            for y in np.linspace(y0 + 0.5, y1 - 0.5, 40):
                if env.sim.collides(x, y):
                    return float(x), float(y)
    finally:
        env.close()
    raise AssertionError("no wall found")


def _first_draw_against_the_wall(monkeypatch, wall):
    """Episode 0's first draw starts at `wall` (every other draw as drawn): the simulator refuses it."""
    draw = episodes.draw_episodes

    def against_the_wall(level_maps, scene_name, indices, cfg):
        out = draw(level_maps, scene_name, indices, cfg)
        k, ep, reason = out[0]
        if k == 0:
            out[0] = (k, type(ep)(**{**ep.__dict__, "start": np.array([wall[0], wall[1], 0.0])}), reason)
        return out

    monkeypatch.setattr(episodes, "draw_episodes", against_the_wall)


@pytest.mark.parametrize("redraws", [episodes.MAX_REDRAWS, 0])
def test_a_start_against_a_wall_is_drawn_again_or_recorded_as_not_made(scenes, tmp_path, monkeypatch, redraws):
    wall = _wall_start(scenes)
    _first_draw_against_the_wall(monkeypatch, wall)
    monkeypatch.setattr(episodes, "MAX_REDRAWS", redraws)
    cfg = EvalConfig(episodes_per_scene=2, resolution=32, protocol=ProtocolConfig(max_steps=20))
    summary = evaluate("straight", scenes, tmp_path / "out", cfg, progress=False)
    recs = read_records(tmp_path / "out" / "episodes.jsonl")
    not_made = read_records(tmp_path / "out" / "not_made.jsonl")
    ids = {r["episode_id"] for r in recs}
    assert "apartment_0000_0001_point" in ids                    # the other episode ran
    if redraws:
        assert len(recs) == 2 and not not_made and summary["episodes"] == 2
        first = next(r for r in recs if r["episode_id"] == "apartment_0000_0000_point")
        assert np.hypot(first["start"][0] - wall[0], first["start"][1] - wall[1]) > 0.05    # a new start
    else:
        assert len(recs) == 1 and summary["not_made"] == 1
        assert not_made[0]["episode_id"] == "apartment_0000_0000_point"
        assert "touches scene geometry" in not_made[0]["reason"]


@pytest.mark.parametrize("agent", ["straight", "learned"])
def test_a_redrawn_episode_replays_to_the_record_evaluate_wrote(scenes, tmp_path, monkeypatch, agent,
                                                                refined_threediff):
    """evaluate and replay_episode set episodes up alike (`episodes.prepare_episodes`): the episode drawn again
    after the simulator refused its first draw replays to its record (all but the wall time `seconds`)."""
    from floverse_lite.evaluation.learned import learned_factory

    wall = _wall_start(scenes)
    _first_draw_against_the_wall(monkeypatch, wall)
    if agent == "learned":
        agent = learned_factory(refined_threediff)
    cfg = EvalConfig(episodes_per_scene=2, resolution=32, protocol=ProtocolConfig(max_steps=30))
    evaluate(agent, scenes, tmp_path / "out", cfg, progress=False)
    recs = {r["episode_id"]: r for r in read_records(tmp_path / "out" / "episodes.jsonl")}
    written = recs["apartment_0000_0000_point"]
    assert np.hypot(written["start"][0] - wall[0], written["start"][1] - wall[1]) > 0.05    # it was redrawn
    again, trace, plan = runner.replay_episode(agent, scenes, "apartment_0000_0000_point", cfg)
    written.pop("seconds"), again.pop("seconds")
    assert json.loads(json.dumps(again)) == written and len(trace) == again["inferences"]


class _UserAgent:
    """An agent written by a user: reset and act only (no batch method of its own)."""

    name = "user"

    def __init__(self, inner):
        self.inner = inner

    def reset(self, task):
        self.inner.reset(task)

    def act(self, obs):
        return self.inner.act(obs)


def test_classical_and_user_agents_run_in_lock_step_with_their_one_at_a_time_records(scenes, tmp_path):
    """A baseline name and a factory are called alike (maps, camera, config); a factory's agents run in lock-step
    through the public batch method (`agent.act_batch`: a class's own, or `act` one by one)."""
    from floverse_lite.evaluation.agent import Task, act_batch
    from floverse_lite.evaluation.baselines import StraightAgent, make_baseline

    cfg = EvalConfig(episodes_per_scene=3, resolution=32, protocol=ProtocolConfig(max_steps=40))
    evaluate("straight", scenes, tmp_path / "name", cfg, progress=False)
    factory = lambda maps, camera, config: make_baseline("straight", maps, camera, config)  # noqa: E731
    user = lambda maps, camera, config: _UserAgent(factory(maps, camera, config))           # noqa: E731
    evaluate(factory, scenes, tmp_path / "factory", cfg, progress=False, batch=2)
    evaluate(user, scenes, tmp_path / "user", cfg, progress=False, batch=3)
    strip = lambda recs: [{k: v for k, v in r.items() if k != "agent"} for r in recs]      # noqa: E731
    one = strip(_records(tmp_path / "name"))
    assert len(one) == 3 and strip(_records(tmp_path / "factory")) == one == strip(_records(tmp_path / "user"))
    with pytest.raises(TypeError, match="one level's LevelMaps"):
        make_baseline("astar-oracle", {0: None})
    agents = [StraightAgent(), _UserAgent(StraightAgent())]
    from floverse_lite.geometry.floorplan import FloorPlan

    plan = FloorPlan.load(SAMPLES_DIR / "dataset" / "scenes" / "apartment_0000" / "floorplan_0.png")
    task = Task("point", plan, np.array([2.0, 0.0]))
    for a in agents:
        a.reset(task)
    obs = [{"pose": np.zeros(3)}, {"pose": np.array([1.0, 0.0, 0.0])}]
    for got, a, o in zip(act_batch(agents, obs), agents, obs):
        np.testing.assert_array_equal(got, a.act(o))


def test_draw_episodes_takes_every_level_s_maps(scenes):
    from floverse_lite.geometry.sceneio import load_scene

    level_maps = episodes.build_level_maps(load_scene(scenes / "apartment_0000"))
    with pytest.raises(TypeError, match=r"\{level: LevelMaps\}.*\{0: maps\}"):
        episodes.draw_episodes(level_maps[0], "apartment_0000", [0], EvalConfig())
    [(k, ep, reason)] = episodes.draw_episodes(level_maps, "apartment_0000", [0], EvalConfig())
    assert k == 0 and ep.episode_id == "apartment_0000_0000_point" and reason == ""


def test_lockstep_jobs_join_scene_chunks_to_keep_the_batch_full():
    parts = [(f"s{i}", list(range(5))) for i in range(8)]                 # 8 scenes x 5 episodes
    assert runner._group_parts(parts, 1, 2) == [[p] for p in parts]       # one chunk per job
    jobs = runner._group_parts(parts, 4, 2)                              # up to 16 episodes, >= 2 jobs
    assert [sum(len(ix) for _, ix in j) for j in jobs] == [15, 15, 10]
    assert [p for j in jobs for p in j] == parts
    assert len(runner._group_parts(parts, 16, 2)) == 2                  # no fewer jobs than workers
