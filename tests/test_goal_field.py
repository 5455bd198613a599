"""GoalField: the astar-plan baseline's per-episode field gives A*'s optimal costs."""
import numpy as np
import pytest

from floverse_lite.errors import PlanningError
from floverse_lite.geometry.astar import MOVE_LENGTHS, MOVES, GoalField, astar_grid


def _cost_of(path_rc, extra):
    steps = np.diff(path_rc, axis=0)
    lengths = np.where(np.abs(steps).sum(1) == 2, MOVE_LENGTHS[4], MOVE_LENGTHS[0])
    return float((lengths * extra[path_rc[1:, 0], path_rc[1:, 1]]).sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_field_paths_cost_what_astar_finds_from_every_start(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((40, 60)) > 0.25
    free[20, :] = True                                               # a corridor, so most cells connect
    cost = rng.random(free.shape) * 3.0 * (rng.random(free.shape) > 0.5)
    cells = np.argwhere(free)
    goal = tuple(cells[rng.integers(len(cells))])
    field = GoalField(free, goal, cost)
    checked = 0
    for s in cells[rng.integers(len(cells), size=25)]:
        a = astar_grid(free, s, goal, cost)
        p = field.path_rc(s)
        assert (p is None) == (not a.found)
        if p is None:
            continue
        assert tuple(p[0]) == tuple(s) and tuple(p[-1]) == goal
        step = np.abs(np.diff(p, axis=0))
        assert step.max() <= 1 and free[p[:, 0], p[:, 1]].all()     # 8-moves on free cells
        for (r0, c0), (r1, c1) in zip(p[:-1], p[1:]):                # no corner cutting
            if r0 != r1 and c0 != c1:
                assert free[r0, c1] and free[r1, c0]
        assert _cost_of(p, 1.0 + cost) == pytest.approx(a.cost, rel=1e-9)
        assert field.cost_to_goal[tuple(s)] == pytest.approx(a.cost, rel=1e-9)
        checked += 1
    assert checked >= 10
    assert len(MOVES) == 8


def test_field_refuses_a_blocked_goal_and_answers_none_off_the_grid():
    free = np.ones((5, 5), bool)
    free[2, 2] = False
    with pytest.raises(PlanningError, match="not free"):
        GoalField(free, (2, 2))
    f = GoalField(free, (0, 0))
    assert f.path_rc((9, 9)) is None and f.path_rc((2, 2)) is None
    assert len(f.path_rc((4, 4))) == len(astar_grid(free, (4, 4), (0, 0)).path_rc) > 5   # round the centre
