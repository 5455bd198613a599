"""`bench.stages.time_stages`: one ThreeDiff inference timed by stage, closed loop in a bundled apartment."""
import numpy as np

from floverse_lite.bench.stages import STAGES, setup, time_stages


def test_time_stages_shapes_and_closed_loop():
    policy, task, env, ep, _ = setup()
    try:
        start = ep.start[:2].copy()
        t = time_stages(policy, task, env, ep, repeats=3, n=2, execute=10)
        moved = np.linalg.norm(env.pose[:2] - start)
    finally:
        env.close()
    assert set(t) == {*STAGES, "waypoints"}
    for s in STAGES:
        assert t[s].shape == (3,) and (t[s] > 0).all() and (t[s] < 30).all()
    assert t["waypoints"].dtype.kind == "i" and ((1 <= t["waypoints"]) & (t["waypoints"] <= 10)).all()
    assert moved > 0.3        # it walked: the simulator stage executed waypoints (a collision may cut an inference short)
