"""Goals, geodesic starts and the A* expert (§3.3)."""
from dataclasses import replace

import numpy as np
import pytest

from floverse_lite.data.episodes import (
    EpisodeConfig,
    LevelMaps,
    episode_rng,
    expert_poses,
    geodesic_field,
    sample_episode,
)
from floverse_lite.errors import EpisodeError, PlanningError
from floverse_lite.geometry.catalogue import UNSEEN_CATEGORIES
from floverse_lite.geometry.pathlength import spl_reference
from floverse_lite.samples import load_sample_scene


@pytest.fixture(scope="module")
def maps():
    return LevelMaps.build(load_sample_scene("apartment_0000"), 0)


def _clearance_along(maps, poses):
    return maps.navmap.distance_to_obstacle(poses[:, :2])


@pytest.mark.parametrize("goal_type", ["point", "object", "image"])
def test_episodes_start_far_and_expert_reaches_goal(maps, goal_type):
    for k in range(4):
        ep, poses = sample_episode(maps, goal_type, episode_rng(0, "t", 0, k), f"e{k}")
        assert ep.geodesic_distance >= 5.0 - 1e-6
        assert ep.expert_length >= ep.geodesic_distance - 1e-6      # the margin only makes it longer
        assert ep.n_waypoints == len(poses) and np.allclose(poses[0], ep.start)
        step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
        # 10 cm of arc length apart: a chord is 10 cm on straight stretches, no less than 10 cm / sqrt 2 across a right-angle bend
        assert (step <= 0.10 + 1e-9).all() and step[:-1].min() > 0.07 and step[-1] > 0
        assert maps.navmap.is_free(poses[:, :2]).all()              # never leaves navigable space
        assert ep.is_success(poses[-1, :2]) and not ep.is_success(poses[0, :2])
        if goal_type != "point":
            assert ep.goal_view is not None and ep.category
            assert np.isclose(poses[-1, 2], ep.goal_view[2])        # finishes facing the object


def test_object_goal_counts_every_instance(maps):
    ep, _ = sample_episode(maps, "object", episode_rng(0, "t", 0, 99), "obj")
    inst = [g for g in maps.goals.goals if g.object.category == ep.category]
    assert len(ep.success_xy) == sum(len(g.viewpoints) for g in inst)


def test_margin_keeps_the_expert_away_from_walls():
    scene = load_sample_scene("apartment_0004")
    plain = LevelMaps.build(scene, 0, EpisodeConfig(margin=0.0))
    wide = LevelMaps.build(scene, 0, EpisodeConfig(margin=0.10))
    c0, c1 = [], []
    for k in range(6):
        ep, p0 = sample_episode(plain, "point", episode_rng(1, "m", 0, k), "a")
        p1, _, geo = expert_poses(wide, ep.start[:2], ep.goal)
        assert geo == pytest.approx(ep.geodesic_distance)           # SPL's l is the plain shortest path
        c0.append(_clearance_along(plain, p0).min())
        c1.append(_clearance_along(wide, p1).mean() - _clearance_along(plain, p0).mean())
    assert np.mean(c0) < 0.18 + 0.06     # the plain path touches the agent-radius boundary
    assert np.mean(c1) > 0.03            # the margin buys clearance on average


def test_geodesic_field_matches_astar(maps):
    ep, _ = sample_episode(maps, "point", episode_rng(0, "g", 0, 1), "g")
    src = maps.cell_of(ep.goal)
    field = geodesic_field(maps.graph, maps.plan_free.shape, [src], maps.plan_frame.resolution)
    assert field[maps.cell_of(ep.start[:2])] == pytest.approx(ep.geodesic_distance, abs=1e-6)


def test_train_split_never_asks_for_unseen_categories(maps):
    cats = {sample_episode(maps, "object", episode_rng(0, "u", 0, k), "u")[0].category for k in range(25)}
    assert not cats & set(UNSEEN_CATEGORIES)


def test_bad_inputs(maps):
    wall = maps.plan_frame.index_to_world(np.argwhere(~maps.plan_free)[0])
    ok = maps.navmap.sample_free(np.random.default_rng(0), 1)[0]
    with pytest.raises(PlanningError, match="start"):
        expert_poses(maps, wall, ok)
    with pytest.raises(PlanningError, match="goal"):
        expert_poses(maps, ok, wall)
    with pytest.raises(EpisodeError, match="could not make"):
        sample_episode(replace(maps, config=EpisodeConfig(min_geodesic=500.0, max_tries=2)),
                       "point", np.random.default_rng(0), "far")
    empty = replace(maps, goals=type(maps.goals)([], {}, 0))
    with pytest.raises(EpisodeError, match="no object goals"):
        sample_episode(empty, "object", np.random.default_rng(0), "none")
    with pytest.raises(EpisodeError, match="goal type"):
        sample_episode(maps, "teleport", np.random.default_rng(0), "x")


def test_object_goal_spl_reference_is_the_path_into_the_nearest_instance_region(maps):
    for k in range(40):
        ep, _ = sample_episode(maps, "object", episode_rng(0, "spl", 0, k), "spl")
        if len(set(ep.success_ids.tolist())) > 1:
            break
    else:
        pytest.skip("no multi-instance object goal sampled")
    assert ep.success_geodesic.min() == pytest.approx(ep.geodesic_distance)
    free, frame = maps.plan_free, maps.plan_frame
    l = ep.spl_reference(free, frame)
    # l is the path into the region within d of any instance's viewpoints: the nearest instance's region
    per_instance = {int(i): spl_reference(free, frame, ep.start, ep.success_xy[ep.success_ids == i],
                                          ep.success_distance) for i in set(ep.success_ids.tolist())}
    assert l == min(per_instance.values()) and len(set(per_instance.values())) > 1
    # the region begins before the success positions: l is shorter than the geodesic to the nearest one
    assert 0 < l < ep.geodesic_distance - 0.5
    back = type(ep).from_json(ep.to_json())
    np.testing.assert_array_equal(back.success_ids, ep.success_ids)
    np.testing.assert_allclose(back.success_geodesic, ep.success_geodesic, atol=1e-4)
    assert back.spl_reference(free, frame) == pytest.approx(l, abs=1e-3)


def test_episodes_on_the_real_house(house_dir):
    from floverse_lite.geometry.meshfile import load_mesh

    house = load_mesh(house_dir / "small_house_visual.glb", objects=house_dir / "small_house_objects.json")
    maps = LevelMaps.build(house, 0)
    for k, goal_type in enumerate(("point", "object", "image")):
        ep, poses = sample_episode(maps, goal_type, episode_rng(0, "house", 0, k), f"h{k}")
        assert ep.geodesic_distance >= 5.0 and maps.navmap.is_free(poses[:, :2]).all()
        assert ep.is_success(poses[-1, :2])
