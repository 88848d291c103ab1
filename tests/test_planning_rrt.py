"""HiDe-RRT: free waypoints towards the goal, with OMPL or the numpy RRT."""

import numpy as np
import pytest

from hidecli.errors import HideError
from hidecli.planning import RRTConfig, RRTPlanner
from hidecli.planning.rrt import ompl_available
from test_planning_helpers import maps_of  # noqa: F401

BACKENDS = ["numpy"] + (["ompl"] if ompl_available() else [])


def complex_maze():
    blocks = np.array([[c != "#" for c in row] for row in
                       ["######", "#S#G.#", "#.##.#", "#..#.#", "#....#", "######"]])
    return np.kron(blocks, np.ones((4, 4), bool))


@pytest.mark.parametrize("backend", BACKENDS)
def test_waypoints_are_free_and_lead_to_the_goal(backend):
    free = complex_maze()
    goal = (5, 13)
    start = np.array([5.5, 5.5])
    planner = RRTPlanner(RRTConfig(backend=backend, time_limit=5.0))
    rng = np.random.default_rng(0)
    m = maps_of(free, goal)
    pos = start
    for _ in range(60):
        step = planner.act(m, pos, rng=rng)
        assert np.linalg.norm(step) <= planner.config.step + 1e-6
        pos = pos + step
        assert free[tuple(np.floor(pos).astype(int))]
        if np.abs(pos - (np.array(goal) + 0.5)).max() < 1e-6:
            break
    assert np.abs(pos - (np.array(goal) + 0.5)).max() < 1e-6


@pytest.mark.parametrize("backend", BACKENDS)
def test_batched_3d_and_absolute(backend):
    rng = np.random.default_rng(1)
    free = np.ones((8, 8, 8), bool)
    free[4, :, :6] = False
    goal = (7, 1, 1)
    agents = np.array([[1.5, 1.5, 1.5], [2.2, 6.1, 0.7]])
    planner = RRTPlanner(ndim=3, backend=backend, relative=False, time_limit=5.0)
    out = planner.act(np.stack([maps_of(free, goal)] * 2), agents, rng=rng)
    assert out.shape == (2, 3)
    for p, a in zip(out, agents):
        assert free[tuple(np.floor(p).astype(int))]
        assert np.linalg.norm(p - a) == pytest.approx(2.0, abs=1e-6)


def test_numpy_backend_is_reproducible_and_unreachable_goal_stays():
    free = np.ones((10, 10), bool)
    free[:, 5] = False
    m = maps_of(free, (2, 8))
    planner = RRTPlanner(backend="numpy", max_samples=300)
    a = planner.act(m, np.array([2.5, 2.5]), rng=np.random.default_rng(3))
    assert np.allclose(a, [0.0, 0.0])  # no path: its own cell centre
    free[5, 5] = True
    b1 = planner.act(maps_of(free, (2, 8)), np.array([2.5, 2.5]), rng=np.random.default_rng(3))
    b2 = planner.act(maps_of(free, (2, 8)), np.array([2.5, 2.5]), rng=np.random.default_rng(3))
    assert np.array_equal(b1, b2)
    with pytest.raises(HideError):
        RRTConfig(backend="nope")
