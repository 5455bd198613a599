"""Episodes with a sequence of goals (GOAT-Bench's setting): drawing, memory across goals, records, the runner."""
import json
import shutil

import numpy as np
import pytest

from floverse_lite.data.episodes import EpisodeConfig
from floverse_lite.errors import PlanningError
from floverse_lite.evaluation.agent import Task
from floverse_lite.evaluation.episodes import SceneSetup, build_level_maps
from floverse_lite.evaluation.explorer import ExplorerAgent
from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.evaluation.runner import EvalConfig, evaluate, run_episodes
from floverse_lite.evaluation.sequences import draw_sequence, prepare_sequences, sequence_summary
from floverse_lite.evaluation.tables import KIT_ROW_LABELS, sequence_paired, sequence_table
from floverse_lite.geometry.astar import plan_path
from floverse_lite.geometry.sceneio import load_scene
from floverse_lite.samples import sample_scene_dir

GOALS = ("point", "object", "image")


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    root = tmp_path_factory.mktemp("sequence_scenes")
    shutil.copytree(sample_scene_dir("apartment_0000"), root / "apartment_0000")
    return root


@pytest.fixture(scope="module")
def setup(scenes):
    scene = load_scene(scenes / "apartment_0000")
    cfg = EvalConfig(goal_types=GOALS, resolution=48, sequence=4)
    with SceneSetup(scene, build_level_maps(scene), cfg) as s:
        yield s


def test_a_sequence_cycles_the_goal_types_and_each_goal_is_reachable_from_the_last_and_far_from_it(setup):
    for k in range(3):
        seq, reason = draw_sequence(setup, k, 4)
        assert seq is not None, reason
        assert seq.goal_types == [GOALS[(k + i) % 3] for i in range(4)]
        assert [g.episode_id for g in seq.goals] == [f"apartment_0000_{k:04d}_g{i}_{t}"
                                                     for i, t in enumerate(seq.goal_types)]
        maps = seq.maps
        for prev, goal in zip(seq.goals, seq.goals[1:]):
            # reachable from where the expert ends the last goal, along the plan's free cells
            assert plan_path(maps.plan_free, prev.goal, goal.goal, maps.plan_frame).found
            # every success position of the next goal at least min_geodesic from every one of the last
            gaps = [plan_path(maps.plan_free, a, b, maps.plan_frame).length
                    for a in prev.success_xy[:3] for b in goal.success_xy[:3]]
            assert min(gaps) >= maps.config.min_geodesic - 0.1
        again, _ = draw_sequence(setup, k, 4)                             # a pure function of (seed, scene, k)
        assert [g.goal.tolist() for g in again.goals] == [g.goal.tolist() for g in seq.goals]


def test_a_sequence_that_cannot_be_drawn_is_not_made_with_its_reason(scenes):
    scene = load_scene(scenes / "apartment_0000")
    maps = build_level_maps(scene, config=EpisodeConfig(min_geodesic=40.0))      # no two goals 40 m apart
    with SceneSetup(scene, maps, EvalConfig(goal_types=GOALS, resolution=32, sequence=3)) as s:
        runs, not_made = prepare_sequences(s, [0, 1], 3)
    assert runs == [] and [r["episode_id"] for r in not_made] == ["apartment_0000_0000_seq", "apartment_0000_0001_seq"]
    assert all("40.0 m" in r["reason"] and r["reason"].startswith("goal 1 of 3") for r in not_made)


def test_explorer_memory_persists_across_goals_and_reset_forgets_it(setup):
    seq, _ = draw_sequence(setup, 1, 3)
    task = Task("object", setup.plan(seq.level), None, seq.goals[0].category, None)
    env = setup.env(seq.level)
    obs, _ = env.reset(options={"episode": seq.goals[0]})
    a = ExplorerAgent(camera=setup.camera, maps=seq.maps)
    a.reset(task)
    depth, pose = obs["depth"][..., 0], env.pose.copy()
    a.act({"rgb": obs["rgb"], "depth": depth, "pose": pose, "seg": env.segmentation()})
    seen, free = a.obstacles.seen.copy(), a.free.seen.copy()
    assert free.any() and a.objects                                        # it saw floor and objects
    a.next_goal(Task("point", task.floor_plan, seq.goals[1].goal, None, None))
    assert (a.obstacles.seen == seen).all() and (a.free.seen == free).all() and a.objects
    assert a.goal is not None and a.rounds == 2 and not a.done_rooms       # a new search, the old map
    a.reset(task)
    assert not a.free.seen.any() and not a.objects


def test_a_sequence_gives_one_record_per_goal_each_starting_where_the_last_ended(scenes):
    cfg = EvalConfig(goal_types=GOALS, resolution=48, sequence=3, protocol=ProtocolConfig(max_steps=120))
    records = run_episodes("explorer", scenes / "apartment_0000", [0], cfg)
    assert [r["goal_index"] for r in records] == [0, 1, 2]
    assert {r["sequence_id"] for r in records} == {"apartment_0000_0000_seq"} and {r["goals"] for r in records} == {3}
    assert [r.get("memory_kept") for r in records] == [None, True, True]
    for prev, r in zip(records, records[1:]):
        assert r["start_moved"] < 0.05
        assert np.linalg.norm(np.subtract(r["start"][:2], prev["positions"][-1])) <= r["start_moved"] + 1e-3
        assert r["steps"] <= 120 and r["failure"] in ("", "steps", "collisions", "search_exhausted")
    s = sequence_summary(records)
    assert s["goals"]["all"]["n"] == 3 and s["sequences"]["n"] == 1
    assert s["sequences"]["goals_reached"] == pytest.approx(np.mean([r["success"] for r in records]))
    assert s["sequences"]["all_reached"] == float(all(r["success"] for r in records))


def test_evaluate_runs_sequences_resumes_them_and_labels_the_run(scenes, tmp_path):
    cfg = EvalConfig(goal_types=GOALS, episodes_per_scene=2, resolution=32, sequence=2,
                     protocol=ProtocolConfig(max_steps=40))
    s = evaluate("astar-plan-depth-trust", scenes, tmp_path / "seq", cfg, progress=False)
    assert s["episodes"] == 4 and s["sequences"]["sequences"]["n"] == 2
    assert set(s["by_goal_type"]) == {"point", "object", "image"}                # 0: point, object; 1: object, image
    run = json.loads((tmp_path / "seq" / "run.json").read_text())
    assert run["config"]["sequence"] == 2
    again = evaluate("astar-plan-depth-trust", scenes, tmp_path / "seq", cfg, progress=False)
    assert again["episodes"] == 4 and len((tmp_path / "seq" / "episodes.jsonl").read_text().splitlines()) == 4
    single = EvalConfig(goal_types=GOALS, episodes_per_scene=1, resolution=32)
    assert "sequence" not in single.to_json()                           # single-goal manifests keep their fields
    with pytest.raises(ValueError, match="at least 2 goals"):
        EvalConfig(sequence=1)
    # the paper's Table 6 layout over a folder of sequence runs: the kit's row, then GOAT-Bench's rows
    (tmp_path / "seq").rename(tmp_path / "astar-plan-depth-trust")
    table = sequence_table(tmp_path)
    kit = [line for line in table.splitlines() if line.startswith(f"| {KIT_ROW_LABELS['astar-plan-depth-trust']}")]
    by = s["by_goal_type"]
    assert len(kit) == 1 and f"{100 * by['image']['sr']:.1f} [" in kit[0].split("|")[2]
    assert kit[0].rstrip().endswith(f"{100 * s['sequences']['sequences']['all_reached']:.1f} % of 2 (2 goals) |")
    assert "| *Modular GOAT, reported (GOAT-Bench val seen)* | *27.9 / 19.5* | *29.4 / 17.0* |" in table
    assert sequence_table(tmp_path / "nothing") == "" and sequence_paired(tmp_path) == ""   # no ThreeDiff run


def test_the_goal_of_a_later_leg_is_measured_from_where_the_agent_stands(setup):
    from floverse_lite.evaluation.sequences import _start_here

    seq, _ = draw_sequence(setup, 0, 2)
    env = setup.env(seq.level)
    env.reset(options={"episode": seq.goals[0]})
    ep, moved, failure = _start_here(env, seq, 1)
    assert failure == "" and moved == 0.0 and np.allclose(ep.start, env.pose)
    try:
        direct = plan_path(seq.maps.plan_free, env.pose[:2], ep.goal, seq.maps.plan_frame).length
    except PlanningError:
        pytest.skip("the start is not on the planning grid")
    assert ep.geodesic_distance == pytest.approx(direct, abs=0.15)


def test_the_learned_agent_keeps_its_history_walked_path_and_seen_obstacles_for_the_next_goal(setup):
    from floverse_lite.evaluation.learned import LearnedAgent
    from floverse_lite.models.policy import PlannerPolicy
    from floverse_lite.samples import THREEDIFF_CHECKPOINT

    seq, _ = draw_sequence(setup, 0, 2)
    env = setup.env(seq.level)
    obs, _ = env.reset(options={"episode": seq.goals[0]})
    a = LearnedAgent(PlannerPolicy.load(THREEDIFF_CHECKPOINT), ProtocolConfig(n_samples=2, aggregation="seen"),
                     camera=setup.camera)
    a.seed(0)
    a.reset(Task("point", setup.plan(seq.level), seq.goals[0].goal, None, None))
    for _ in range(2):
        a.act({"rgb": obs["rgb"], "depth": obs["depth"][..., 0], "pose": env.pose.copy()})
    frames, walked, seen = len(a.state.frames), list(a.state.walked), a.seen.seen.copy()
    assert frames >= 1 and len(walked) >= 1 and seen.any()
    nxt = seq.goals[1]
    a.next_goal(Task("point", setup.plan(seq.level), nxt.goal, None, None))
    assert len(a.state.frames) == frames and list(a.state.walked) == walked and (a.seen.seen == seen).all()
    assert np.allclose(a.state.goal_xy, nxt.goal)                       # the new goal, the old memory
    a.reset(Task("point", setup.plan(seq.level), nxt.goal, None, None))
    assert len(a.state.frames) == 0 and not a.seen.seen.any()


def test_learned_sequences_in_lockstep_are_the_sequences_one_at_a_time(scenes):
    from floverse_lite.evaluation.learned import learned_factory
    from floverse_lite.samples import THREEDIFF_CHECKPOINT

    cfg = EvalConfig(goal_types=GOALS, resolution=32, sequence=2,
                     protocol=ProtocolConfig(n_samples=2, max_steps=30, aggregation="seen"))
    agent = learned_factory(THREEDIFF_CHECKPOINT)
    one, three = (run_episodes(agent, scenes / "apartment_0000", [0, 1, 2], cfg, batch=b) for b in (1, 3))
    strip = lambda rs: [{k: v for k, v in r.items() if k != "seconds"} for r in rs]  # noqa: E731 - wall time
    assert len(one) == 6 and strip(one) == strip(three)
    assert [r.get("memory_kept") for r in one] == [None, True] * 3
