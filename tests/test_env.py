"""FloVerseEnv (§4): the gymnasium API, expert replay, collisions, goal modalities, errors, ObjectNav success."""
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from floverse_lite.data.collect import load_episode_npz
from floverse_lite.errors import EpisodeError
from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.geometry.navmap import NavMap
from floverse_lite.sim.env import FloVerseEnv, to_agent_frame, to_world_frame
from floverse_lite.sim.episode import Episode
from floverse_lite.sim.simulator import SimConfig

ROOT = Path(__file__).resolve().parents[1] / "data_samples"
SMALL = SimConfig(width=32, height=32, segmentation=False)


def dataset_env(name: str, **kw) -> FloVerseEnv:
    """An env on a sample scene with the maps its collected dataset saved (no rebuilding)."""
    d = ROOT / "dataset" / "scenes" / name
    return FloVerseEnv(ROOT / "scenes" / name, 0, sim_config=SMALL, floor_plan=FloorPlan.load(d / "floorplan_0.png"),
                       navmap=NavMap.load(d / "navmap_0.png"), **kw)


def episodes(name: str) -> list[Episode]:
    lines = (ROOT / "dataset" / "scenes" / name / "episodes.jsonl").read_text().splitlines()
    return [Episode.from_json(json.loads(s)) for s in lines]


def expert_poses(name: str, ep: Episode) -> np.ndarray:
    return load_episode_npz(ROOT / "dataset" / "scenes" / name / "episodes" / f"{ep.episode_id}.npz")["poses"]


@pytest.fixture(scope="module")
def env():
    e = dataset_env("apartment_0003")
    yield e
    e.close()


def test_frames_are_inverse_and_x_is_forward():
    pose = np.array([1.0, 2.0, math.pi / 2])                       # facing world +y
    np.testing.assert_allclose(to_agent_frame([[1.0, 3.0]], pose), [[1.0, 0.0]], atol=1e-12)   # 1 m ahead
    np.testing.assert_allclose(to_agent_frame([[0.0, 2.0]], pose), [[0.0, 1.0]], atol=1e-12)   # 1 m to the left
    pts = np.random.default_rng(0).normal(size=(5, 3))
    back = to_world_frame(to_agent_frame(pts, pose), pose)
    np.testing.assert_allclose(back[:, :2], pts[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(back[:, 2] - pts[:, 2]), 1.0, atol=1e-12)


def test_check_env_passes_and_random_episodes_are_seeded():
    env = FloVerseEnv(ROOT / "scenes" / "apartment_0003", sim_config=SMALL, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # the only acceptable complaint: an env made without gymnasium.make has no spec to remake it from
    assert [str(w.message) for w in caught if "spec" not in str(w.message)] == []
    _, a = env.reset(seed=7)
    _, b = env.reset(seed=7)
    assert a["episode_id"] == b["episode_id"] and a["distance_to_goal"] == b["distance_to_goal"]
    ep = env.episode
    assert ep.goal_type == "point" and ep.geodesic_distance >= np.linalg.norm(ep.goal - ep.start[:2]) >= 3.0
    assert env.render().shape == (32, 32, 3)
    env.close()
    env.close()


@pytest.mark.parametrize("goal_type", ["point", "object", "image"])
def test_expert_replay_succeeds(env, goal_type):
    ep = next(e for e in episodes("apartment_0003") if e.goal_type == goal_type)
    poses = expert_poses("apartment_0003", ep).astype(float)      # (N, 3) world, every 10 cm
    obs, info = env.reset(options={"episode": ep.to_json()})
    K, i, done = env.waypoints_per_action, 1, False
    while not done:
        chunk = poses[i:i + K] if i < len(poses) else poses[-1:]
        chunk = np.vstack([chunk, np.repeat(chunk[-1:], K - len(chunk), axis=0)])      # (K, 3) padded
        action = to_agent_frame(chunk[:, :2], obs["pose"]).astype(np.float32)          # (K, 2) agent frame
        obs, reward, terminated, truncated, info = env.step(action)
        i += K
        done = terminated or truncated
    assert terminated and info["success"] and info["collisions"] <= 1
    assert info["distance_to_goal"] <= ep.success_distance
    # it stops within d of the goal, so it walks at most the expert's path
    assert info["path_length"] <= ep.expert_length + 1e-6
    # l is the path into the success region, not to the goal point: the expert, heading for the goal point
    # with a clearance margin, walks more than l and scores below 1 (the old l, the geodesic, gave 1.0)
    l = env.spl_reference()
    assert l < ep.geodesic_distance - 0.5 and l < info["path_length"] < ep.geodesic_distance
    assert info["spl"] == pytest.approx(l / info["path_length"]) and 0.7 < info["spl"] < 0.95
    assert np.allclose(obs["pose"][:2], env.pose[:2], atol=1e-4) and len(env.path_xy) > 1
    # the ended episode as a metrics record (env steps: one action of K waypoints each)
    from floverse_lite.evaluation.metrics import summarize

    r = env.record()
    assert r == {"episode_id": ep.episode_id, "goal_type": goal_type, "success": True, "spl": info["spl"],
                 "collisions": info["collisions"], "steps": info["steps"], "path_length": info["path_length"],
                 "failure": ""}
    assert r["steps"] <= -(-(len(poses) - 1) // K)                # at most one action per K expert waypoints
    assert summarize([r])["sr"] == 1.0 and summarize([r])["spl"] == pytest.approx(info["spl"])


def wall_direction(env, xy) -> float:
    """World heading (rad) in which a 2 m straight motion from xy hits something."""
    for a in np.linspace(-math.pi, math.pi, 32, endpoint=False):
        if env.sim.motion_collides(xy, xy + 2.0 * np.array([math.cos(a), math.sin(a)])).collided:
            return float(a)
    raise AssertionError("no wall within 2 m")


def test_collision_stops_the_agent_and_too_many_terminate():
    env = dataset_env("apartment_0003", max_collisions=2)
    ep = episodes("apartment_0003")[0]
    obs, _ = env.reset(options={"episode": ep})
    start = env.pose.copy()
    heading = wall_direction(env, start[:2])
    ahead = np.linspace(0.25, 2.0, env.waypoints_per_action)
    world = start[:2] + ahead[:, None] * [math.cos(heading), math.sin(heading)]       # (K, 2) into the wall
    action = to_agent_frame(world, start).astype(np.float32)
    obs, reward, terminated, truncated, info = env.step(action)
    moved = np.linalg.norm(env.pose[:2] - start[:2])
    assert info["collided"] and info["collisions"] == 1 and not terminated
    assert moved < 2.0 and not env.sim.collides(*env.pose[:2])
    # it stopped at the obstacle: 5 cm further along the same line collides
    assert env.sim.collides(*(env.pose[:2] + 0.05 * np.array([math.cos(heading), math.sin(heading)])))
    # reward: the distance gained, minus 1 for the collision
    assert reward == pytest.approx(ep.distance_to_goal(start[:2]) - info["distance_to_goal"] - 1.0)
    for k in (2, 3):                                          # keep pushing into the wall
        action = to_agent_frame(world, env.pose).clip(-2, 2).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        assert info["collisions"] == k
    assert terminated and not info["success"] and info["spl"] == 0.0   # 3 > max_collisions = 2: failure
    r = env.record()
    assert (r["success"], r["spl"], r["collisions"], r["steps"], r["failure"]) == (False, 0.0, 3, 3, "collisions")
    with pytest.raises(EpisodeError, match="is over"):
        env.step(action)
    env.close()


def test_leaving_the_mapped_area_is_blocked(env):
    env.reset(options={"episode": episodes("apartment_0003")[0]})
    x, y, _ = env.pose
    # an axis direction with 0.6 m of free floor ahead, and an edge of the mapped area 10 cm along it
    k, sign = next((k, s) for k in (0, 1) for s in (1.0, -1.0)
                   if not env.sim.motion_collides([x, y], np.array([x, y]) + 0.6 * s * np.eye(2)[k]).collided)
    saved, edge = env.bounds, env.pose[k] + 0.1 * sign
    try:
        b = list(saved)
        b[2 * k + (sign > 0)] = edge                                      # x1/x0 or y1/y0
        env.bounds = tuple(b)
        env.pose[2] = math.atan2(sign * k, sign * (1 - k))                # face that way
        forward = lambda d: np.tile([[d, 0.0]], (env.waypoints_per_action, 1)).astype(np.float32)  # noqa: E731
        _, _, _, _, info = env.step(forward(0.05))
        assert not info["collided"]                                       # 5 cm: still inside
        _, _, _, _, info = env.step(forward(0.5))
        assert info["collided"] and info["collisions"] == 1
        assert sign * (edge - env.pose[k]) > 0 and abs(edge - env.pose[k]) < 0.01   # stopped at the edge
    finally:
        env.bounds = saved


def test_goal_modalities_own_and_all():
    eps = {e.goal_type: e for e in episodes("apartment_0003")}
    want = {"own": {"point": [1, 0, 0], "object": [0, 1, 0], "image": [0, 0, 1]},
            "all": {"point": [1, 0, 0], "object": [1, 1, 1], "image": [1, 1, 1]}}
    for mode, masks in want.items():
        env = dataset_env("apartment_0003", goal_modalities=mode)
        for goal_type, mask in masks.items():
            ep = eps[goal_type]
            obs, _ = env.reset(options={"episode": ep})
            assert obs["goal_mask"].tolist() == mask and obs in env.observation_space
            assert np.allclose(obs["goal_point"], ep.goal if mask[0] else 0.0, atol=1e-5)
            assert obs["goal_object"] == (ep.category if mask[1] else "")
            assert (obs["goal_image"].max() > 0) == bool(mask[2])
        env.close()


def test_bad_episodes_and_actions_give_clear_errors(env):
    rec = episodes("apartment_0003")[0].to_json()
    del rec["start"]
    with pytest.raises(EpisodeError, match="incomplete"):
        env.reset(options={"episode": rec})
    other = episodes("apartment_0000")[0]
    with pytest.raises(EpisodeError, match="apartment_0000"):
        env.reset(options={"episode": other})
    fresh = dataset_env("apartment_0003")
    with pytest.raises(EpisodeError, match="before reset"):
        fresh.step(np.zeros((8, 2), np.float32))
    fresh.close()
    env.reset(options={"episode": episodes("apartment_0003")[0]})
    bad = np.zeros((8, 2), np.float32)
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((5, 2), np.float32))
    with pytest.raises(ValueError, match="to_agent_frame"):
        env.step(np.full((8, 2), 6.0, np.float32))                 # world coordinates by mistake


def test_objectnav_success_at_another_instance():
    name = "apartment_0000"
    ep = next(e for e in episodes(name) if e.goal_type == "object" and e.category == "nightstand")
    far = ep.success_xy[np.argmax(np.linalg.norm(ep.success_xy - ep.goal, axis=1))]   # another instance
    assert np.linalg.norm(far - ep.goal) > 3.0
    env = dataset_env(name)
    # a free start 1.3-1.9 m from that viewpoint, with a free straight line to it, out of reach of every goal
    rng = np.random.default_rng(0)
    for _ in range(2000):
        a = rng.uniform(-math.pi, math.pi)
        xy = far + rng.uniform(1.3, 1.9) * np.array([math.cos(a), math.sin(a)])
        if (env.navmap.is_free(xy) and ep.distance_to_goal(xy) > ep.success_distance + 0.05
                and not env.sim.motion_collides(xy, far).collided):
            break
    else:
        raise AssertionError("no approach to the other instance found")
    start = [xy[0], xy[1], math.atan2(far[1] - xy[1], far[0] - xy[0])]
    moved = Episode(ep.episode_id, ep.scene, ep.level, ep.goal_type, start, ep.goal, ep.success_xy,
                    ep.geodesic_distance, ep.expert_length, ep.goal_view, ep.object_id, ep.category)
    obs, info = env.reset(options={"episode": moved})
    assert not info["success"] and obs["goal_object"] == "nightstand"
    path = xy + np.linspace(0.125, 1.0, 8)[:, None] * (far - xy)                        # (8, 2) towards it
    obs, reward, terminated, _, info = env.step(to_agent_frame(path, obs["pose"]).astype(np.float32))
    assert terminated and info["success"] and info["collisions"] == 0
    assert np.linalg.norm(env.pose[:2] - ep.goal) > 2.0          # far from the expert's end point
    assert reward > 10.0
    env.close()


def test_episodes_list_is_drawn_with_the_seed():
    eps = episodes("apartment_0003")
    env = dataset_env("apartment_0003", episodes=[e.to_json() for e in eps])
    ids = [env.reset(seed=s)[1]["episode_id"] for s in (3, 4, 3)]
    assert ids[0] == ids[2] and all(i in {e.episode_id for e in eps} for i in ids)
    env.close()
