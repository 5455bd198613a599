"""The §6.1 protocol on hand-made scenes with known answers; SR/SPL, intervals, aggregation, depth obstacles."""
import math

import numpy as np
import pytest
import trimesh

from floverse_lite.evaluation.agent import Task
from floverse_lite.evaluation.aggregation import aggregate
from floverse_lite.evaluation.baselines import AStarAgent, StraightAgent, plan_blocked
from floverse_lite.evaluation.metrics import (
    difficulty_bin,
    spl,
    spl_reference,
    summarize,
    wilson_interval,
)
from floverse_lite.evaluation.occupancy import depth_obstacles
from floverse_lite.evaluation.perturb import transform_plan
from floverse_lite.evaluation.protocol import ProtocolConfig, ProtocolEnv, run_episode
from floverse_lite.geometry.astar import resample_path
from floverse_lite.geometry.floorplan import floor_plan
from floverse_lite.geometry.frames import to_agent_frame
from floverse_lite.geometry.grid import GridFrame
from floverse_lite.geometry.navmap import NavMapConfig, navigable_map
from floverse_lite.geometry.sceneio import Part, Scene
from floverse_lite.sim.episode import Episode
from floverse_lite.sim.simulator import SimConfig, Simulator

CAM = SimConfig(width=32, height=32, segmentation=False)
GREY = (200, 200, 200, 255)


def box(name, lo, hi, kind="wall") -> Part:
    m = trimesh.creation.box(bounds=[lo, hi])
    return Part(name, kind, np.asarray(m.vertices, float), np.asarray(m.faces, np.int64), np.array(GREY, np.uint8))


def room(*inner_walls, size=(10.0, 4.0)) -> Scene:
    """A closed room [0, sx] x [0, sy] with 0.2 m walls 2.5 m high, plus `inner_walls` ((lo, hi) boxes)."""
    sx, sy = size
    parts = [box("floor", (-0.5, -0.5, -0.1), (sx + 0.5, sy + 0.5, 0.0), kind="floor"),
             box("south", (-0.2, -0.2, 0), (sx + 0.2, 0.0, 2.5)), box("north", (-0.2, sy, 0), (sx + 0.2, sy + 0.2, 2.5)),
             box("west", (-0.2, 0, 0), (0.0, sy, 2.5)), box("east", (sx, 0, 0), (sx + 0.2, sy, 2.5))]
    parts += [box(f"inner{i}", lo, hi) for i, (lo, hi) in enumerate(inner_walls)]
    return Scene("handmade", parts, levels=[0.0])


def make_env(scene, config):
    plan = floor_plan(scene)
    nav = navigable_map(scene, 0, NavMapConfig(resolution=0.01))
    return ProtocolEnv(scene, 0, config, sim_config=CAM, floor_plan=plan, navmap=nav), plan


def point_episode(start, goal, geodesic, **kw) -> Episode:
    return Episode("hand", "handmade", 0, "point", start, goal, np.asarray(goal, float)[None], geodesic, **kw)


class StayAgent:
    name = "stay"

    def reset(self, task):
        pass

    def act(self, obs):
        return np.zeros((16, 2))


def run(scene, agent, ep, config=ProtocolConfig(), trace=None, goal_xy=None):
    env, plan = make_env(scene, config)
    try:
        goal = ep.goal if goal_xy is None else goal_xy
        task = Task(ep.goal_type, plan, goal, ep.category or None)
        return run_episode(env, agent, ep, task, config, np.random.default_rng(0), trace=trace)
    finally:
        env.close()


# ----------------------------------------------------------------------------- hand-made cases


class PolylineAgent:
    """Walks a world polyline through `corners` in 10 cm waypoints (the next 16 from where it is)."""

    name = "polyline"

    def __init__(self, corners):
        self.way = resample_path(np.asarray(corners, float), 0.10)            # (N, 2) world

    def reset(self, task):
        self.i = 0

    def act(self, obs):
        ahead = self.way[self.i + 1:self.i + 17]
        ahead = np.vstack([ahead, np.repeat(self.way[-1:], 16 - len(ahead), axis=0)])
        self.i += 10
        return to_agent_frame(ahead, obs["pose"])


def test_straight_line_succeeds_in_41_steps_and_spl_measures_to_the_success_region():
    ep = point_episode([1.0, 2.0, 0.0], [6.05, 2.0], 5.05)
    r = run(room(), StraightAgent(), ep)
    # 10 cm waypoints: after 41 of them the agent is at x = 5.1, 0.95 m from the goal (after 40: 1.05 m)
    assert r["success"] and r["failure"] == "" and r["collisions"] == 0
    assert r["steps"] == 41 and r["inferences"] == 5
    assert r["path_length"] == pytest.approx(4.1, abs=1e-6)
    assert r["positions"][-1] == pytest.approx([5.1, 2.0], abs=1e-3)
    # l is the shortest path to the region within d = 1 m of the goal: 5.05 - 1 = 4.05 m, not the geodesic 5.05
    assert r["spl_reference"] == pytest.approx(4.05, abs=1e-6) and r["geodesic"] == pytest.approx(5.05)
    assert r["spl"] == pytest.approx(4.05 / 4.1) and r["spl"] >= 0.98    # the shortest path scores ~1
    assert spl(True, r["geodesic"], r["path_length"]) == 1.0             # the old l: 1.0, p < l


def test_a_detour_of_known_length_scores_its_ratio_where_the_old_spl_gave_one():
    ep = point_episode([1.0, 2.0, 0.0], [6.05, 2.0], 5.05)
    corners = [[1.0, 2.0], [3.5, 3.0], [6.05, 2.0]]                     # up 1 m on the way: a detour
    r = run(room(), PolylineAgent(corners), ep)
    # its known length: the 10 cm waypoints walked until the first within 1 m of the goal
    way = resample_path(np.asarray(corners, float), 0.10)
    first = int(np.argmax(np.linalg.norm(way - ep.goal, axis=1) <= 1.0))
    known = float(np.linalg.norm(np.diff(way[:first + 1], axis=0), axis=1).sum())
    assert r["success"] and r["collisions"] == 0 and r["path_length"] == pytest.approx(known, abs=1e-4)
    assert 4.3 < known < 4.6                                             # ~ 2.69 m + 1.74 m to the region
    assert r["spl"] == pytest.approx(4.05 / known, abs=1e-4) and r["spl"] < 0.95
    assert known < r["geodesic"] and spl(True, r["geodesic"], known) == 1.0   # the old l: 1.0 here too


def test_spl_reference_on_a_grid_goes_round_a_wall_and_is_inf_when_cut_off():
    # 5 cm grid 4 m x 2 m; a wall at x 2.0-2.1 from y 0 up to 1.5 (a gap above)
    frame = GridFrame(origin=(0.0, 2.0), resolution=0.05, shape=(40, 80))
    free = np.ones(frame.shape, bool)
    free[10:, 40:42] = False                                              # rows 10.. are y < 1.5
    start, goal = frame.index_to_world(np.array([35, 10])), frame.index_to_world(np.array([35, 70]))
    straight = float(np.linalg.norm(goal - start))                        # 3.0 m
    l_point = spl_reference(free, frame, start, goal[None], 1e-6)         # the geodesic to the goal point itself
    l_region = spl_reference(free, frame, start, goal[None], 1.0)
    assert l_point > straight + 0.8                                       # round the wall
    assert l_point - 1.2 < l_region < l_point - 0.5                       # the region starts ~1 m before the goal
    both = spl_reference(free, frame, start, np.stack([goal, frame.index_to_world(np.array([35, 20]))]), 1.0)
    assert both == pytest.approx(0.0)                                     # the start is in the second region
    free[:, 40:42] = False                                                # the wall closes: nothing reachable
    assert spl_reference(free, frame, start, goal[None], 1.0) == math.inf


def test_detour_straight_fails_by_collisions_and_astar_on_the_plan_goes_round():
    # a wall across the room at x = 4.9..5.1 with a 1.2 m gap at the north end (y 2.8..4)
    scene = room(((4.9, 0.0, 0.0), (5.1, 2.8, 2.5)))
    ep = point_episode([2.0, 1.0, 0.0], [8.0, 1.0], 8.6)
    s = run(scene, StraightAgent(), ep)
    assert not s["success"] and s["failure"] == "collisions" and s["collisions"] == 16
    assert s["spl"] == 0.0 and s["recoveries"] == 15        # the 16th ends the episode, no recovery after it
    assert max(p[0] for p in s["positions"]) < 4.9 - 0.18 + 1e-3   # never through the wall
    a = run(scene, AStarAgent("plan", camera=CAM), ep)
    assert a["success"] and a["collisions"] == 0
    assert max(p[1] for p in a["positions"]) > 2.8           # went through the gap
    # A* on the plan walks about the shortest way round: SPL near 1, against l to the success region
    assert a["spl"] == pytest.approx(a["spl_reference"] / a["path_length"], abs=1e-4) and 0.9 < a["spl"] < 1.0
    assert a["path_length"] > np.hypot(6.0, 0.0) - 1.0       # longer than the straight line


def test_collision_failure_and_the_safety_mechanism_returns_and_faces_the_goal():
    scene = room(((4.9, 0.0, 0.0), (5.1, 4.0, 2.5)))           # a full wall: the goal cannot be reached
    ep = point_episode([2.0, 2.0, math.pi / 2], [8.0, 2.0], 6.0)
    trace = []
    r = run(scene, StraightAgent(), ep, trace=trace)
    assert r["failure"] == "collisions" and r["collisions"] == 16 and not r["success"]
    # after each collision the next inference starts from a free pose facing the goal (+x): yaw 0
    assert len(trace) == 2 + 16 and all(abs(t["pose"][2]) < 1e-9 for t in trace[1:])   # 2 m free, then 16 hits
    assert all(t["pose"][0] < 4.9 - 0.18 for t in trace)
    off = run(scene, StraightAgent(), ep, ProtocolConfig(safety=False))
    assert off["failure"] == "collisions" and off["recoveries"] == 0      # it stays where it stopped


def test_failure_by_steps_counts_waypoints_not_inferences():
    cfg = ProtocolConfig(max_steps=60)
    r = run(room(), StayAgent(), point_episode([1.0, 2.0, 0.0], [8.0, 2.0], 7.0), cfg)
    assert r["failure"] == "steps" and r["steps"] == 60 and r["inferences"] == 6 and r["path_length"] == 0.0
    assert ProtocolConfig().max_steps == 500 and ProtocolConfig().max_collisions == 15
    assert ProtocolConfig().execute == 10 and ProtocolConfig().predict == 16 and ProtocolConfig().n_samples == 16
    assert ProtocolConfig().paper_sampling().n_samples == 30 and ProtocolConfig().paper_sampling().sampler == "ddpm"


def test_reference_graph_measures_a_straight_line_within_1_3_percent_and_never_cuts_a_corner():
    from floverse_lite.data.episodes import geodesic_field, grid_graph
    from floverse_lite.evaluation.metrics import MOVES32, reference_graph

    assert len(MOVES32) == 32
    free = np.ones((120, 120), bool)
    fine, coarse = reference_graph(free), grid_graph(free)
    worst8 = worst32 = 0.0
    for deg in np.arange(0.0, 46.0, 1.0):                  # straight lines from one corner, 0-45 degrees off an axis
        end = (119 - int(round(100 * math.sin(math.radians(deg)))), int(round(100 * math.cos(math.radians(deg)))))
        euclid = math.hypot(119 - end[0], end[1])
        d32 = geodesic_field(fine, free.shape, [(119, 0)], 1.0)[end]
        d8 = geodesic_field(coarse, free.shape, [(119, 0)], 1.0)[end]
        assert euclid - 1e-9 <= d32 <= d8 + 1e-9
        worst8, worst32 = max(worst8, d8 / euclid - 1), max(worst32, d32 / euclid - 1)
    assert 0.07 < worst8 < 0.083 and worst32 < 0.014          # the 8 moves: up to 8.2%; the 32: 1.3%
    # a wall one cell thick with a one-cell gap: no move jumps it or squeezes past its end diagonally
    free = np.ones((9, 9), bool)
    free[:8, 4] = False                                       # the gap is at row 8
    d = geodesic_field(reference_graph(free), free.shape, [(0, 0)], 1.0)
    assert d[0, 8] >= 2 * math.hypot(8, 4) - 1e-9 and np.isinf(d[free == False]).all()  # noqa: E712


def test_objectnav_any_instance_and_spl_against_the_nearest_success_region():
    # two instances of the category: A 3 m west of the start, B 4.5 m east
    start, a_xy, b_xy = [5.0, 2.0, 0.0], [2.0, 2.0], [9.5, 2.0]
    ep = Episode("obj", "handmade", 0, "object", start, a_xy, [a_xy, b_xy], 3.0, goal_view=[2.0, 2.0, 0.0],
                 category="chair", success_ids=[1, 2], success_geodesic=[3.0, 4.5])
    to_b = run(room(), StraightAgent(), ep, goal_xy=np.array(b_xy))
    assert to_b["success"] and to_b["positions"][-1][0] > 8.0    # succeeded at B, the farther instance
    # l: the shortest path into any instance's success region, A's (3 m - d), as where success is declared
    assert to_b["spl_reference"] == pytest.approx(2.0, abs=0.05)
    assert to_b["spl"] == pytest.approx(to_b["spl_reference"] / to_b["path_length"]) and to_b["spl"] < 0.7
    assert to_b["geodesic"] == pytest.approx(3.0)                # the nearest instance, for the record
    to_a = run(room(), StraightAgent(), ep, goal_xy=np.array(a_xy))
    assert to_a["success"] and to_a["spl_reference"] == to_b["spl_reference"] and to_a["spl"] > 0.97


@pytest.mark.parametrize("corners", [None, [[1.0, 2.0], [3.5, 3.0], [6.05, 2.0]]])
def test_the_env_gives_the_spl_and_l_the_evaluator_records(corners):
    # one SPL in the kit: the simulator's info["spl"] / env.spl() is the record's, on the shortest way and a detour
    ep = point_episode([1.0, 2.0, 0.0], [6.05, 2.0], 5.05)
    env, plan = make_env(room(), ProtocolConfig())
    try:
        agent = StraightAgent() if corners is None else PolylineAgent(corners)
        r = run_episode(env, agent, ep, Task("point", plan, ep.goal), ProtocolConfig(), np.random.default_rng(0))
        assert r["success"] and env.spl() == r["spl"] and round(env.spl_reference(), 4) == r["spl_reference"]
        assert env.spl_reference() == ep.spl_reference(*env._planning_grid()) < ep.geodesic_distance - 0.9
    finally:
        env.close()


def test_oracle_fallback_is_off_by_default_and_labelled_when_on():
    scene = room(((4.9, 0.0, 0.0), (5.1, 2.8, 2.5)))
    ep = point_episode([2.0, 1.0, 0.0], [8.0, 1.0], 8.6)
    assert ProtocolConfig().oracle_recovery is False
    r = run(scene, StraightAgent(), ep, ProtocolConfig(oracle_recovery=True))
    assert r["oracle_recovery"] is True and r["oracle_steps"] > 0
    assert r["success"]                                           # the true shortest path takes it round the wall


def test_pose_noise_is_seeded_and_moves_the_body_by_what_the_agent_believes():
    cfg = ProtocolConfig(pose_noise_xy=0.3, pose_noise_yaw=math.radians(10))
    ep = point_episode([1.0, 2.0, 0.0], [8.0, 2.0], 7.0)
    a, b = run(room(), StraightAgent(), ep, cfg), run(room(), StraightAgent(), ep, cfg)
    assert a["positions"] == b["positions"]
    clean = run(room(), StraightAgent(), ep)
    assert a["positions"] != clean["positions"]


# ----------------------------------------------------------------------------- metrics


def test_spl_and_intervals():
    assert spl(True, 5.0, 10.0) == 0.5 and spl(True, 5.0, 4.0) == 1.0 and spl(False, 5.0, 5.0) == 0.0
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and 0.0 < wilson_interval(0, 10)[1] < 0.35
    recs = [{"success": s, "spl": v, "collisions": c, "steps": 10, "failure": f} for s, v, c, f in
            [(True, 1.0, 0, ""), (True, 0.5, 2, ""), (False, 0.0, 16, "collisions"), (False, 0.0, 3, "steps")]]
    s = summarize(recs)
    assert s["n"] == 4 and s["sr"] == 0.5 and s["spl"] == 0.375 and s["collisions_mean"] == 5.25
    assert s["failures"] == {"collisions": 1, "steps": 1}
    assert s["sr_ci95"][0] < 0.5 < s["sr_ci95"][1]
    assert difficulty_bin(1.0) == difficulty_bin(1.05) != difficulty_bin(1.2) != difficulty_bin(2.0)


def test_paired_comparison_on_shared_episodes():
    from floverse_lite.evaluation.metrics import paired
    from floverse_lite.evaluation.tables import paired_table

    def recs(wins, ids):
        return [{"episode_id": f"e{i}", "success": i in wins, "goal_type": "point"} for i in ids]

    # b ran 12 episodes, a only the first 10; a solves 0-7, b solves 0-1 and 10-11 (not shared)
    a, b = recs(set(range(8)), range(10)), recs({0, 1, 10, 11}, range(12))
    t = paired(a, b)
    assert t["n"] == 10 and t["sr_a"] == 0.8 and t["sr_b"] == 0.2 and (t["only_a"], t["only_b"]) == (6, 0)
    assert t["p"] == pytest.approx(2 / 2 ** 6)                # all six discordant episodes go one way
    assert paired(a, a)["p"] == 1.0 and paired(a, recs(set(), range(20, 30)))["n"] == 0
    balanced = paired(recs({0, 1, 2}, range(6)), recs({3, 4, 5}, range(6)))
    assert balanced["p"] == 1.0 and balanced["only_a"] == balanced["only_b"] == 3
    md = paired_table([("A", a, "B", b)])
    assert "| A | B | 10 | 80.0 | 20.0 | 6 | 0 | p = 0.03 |" in md


def test_across_runs_tests_the_seeds_gains_and_pools_the_episodes():
    """across_runs: each seed's gain on its own shared episodes, a t-test over the seeds (k - 1 degrees of
    freedom), and the discordant episodes summed for the pooled McNemar test."""
    from floverse_lite.evaluation.metrics import across_runs

    def recs(wins, n=10):
        return [{"episode_id": f"e{i}", "success": i in wins} for i in range(n)]

    pairs = [(recs({0}), recs({0, 1, 2, 3})), (recs({0, 1}), recs({0, 1, 2, 3, 4})),
             (recs({5}), recs({5, 6}))]          # gains 0.3, 0.3, 0.1: a t of 0.233 / (0.1155 / sqrt 3)
    r = across_runs(pairs)
    assert r["k"] == 3 and r["gains"] == pytest.approx([0.3, 0.3, 0.1])
    assert r["mean"] == pytest.approx(0.7 / 3) and r["sd"] == pytest.approx(0.11547, abs=1e-5)
    assert r["p"] == pytest.approx(0.0722, abs=1e-3)          # t = 3.5, 2 degrees of freedom
    assert (r["only_a"], r["only_b"]) == (0, 7) and r["p_pooled"] == pytest.approx(2 / 2 ** 7)
    flipped = across_runs([(b, a) for a, b in pairs])
    assert flipped["mean"] == pytest.approx(-r["mean"]) and flipped["p"] == pytest.approx(r["p"])
    mixed = across_runs([pairs[0], (recs({0, 1, 2, 3}), recs({0}))])   # +0.3 and -0.3: no gain
    assert mixed["mean"] == pytest.approx(0.0) and mixed["p"] == pytest.approx(1.0)
    assert across_runs(pairs[:1])["p"] == 1.0 and across_runs(pairs[:2])["p"] == 0.0   # k 1; equal gains
    with pytest.raises(ValueError, match="at least one pair"):
        across_runs([])


def test_sweep_tables_read_each_point_and_pair_on_its_episodes(tmp_path):
    """sweep_tables: one row per point (unperturbed first, sweeps in SWEEPS order), gzipped bundled records
    read like plain ones, and the learned agent paired with the reference on each point's own episodes."""
    import gzip
    import json

    from floverse_lite.evaluation.sweeps import curves_from_folder
    from floverse_lite.evaluation.tables import sweep_tables

    def put(agent, sweep, value, wins, n=4, gz=False):
        d = tmp_path / agent / sweep / value
        d.mkdir(parents=True)
        text = "".join(json.dumps({"episode_id": f"e{i}", "success": i in wins, "goal_type": "point", "spl": 0.5,
                                   "collisions": 0, "steps": 10, "failure": None if i in wins else "collisions"})
                       + "\n" for i in range(n))
        if gz:
            (d / "episodes.jsonl.gz").write_bytes(gzip.compress(text.encode()))
        else:
            (d / "episodes.jsonl").write_text(text)

    put("astar-plan-depth", "zero", "0", {0, 1, 2, 3})
    put("astar-plan-depth", "plan_shift", "0.5", {0})
    put("astar-plan-depth", "pose_xy", "0.5", {0, 1}, gz=True)
    put("threediff", "zero", "0", {0, 1})
    put("threediff", "plan_shift", "0.5", {1, 2, 3})
    t = sweep_tables(tmp_path, {"astar-plan-depth": "A* + depth", "threediff": "ThreeDiff"})
    rows = [l for l in t["sweeps"].splitlines() if l.startswith("| ") and "perturbation" not in l]
    assert rows == ["| unperturbed | 100.0 (n=4) | 50.0 (n=4) |", "| pose noise 0.5 m | 50.0 (n=4) | - |",
                    "| plan shifted 0.5 m | 25.0 (n=4) | 75.0 (n=4) |"]
    assert "| ThreeDiff, plan shifted 0.5 m | A* + depth | 4 | 75.0 | 25.0 | 3 | 1 | p = 0.62 |" in t["sweeps_paired"]
    assert "ThreeDiff, pose noise" not in t["sweeps_paired"]          # ThreeDiff did not run that point
    assert "A* + depth, " not in t["sweeps_paired"]                   # the reference is not paired with itself
    curves = curves_from_folder(tmp_path)
    assert [(r["value"], r["n"]) for r in curves["plan_shift"]["threediff"]] == [(0.0, 4), (0.5, 4)]
    assert sweep_tables(tmp_path / "none", {}) == {}


# ----------------------------------------------------------------------------- aggregation


def obstacle_sdf(points):
    """A disc obstacle of radius 0.3 m centred 1 m ahead on the agent's x axis."""
    return np.linalg.norm(np.asarray(points) - [1.0, 0.0], axis=-1) - 0.3


def split_samples():
    """Ten samples passing the obstacle on the left (y = +0.6) and ten on the right (y = -0.6)."""
    x = np.linspace(0.1, 2.0, 16)
    bump = 0.6 * np.exp(-((x - 1.0) ** 2) / 0.1)
    left = np.stack([x, bump], -1)
    right = np.stack([x, -bump], -1)
    return np.stack([left] * 10 + [right] * 10)               # (20, 16, 2)


def test_the_mean_of_a_left_right_split_hits_the_obstacle_and_the_safest_does_not():
    s = split_samples()
    mean = aggregate(s, "mean")
    assert obstacle_sdf(mean).min() < 0                       # straight through the obstacle
    safest = aggregate(s, "safest", sdf=obstacle_sdf, execute=10)
    assert obstacle_sdf(safest).min() > 0
    one = aggregate(s, "sample", rng=np.random.default_rng(3))
    assert any(np.allclose(one, x) for x in s)
    with pytest.raises(ValueError, match="sdf"):
        aggregate(s, "safest")
    with pytest.raises(ValueError, match="unknown aggregation"):
        aggregate(s, "median")


def test_safest_prefers_the_sample_nearest_the_mean_when_all_are_clear():
    rng = np.random.default_rng(0)
    s = rng.normal(scale=0.05, size=(8, 16, 2)) + np.stack([np.linspace(0.1, 1.6, 16), np.zeros(16)], -1)
    far = lambda p: np.full(len(p), 5.0)                      # noqa: E731 - everything is clear
    got = aggregate(s, "safest", sdf=far)
    spread = np.linalg.norm(s - s.mean(0), axis=-1).mean(1)
    assert np.allclose(got, s[np.argmin(spread)])


def test_seen_keeps_the_mean_in_free_space_and_leaves_it_when_it_runs_into_a_seen_obstacle():
    s = split_samples()
    far = lambda p: np.full(len(p), 5.0)                      # noqa: E731 - nothing seen near
    np.testing.assert_array_equal(aggregate(s, "seen", sdf=far, execute=10), s.mean(0))
    post = lambda p: np.linalg.norm(np.asarray(p) - [1.0, 0.0], axis=-1) - 0.1   # noqa: E731 - a 0.1 m post
    assert post(s.mean(0)).min() < 0                          # the two modes' mean runs into it
    got = aggregate(s, "seen", sdf=post, radius=0.18)
    assert post(got).min() >= 0.23 and any(np.allclose(got, x) for x in s)   # a clear sample, radius + margin
    left_only = np.concatenate([s[:10], s[10:] * [1, 0]])     # ten pass on the left, ten run straight into it
    np.testing.assert_allclose(aggregate(left_only, "seen", sdf=post), s[:10].mean(0))   # the clear ones' mean
    straight = s * [1, 0]                                     # every sample into the post: the most clear one
    np.testing.assert_array_equal(aggregate(straight, "seen", sdf=lambda p: post(p) + p[:, 0] * 0.01),
                                  straight[0])
    with pytest.raises(ValueError, match="clearance"):
        aggregate(s, "seen")


def test_obstacle_grid_clearance_is_the_distance_to_the_nearest_seen_cell():
    from floverse_lite.geometry.grid import GridFrame
    from floverse_lite.evaluation.occupancy import ObstacleGrid

    g = ObstacleGrid(GridFrame(0.05, (0.0, 5.0), (100, 100)))  # 5 x 5 m, y from 5 down to 0
    assert np.isinf(g.clearance([[1.0, 1.0]])).all()           # nothing seen yet
    g.add(np.array([[2.025, 2.525]]))                         # one cell
    d = g.clearance([[2.025, 2.525], [3.025, 2.525], [9.0, 9.0]])
    np.testing.assert_allclose(d[:2], [-0.025, 0.975])
    assert np.isinf(d[2])                                     # off the grid
    g.add(np.array([[3.025, 2.525]]))
    assert g.clearance([[3.025, 2.525]])[0] < 0               # the cache was dropped by add


# ----------------------------------------------------------------------------- depth, plans


def test_camera_rays_match_the_simulator_and_depth_finds_the_wall():
    scene = room()
    with Simulator(scene, CAM) as sim:
        np.testing.assert_allclose(CAM.camera.rays(), sim.pixel_rays())
        obs = sim.render(5.0, 2.0, 0.0)                       # facing the east wall at x = 10
    pts = depth_obstacles(obs.depth, [5.0, 2.0, 0.0], CAM, max_range=8.0)
    on_wall = (np.abs(pts[:, 0] - 10.0) < 0.02) | (np.abs(pts[:, 1]) < 0.02) | (np.abs(pts[:, 1] - 4.0) < 0.02)
    assert on_wall.all() and (np.abs(pts[:, 0] - 10.0) < 0.02).sum() > 10      # the east wall, 5 m ahead
    assert len(depth_obstacles(obs.depth, [5.0, 2.0, 0.0], CAM, max_range=1.9)) == 0   # walls 2 m+ away


def test_plan_shift_moves_the_walls_and_blocked_cells_follow_them():
    plan = floor_plan(room(((4.9, 0.0, 0.0), (5.1, 2.8, 2.5))))
    res = plan.frame.resolution
    moved = transform_plan(plan, shift=4 * res)
    cols = np.flatnonzero((plan.image == 0)[plan.image.shape[0] // 2])
    cols2 = np.flatnonzero((moved.image == 0)[plan.image.shape[0] // 2])
    inner = cols[(cols > 10) & (cols < plan.image.shape[1] - 10)]
    inner2 = cols2[(cols2 > 10) & (cols2 < plan.image.shape[1] - 10)]
    np.testing.assert_array_equal(inner2, inner + 4)
    assert (transform_plan(plan).image == plan.image).all()
    blocked, frame = plan_blocked(plan, 0.05)
    assert blocked[frame.world_to_index(np.array([5.0, 1.0]))[0], frame.world_to_index(np.array([5.0, 1.0]))[1]]
    assert not blocked[tuple(frame.world_to_index(np.array([3.0, 1.0])))]


# ----------------------------------------------------------------------------- the learned-agent adapter


class FakePolicy:
    """The contract's PlannerPolicy interface: noisy straight lines to the goal, an SDF of one disc."""

    def __init__(self):
        self.calls = []

    def reset(self, task):
        return {"goal": np.asarray(task.goal_xy, float)}                  # the episode's state, the caller's

    def sample_batch(self, states, frames, n, generators, refine=True):
        import torch

        from floverse_lite.geometry.frames import to_agent_frame

        out = []
        for st, (rgb, depth, pose), generator in zip(states, frames, generators):
            self.calls.append((n, refine, depth.shape))
            g = to_agent_frame(st["goal"][None], pose)[0]
            base = (g / np.linalg.norm(g))[None] * 0.1 * np.arange(1, 17)[:, None]      # (16, 2)
            noise = torch.randn((n, 16, 2), generator=generator).numpy() * 0.02
            out.append(base[None] + noise)
        return np.stack(out)                                                # (B, n, 16, 2)

    def sdf(self, state):
        return lambda p: np.full(len(p), 1.0)


def test_learned_adapter_samples_n_seeds_per_episode_and_aggregates():
    from floverse_lite.evaluation.learned import LearnedAgent

    ep = point_episode([1.0, 2.0, 0.0], [6.05, 2.0], 5.05)
    runs = []
    for how in ("mean", "mean", "safest"):
        pol = FakePolicy()
        cfg = ProtocolConfig(n_samples=7, aggregation=how)
        runs.append(run(room(), LearnedAgent(pol, cfg, refine=False), ep, cfg))
        assert pol.calls and all(c[:2] == (7, False) for c in pol.calls) and pol.calls[0][2] == (32, 32)
    assert runs[0]["success"] and runs[0]["aggregation"] == "mean" and runs[2]["aggregation"] == "safest"
    assert runs[0]["positions"] == runs[1]["positions"]             # seeded from the episode
    assert runs[2]["positions"] != runs[0]["positions"]             # one sample, not the mean
    with pytest.raises(ValueError, match="camera"):
        LearnedAgent(FakePolicy(), ProtocolConfig(aggregation="seen"))
    cfg = ProtocolConfig(n_samples=7, aggregation="seen")
    agent = LearnedAgent(FakePolicy(), cfg, refine=False, camera=CAM)
    seen = run(room(), agent, ep, cfg)                              # open room: the mean, as "mean" walks it
    assert seen["aggregation"] == "seen" and seen["positions"] == runs[0]["positions"]
    assert agent.seen.seen.any()                                    # the room's walls were marked from depth


# ----------------------------------------------------------------------------- the runner


def test_run_episodes_gives_the_records_evaluate_writes_for_that_scene(tmp_path):
    """`run_episodes` runs episodes of one scene folder in memory: the records `evaluate` writes for them."""
    import shutil

    from floverse_lite.evaluation.runner import EvalConfig, evaluate, read_records, run_episodes
    from floverse_lite.samples import sample_scene_dir

    scenes = tmp_path / "scenes"
    shutil.copytree(sample_scene_dir("apartment_0003"), scenes / "apartment_0003")
    cfg = EvalConfig(episodes_per_scene=3, resolution=32, protocol=ProtocolConfig(max_steps=60))
    evaluate("astar-plan", scenes, tmp_path / "out", cfg, progress=False)
    written = read_records(tmp_path / "out" / "episodes.jsonl")
    got = run_episodes("astar-plan", scenes / "apartment_0003", [2, 0], cfg)
    drop = lambda r: {k: v for k, v in r.items() if k != "seconds"}  # noqa: E731
    by_id = {r["episode_id"]: drop(r) for r in written}
    assert [r["episode_id"] for r in got] == ["apartment_0003_0000_point", "apartment_0003_0002_point"]
    assert [drop(r) for r in got] == [by_id[r["episode_id"]] for r in got]
    assert not list(scenes.rglob("*.jsonl"))
    with pytest.raises(ValueError, match="agent"):
        run_episodes("astar-planner", scenes / "apartment_0003", [0], cfg)


def test_evaluate_writes_resumes_refuses_other_settings_and_shards(tmp_path):
    import json
    import shutil

    from floverse_lite.errors import FloverseError
    from floverse_lite.evaluation.runner import EvalConfig, evaluate, read_records
    from floverse_lite.samples import sample_scene_dir

    scenes = tmp_path / "scenes"
    for name in ("apartment_0003", "apartment_0000"):
        shutil.copytree(sample_scene_dir(name), scenes / name)
    cfg = EvalConfig(episodes_per_scene=2, resolution=32)
    out = tmp_path / "out"
    s = evaluate("straight", scenes, out, cfg, progress=False)
    recs = read_records(out / "episodes.jsonl")
    assert len(recs) == 4 and s["episodes"] == 4 and s["by_goal_type"]["point"]["n"] == 4
    need = {"episode_id", "scene", "goal_type", "success", "spl", "geodesic", "path_length", "collisions",
            "steps", "failure", "start", "goal", "positions", "oracle_recovery", "goal_position_given"}
    assert need <= set(recs[0]) and all(r["oracle_recovery"] is False for r in recs)
    summary = json.loads((out / "summary.json").read_text())
    p = summary["by_goal_type"]["point"]
    assert 0 <= p["sr_ci95"][0] <= p["sr"] <= p["sr_ci95"][1] <= 1 and "by_difficulty" in p
    # a rerun does nothing; a line cut by a kill is dropped and its episode rerun
    assert evaluate("straight", scenes, out, cfg, progress=False)["episodes"] == 4
    text = (out / "episodes.jsonl").read_text().splitlines()
    (out / "episodes.jsonl").write_text("\n".join(text[:3]) + "\n" + text[3][:20])
    evaluate("straight", scenes, out, cfg, progress=False)
    again = read_records(out / "episodes.jsonl")
    assert sorted(r["episode_id"] for r in again) == sorted(r["episode_id"] for r in recs)
    assert {r["episode_id"]: r["positions"] for r in again} == {r["episode_id"]: r["positions"] for r in recs}
    with pytest.raises(FloverseError, match="other settings"):
        evaluate("straight", scenes, out, EvalConfig(episodes_per_scene=2, resolution=32, seed=1), progress=False)
    # shards draw the same episodes as the whole run
    for i in range(2):
        evaluate("straight", scenes, tmp_path / "sharded", cfg, shard=(i, 2), progress=False)
    sharded = [r for f in sorted((tmp_path / "sharded").glob("episodes*.jsonl")) for r in read_records(f)]
    assert sorted((r["episode_id"], r["steps"]) for r in sharded) == sorted((r["episode_id"], r["steps"]) for r in recs)
    # bundled results store their records gzipped: the same records come back
    import gzip

    from floverse_lite.evaluation.runner import folder_records

    (tmp_path / "gz").mkdir()
    (tmp_path / "gz" / "episodes.jsonl.gz").write_bytes(gzip.compress((out / "episodes.jsonl").read_bytes()))
    assert folder_records(tmp_path / "gz") == read_records(out / "episodes.jsonl") == again
    with pytest.raises(ValueError, match="goal position"):
        evaluate("astar-plan", scenes, tmp_path / "o", EvalConfig(goal_types=("object",)), progress=False)
    # the command line reads the same folder (nothing left to run) and prints the table
    from floverse_lite.cli import main

    assert main(["evaluate", "--agent", "straight", "--scenes", str(scenes), "--out", str(out),
                 "--episodes-per-scene", "2", "--resolution", "32"]) == 0
    assert main(["evaluate", "--agent", "no-such-agent", "--scenes", str(scenes), "--out", str(tmp_path / "x")]) == 2
    # more episodes per scene adds only the new ones (one per scene); fewer is refused
    more = evaluate("straight", scenes, out, EvalConfig(episodes_per_scene=3, resolution=32), progress=False)
    grown = read_records(out / "episodes.jsonl")
    first = {r["episode_id"]: r["positions"] for r in again}
    assert more["episodes"] == 6 and len(grown) == 6 and set(first) < {r["episode_id"] for r in grown}
    assert {r["episode_id"]: r["positions"] for r in grown if r["episode_id"] in first} == first
    with pytest.raises(FloverseError, match="other settings"):
        evaluate("straight", scenes, out, cfg, progress=False)


# ----------------------------------------------------------------------------- sweeps and tables


def test_sweep_configs_and_tables_from_summaries(tmp_path):
    import json

    from floverse_lite.evaluation.metrics import summarize_by
    from floverse_lite.evaluation.runner import EvalConfig
    from floverse_lite.evaluation.sweeps import load_curve, sweep_config
    from floverse_lite.evaluation.tables import (
        difficulty_table,
        failure_table,
        results_table,
    )

    base = EvalConfig()
    assert sweep_config(base, "pose_yaw", 10).protocol.pose_noise_yaw == pytest.approx(math.radians(10))
    assert sweep_config(base, "plan_preset", 1).plan == "paper" and sweep_config(base, "plan_shift", 0.5).plan_shift == 0.5
    with pytest.raises(ValueError, match="unknown sweep"):
        sweep_config(base, "lighting", 1)
    recs = [{"goal_type": "point", "success": i % 2 == 0, "spl": 0.8 * (i % 2 == 0), "collisions": i % 3,
             "steps": 50, "failure": "" if i % 2 == 0 else "collisions", "difficulty": 1.0 + 0.1 * i}
            for i in range(10)]
    s = {"labels": {"privileged_map": True}, "by_goal_type": summarize_by(recs)}
    t = results_table("table4", [("A* on the true map", s), ("ThreeDiff", None)], goals=(("point", "PointNav"),))
    assert "A* on the true map (true map) | 50.0 [" in t and "(n=10)" in t
    assert "*paper: ThreeDiff* | *38.1 / 32.5*" in t and "| ThreeDiff | - |" in t
    d = difficulty_table([("x", s), ("object goals only", {"by_goal_type": {"object": s["by_goal_type"]["point"]}})])
    assert "100.0 (n=1)" in d            # the one easy episode (ratio 1.0) succeeded
    assert "object goals only" not in d  # an agent that ran no point goals gets no PointNav row
    assert "| x (true map) | 10 | 5 | 5 | 0 | 0 | 0.90 |" in failure_table([("x", s)])
    for v, k in ((0.25, 2), (0.5, 0)):
        (tmp_path / "pose_xy" / f"{v:g}").mkdir(parents=True)
        sub = [r for r in recs[:4]] if k else [dict(r, success=False, spl=0.0, failure="collisions") for r in recs[:4]]
        (tmp_path / "pose_xy" / f"{v:g}" / "summary.json").write_text(json.dumps({"by_goal_type": summarize_by(sub)}))
    curve = load_curve(tmp_path, "pose_xy", zero_records=recs)
    assert [r["value"] for r in curve] == [0.0, 0.25, 0.5] and [r["sr"] for r in curve] == [0.5, 0.5, 0.0]


def test_initial_trajectories_are_the_mean_sample_in_world_coordinates():
    from floverse_lite.evaluation.qualitative import initial_trajectories

    pol = FakePolicy()
    starts = np.array([[1.0, 1.0, 0.0], [2.0, 3.0, math.pi / 2]])
    plan = floor_plan(room())
    tr = initial_trajectories(pol, room(), 0.0, Task("point", plan, np.array([8.0, 2.0])), starts, n=5,
                              camera=CAM)
    assert tr.shape == (2, 16, 2)
    for s, t in zip(starts, tr):       # 1.6 m toward the goal, whatever the start's heading
        d = np.array([8.0, 2.0]) - s[:2]
        np.testing.assert_allclose(t[-1], s[:2] + 1.6 * d / np.linalg.norm(d), atol=0.03)


def test_variant_registry_and_paper_tables():
    """The variants' goal types, titles and checkpoint names; paper_tables puts each row in its table."""
    from pathlib import Path

    from floverse_lite.evaluation.tables import learned_names, paper_tables
    from floverse_lite.evaluation.variants import checkpoint_name, goal_types, title

    assert goal_types("point_only") == ("point",) and goal_types("threediff", quick=True) == ("point", "image", "object")
    assert goal_types("threediff", refine=False, quick=True) == ("point",) and goal_types("unknown")[1] == "image"
    assert checkpoint_name(Path("data_samples/planner_lite_none.pt")) == "threediff_r1_wo_f"
    assert checkpoint_name(Path("data_samples/threediff.pt")) == "threediff"
    assert checkpoint_name(Path("run/point_only/checkpoint.pt")) == "point_only" and title("x") == "x"
    s = {"n": 4, "sr": 0.5, "spl": 0.25, "sr_ci95": (0.1, 0.9), "by_difficulty": {}, "failures": {"steps": 2},
         "collisions_mean": 1.0, "by_category": {}}
    rows = {"astar-plan": {"by_goal_type": {"point": s}}, "point_only": {"by_goal_type": {"point": s}},
            "threediff-no-refiner": {"by_goal_type": {"point": s}}}
    assert learned_names(rows) == ["point_only", "threediff"]
    tables = paper_tables(rows)
    assert list(tables)[:5] == ["table2", "table3", "table4", "table5", "table7"] and "tried" not in tables
    t2, t3, t4, t6 = (tables[k] for k in ("table2", "table3", "table4", "table7"))
    assert "| Point-only | 50.0 [10-90] / 25.0 (n=4) |" in t3 and "Point-only" not in t2
    assert "| A* on the floor plan | 50.0" in t4 and "| Straight line to the goal | - |" in t4
    assert "| w/o refiner | 50.0" in t6 and "| ThreeDiff | - | - | - |" in t6
    # Table 5: the search agents and the oracle are classical rows, in the paper's ImageNav / ObjectNav columns
    rows.update({"explorer": {"by_goal_type": {"object": s, "image": s}}, "astar-oracle-goal": {"by_goal_type": {}}})
    assert learned_names(rows) == ["point_only", "threediff"]
    t5 = paper_tables(rows)["table5"]
    assert "| method | ImageNav SR [95%] / SPL | ObjectNav SR [95%] / SPL |" in t5
    assert "| Explorer (plan rooms, then frontiers) | 50.0 [10-90] / 25.0 (n=4) | 50.0" in t5
    assert "| *paper: ZSON* |  | *7.2 / 1.1* |" in t5 and "| *paper: NoMaD (finetune)* | *22.8 / 17.0* |  |" in t5
    # the privileged detector is named where object goals are shown, and only there
    rows["explorer"]["labels"] = {"privileged_detector": True}
    assert "| Explorer (plan rooms, then frontiers) (privileged detector on object goals) |" in paper_tables(rows)["table5"]
    from floverse_lite.evaluation.tables import results_table
    assert "detector" not in results_table("table4", [("x", rows["explorer"])], goals=(("point", "PointNav"),))
