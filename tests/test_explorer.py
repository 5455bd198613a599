"""The search agents (`explorer`, `astar-plan-depth-trust`): rooms off the plan and their order, free space seen
in depth clearing a plan wall, the ORB goal matcher, and closed-loop episodes under the protocol's limits."""
import json

import numpy as np
import pytest

from floverse_lite.evaluation.agent import Task
from floverse_lite.evaluation.baselines import BASELINES, make_baseline
from floverse_lite.evaluation.explorer import SEARCHERS, ExplorerAgent
from floverse_lite.evaluation.imagematch import GoalMatcher
from floverse_lite.evaluation.occupancy import depth_free, plan_blocked
from floverse_lite.evaluation.planrooms import plan_rooms, visiting_order
from floverse_lite.evaluation.protocol import ProtocolConfig, run_episode
from floverse_lite.evaluation.runner import EvalConfig, evaluate, run_job
from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.geometry.grid import GridFrame
from floverse_lite.samples import sample_scene_dir
from floverse_lite.sim.simulator import SimConfig

RES = 0.05                      # m per plan pixel
CAM = SimConfig(width=48, height=48, segmentation=False)


def plan_of(walls: np.ndarray) -> FloorPlan:
    """A FloorPlan of a (H, W) bool wall raster at RES m per pixel spanning x in [0, W RES], y in [0, H RES]."""
    img = np.where(walls, 0, 255).astype(np.uint8)
    return FloorPlan(img, GridFrame(RES, (0.0, img.shape[0] * RES), img.shape), level=0, level_height=0.0,
                     cut_height=1.0)


def rooms_in_a_row(n: int, width: float = 3.0, depth: float = 3.0, door: float = 0.9) -> np.ndarray:
    """(H, W) bool walls: n rooms of width x depth m side by side along +x, 0.1 m walls, a door between neighbours.
    Row 0 is the north (y = H * RES); the rooms span x from 0.5 m, y from 0.5 m."""
    H, W = int((depth + 1.0) / RES), int((n * width + 1.0) / RES)
    walls = np.zeros((H, W), bool)
    r0, r1 = int(0.5 / RES), int((0.5 + depth) / RES)
    c0, c1 = int(0.5 / RES), int((0.5 + n * width) / RES)
    walls[r0:r0 + 2, c0:c1 + 2] = walls[r1:r1 + 2, c0:c1 + 2] = True
    for k in range(n + 1):
        c = int((0.5 + k * width) / RES)
        walls[r0:r1 + 2, c:c + 2] = True
        if 0 < k < n:                                                  # the door, in the middle of the wall
            mid, half = (r0 + r1) // 2, int(door / 2 / RES)
            walls[mid - half:mid + half, c:c + 2] = False
    return walls


def test_rooms_of_a_plan_are_its_rooms_and_the_order_visits_each_once_nearest_first():
    blocked, frame = plan_blocked(plan_of(rooms_in_a_row(3)))
    rooms = plan_rooms(blocked, frame)
    assert len(rooms) == 3
    xs = sorted(rooms.centres[:, 0])
    assert all(abs(x - (0.5 + 1.5 + 3 * k)) < 0.3 for k, x in enumerate(xs))     # each room's middle
    assert rooms.room_of((-1.0, -1.0)) == -1 and rooms.room_of((9.0, 2.0)) >= 0     # outside / inside
    by_x = [int(np.argmin(np.abs(rooms.centres[:, 0] - x))) for x in xs]
    free = ~blocked
    assert visiting_order(rooms, (1.0, 2.0), free) == by_x                          # from the west room: east
    assert visiting_order(rooms, (9.5, 2.0), free) == by_x[::-1]
    walls = rooms_in_a_row(3)
    walls[:, int(6.5 / RES):int(6.5 / RES) + 2] = True                              # the east room shut off
    blocked, frame = plan_blocked(plan_of(walls))
    rooms = plan_rooms(blocked, frame)
    order = visiting_order(rooms, (1.0, 2.0), ~blocked)
    assert sorted(order) == list(range(len(rooms))) and rooms.centres[order[-1], 0] > 6.5   # unreachable last


def test_rooms_of_the_bundled_apartment_cover_its_rooms():
    from floverse_lite.geometry.floorplan import floor_plan
    from floverse_lite.geometry.sceneio import load_scene

    scene = load_scene(sample_scene_dir("apartment_0000"))
    blocked, frame = plan_blocked(floor_plan(scene, 0))
    rooms = plan_rooms(blocked, frame)
    order = visiting_order(rooms, rooms.centres[0], ~blocked)
    assert sorted(order) == list(range(len(rooms)))
    big = [r for r in scene.rooms if _area(r["polygon"]) > 4.0]
    found = sum(any(_inside(c, r["polygon"]) for c in rooms.centres) for r in big)
    assert len(rooms) >= 3 and found >= len(big) - 1, (len(rooms), found, len(big))


def _area(poly) -> float:
    p = np.asarray(poly, float)
    return 0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], 1)) - np.dot(p[:, 1], np.roll(p[:, 0], 1)))


def _inside(xy, poly) -> bool:
    p = np.asarray(poly, float)
    return p[:, 0].min() < xy[0] < p[:, 0].max() and p[:, 1].min() < xy[1] < p[:, 1].max()


def test_free_space_seen_in_depth_clears_a_plan_wall_only_for_the_agent_that_trusts_depth():
    walls = rooms_in_a_row(1, width=6.0)
    walls[:, int(3.5 / RES):int(3.5 / RES) + 2] = True                   # a plan wall the building does not have
    plan = plan_of(walls)
    depth = np.full((CAM.height, CAM.width), 4.0, np.float32)            # a real wall 4 m ahead, nothing between
    pose = np.array([1.0, 2.0, 0.0])                                     # looking along +x, across x = 3.5
    pts = depth_free(depth, pose, CAM)
    assert pts[:, 0].max() < 1.0 + 4.0 and pts[:, 0].max() > 1.0 + 3.5   # free up to the wall less a margin
    wall_cell = (2.0, 3.55)                                              # (y, x) -> world (x, y) below
    for name, opens in (("astar-plan-depth-trust", True), ("explorer", False)):
        agent = make_baseline(name, None, CAM)
        agent.reset(Task("point", plan, [5.0, 2.0]))
        agent.act({"rgb": np.zeros((CAM.height, CAM.width, 3), np.uint8), "depth": depth, "pose": pose})
        free, cost = agent._map()
        rc = agent.frame.world_to_index(np.array([wall_cell[1], wall_cell[0]]))
        assert bool(free[rc[0], rc[1]]) and cost[rc[0], rc[1]] < 5 if opens else not free[rc[0], rc[1]], name
        behind = agent.frame.world_to_index(np.array([5.3, 2.0]))        # beyond the depth seen: still the prior
        assert agent.obstacles.seen[behind[0], behind[1]] or free[behind[0], behind[1]]


def _views(seed=0):
    """(rgb, depth, pose) of three views of the bundled apartment: two from one pose a little apart, one elsewhere."""
    from floverse_lite.geometry.sceneio import load_scene
    from floverse_lite.sim.simulator import Simulator

    scene = load_scene(sample_scene_dir("apartment_0000"))
    cam = SimConfig(width=96, height=96, segmentation=False)
    from floverse_lite.data.episodes import LevelMaps

    nav = LevelMaps.build(scene, 0).navmap
    rng = np.random.default_rng(seed)
    with Simulator(scene, cam, level=0, level_height=nav.level_height) as sim:
        xy = nav.sample_free(rng, 40)
        a = xy[0]
        b = next(p for p in xy[1:] if np.linalg.norm(p - a) > 4.0)
        out = []
        for p, yaw in ((a, 0.3), (a + [0.15, 0.0], 0.35), (b, 2.5)):
            o = sim.render(p[0], p[1], yaw)
            out.append((o.rgb, o.depth, np.array([p[0], p[1], yaw])))
    return cam, out


def test_the_orb_matcher_places_the_goal_camera_of_its_own_view_and_rejects_an_unrelated_one():
    cam, [(rgb, depth, pose), (rgb2, depth2, pose2), (rgb3, depth3, pose3)] = _views()
    m = GoalMatcher(rgb, cam)
    est = m.locate(rgb, depth, pose)
    assert est is not None and np.linalg.norm(est.pose[:2] - pose[:2]) < 0.05 and abs(est.pose[2] - pose[2]) < 0.02
    near = m.locate(rgb2, depth2, pose2)                                 # 15 cm aside: the goal camera is found
    assert near is None or np.linalg.norm(near.pose[:2] - pose[:2]) < 0.3
    assert m.locate(rgb3, depth3, pose3) is None                        # another room, facing elsewhere


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    import shutil

    root = tmp_path_factory.mktemp("explorer_scenes")
    shutil.copytree(sample_scene_dir("apartment_0000"), root / "apartment_0000")
    return root


@pytest.mark.parametrize("name", SEARCHERS)
def test_search_agents_run_every_goal_type_under_the_protocol_limits(scenes, name):
    cfg = EvalConfig(goal_types=("object", "image", "point"), episodes_per_scene=3, resolution=48,
                     protocol=ProtocolConfig(max_steps=80, max_collisions=15))
    records, not_made = run_job((str(scenes / "apartment_0000"), [0, 1, 2], name, name, cfg))
    assert len(records) + len(not_made) == 3 and len(records) >= 2
    for r in records:
        assert r["steps"] <= 80 and r["collisions"] <= 16 and r["goal_given"] == (r["goal_type"] == "point")
        assert r["failure"] in ("", "steps", "collisions", "search_exhausted")
        assert r["success"] == (r["failure"] == "") and (r["final_distance"] <= 1.0) == r["success"]
        assert r.get("privileged_detector", False) == (r["goal_type"] == "object")


def test_evaluate_runs_search_agents_without_the_goal_position_and_labels_the_detector(scenes, tmp_path):
    cfg = EvalConfig(goal_types=("object",), episodes_per_scene=1, resolution=32,
                     protocol=ProtocolConfig(max_steps=30))
    with pytest.raises(ValueError, match="needs the goal position"):
        evaluate("astar-plan-depth", scenes, tmp_path / "apd", cfg, progress=False)
    s = evaluate("explorer", scenes, tmp_path / "ex", cfg, progress=False)
    assert s["labels"]["privileged_detector"] is True and s["labels"]["goal_position_given"] is False
    run = json.loads((tmp_path / "ex" / "run.json").read_text())
    assert run["agent"] == "explorer" and run["labels"]["privileged_detector"] is True
    point = evaluate("astar-plan-depth-trust", scenes, tmp_path / "pt", EvalConfig(episodes_per_scene=1,
                     resolution=32, protocol=ProtocolConfig(max_steps=30)), progress=False)
    assert "privileged_detector" not in point["labels"]


def test_an_agent_that_ends_its_episode_is_recorded_with_its_reason():
    from floverse_lite.evaluation.episodes import SceneSetup, build_level_maps, prepare_episodes
    from floverse_lite.geometry.sceneio import load_scene

    class Quits:
        name, stop_reason = "quits", ""

        def reset(self, task):
            self.n = 0

        def act(self, obs):
            self.n += 1
            if self.n == 2:
                self.stop_reason = "search_exhausted"
                return np.zeros((0, 2))
            return np.array([[0.05, 0.0]])

    scene = load_scene(sample_scene_dir("apartment_0000"))
    cfg = EvalConfig(resolution=32)
    with SceneSetup(scene, build_level_maps(scene), cfg) as setup:
        [(_, ep, env, task, rng)], _ = prepare_episodes(setup, [0])
        r = run_episode(env, Quits(), ep, task, cfg.protocol, rng)
    assert r["failure"] == "search_exhausted" and not r["success"] and r["steps"] == 1 and r["inferences"] == 2


def test_search_agents_are_baselines_and_stay_apart():
    assert set(SEARCHERS) <= set(BASELINES)
    a, b = make_baseline("explorer"), make_baseline("astar-plan-depth-trust")
    assert isinstance(a, ExplorerAgent) and (a.name, a.trust, b.name, b.trust) == (
        "explorer", False, "astar-plan-depth-trust", True)
    assert a.segmentation_goals == ("object",) and not a.privileged
