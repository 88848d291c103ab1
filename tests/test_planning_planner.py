"""The planner policy: subgoal rules, ablation options, config and state dict, big maps."""

import numpy as np
import pytest
import torch

from hidecli.errors import HideError
from hidecli.planning import Planner, PlannerConfig
from test_planning_helpers import bfs8, dfs_maze, lanes, maps_of, random_grid  # noqa: F401


def prior_planner(p_wall=1e-30, **kw) -> Planner:
    """A planner whose p is set by hand (free 0.8; walls so costly no path crosses them)."""
    torch.manual_seed(0)
    planner = Planner(PlannerConfig(**kw))
    planner.prop.set_prior(0.8, p_wall)
    return planner


def _random_case(rng, n=32, size=20):
    maps, agents, frees = [], [], []
    for _ in range(n):
        free = random_grid(rng, (size, size), 0.3)
        cells = np.argwhere(free)
        maps.append(maps_of(free, cells[rng.integers(len(cells))]))
        agents.append(cells[rng.integers(len(cells))] + rng.random(2))
        frees.append(free)
    return np.stack(maps), np.array(agents), frees


@pytest.mark.parametrize("window", ["learned", "3", "5", "9"])
def test_subgoal_is_a_free_cell_centre(window):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    planner = Planner(PlannerConfig(window=window))  # random initial weights
    maps, agent, frees = _random_case(rng)
    sub = planner.act(maps, agent)
    target = agent + sub
    assert np.allclose(target % 1, 0.5, atol=1e-5)
    for t, free in zip(target, frees):
        assert free[tuple(np.floor(t).astype(int))]


def test_relative_and_absolute_subgoals():
    rng = np.random.default_rng(1)
    maps, agent, _ = _random_case(rng, 16)
    rel = prior_planner(relative=True)
    ab = prior_planner(relative=False)
    ab.load_state_dict(rel.state_dict())
    r, a = rel.act(maps, agent), ab.act(maps, agent)
    assert np.allclose(agent + r, a, atol=1e-5)
    assert np.allclose(a % 1, 0.5)
    # single, unbatched call
    assert np.allclose(rel.act(maps[0], agent[0]), r[0])


@pytest.mark.parametrize("size", [3, 5, 9])
def test_fixed_windows_restrict_the_argmax(size):
    free = np.ones((30, 30), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    goal = (28, 28)
    planner = prior_planner(window=str(size))
    agent = np.array([[5.3, 5.6], [14.5, 6.2]])
    plan = planner.plan(np.stack([maps_of(free, goal)] * 2), agent)
    cells = plan.cell.numpy()
    cheb = np.abs(cells - np.floor(agent)).max(1)
    assert np.all(cheb == size // 2)  # as far as the window lets it go towards the goal
    assert plan.window.sum(dim=(1, 2)).tolist() == [size * size] * 2


def test_goal_inside_the_window_is_chosen_and_ties_are_deterministic():
    free = np.ones((12, 12), bool)
    planner = prior_planner(window="5")
    plan = planner.plan(maps_of(free, (6, 7))[None], np.array([[5.5, 5.5]]))
    assert plan.cell[0].tolist() == [6, 7]
    # with no information (goal unreachable: walled in) the planner stays in its own cell
    free2 = np.ones((12, 12), bool)
    free2[8:11, 8:11] = False
    free2[9, 9] = True
    plan = planner.plan(maps_of(free2, (9, 9))[None], np.array([[2.2, 3.7]]))
    a = planner.plan(maps_of(free2, (9, 9))[None], np.array([[2.2, 3.7]]))
    assert plan.cell.tolist() == a.cell.tolist()


def test_far_from_the_goal_on_a_big_map_subgoals_lead_the_way():
    """200 x 200 lanes, agent > 500 cells from the goal: no saturation, no corner, no wall."""
    free = lanes(200)
    goal = (1, 1)
    dist = bfs8(free, goal)
    planner = prior_planner(window="learned")
    far = np.argwhere(dist > 500)
    agent = far[np.random.default_rng(0).integers(len(far), size=4)] + 0.5
    plan = planner.plan(np.stack([maps_of(free, goal)] * 4), agent)
    for a, c in zip(agent, plan.cell.numpy()):
        assert free[tuple(c)]
        assert dist[tuple(c)] < dist[tuple(np.floor(a).astype(int))]
        assert tuple(c) != (0, 0)


def test_follows_a_maze_to_its_goal():
    rng = np.random.default_rng(4)
    free = dfs_maze(rng, 7)
    cells = np.argwhere(free)
    goal, start = tuple(cells[0]), cells[-1] + 0.5
    planner = prior_planner(window="learned")
    pos, m = start, maps_of(free, goal)
    for _ in range(200):
        if tuple(np.floor(pos).astype(int)) == goal:
            break
        pos = pos + planner.act(m, pos)
    assert tuple(np.floor(pos).astype(int)) == goal


def test_config_dict_round_trip_and_state_dict_is_plain_tensors():
    cfg = PlannerConfig(ndim=2, window="9", relative=False, horizon=25)
    d = cfg.to_dict()
    assert PlannerConfig.from_dict(d) == cfg
    assert d["window_crop"] == 3
    with pytest.raises(HideError):
        PlannerConfig.from_dict({**d, "bogus": 1})
    with pytest.raises(HideError):
        PlannerConfig(window="7")
    torch.manual_seed(3)
    a = Planner(PlannerConfig())
    sd = a.state_dict()
    assert all(isinstance(v, torch.Tensor) for v in sd.values())
    b = Planner(PlannerConfig.from_dict(a.config.to_dict()))
    b.load_state_dict(sd)
    rng = np.random.default_rng(2)
    maps, agent, _ = _random_case(rng, 8)
    assert np.array_equal(a.act(maps, agent), b.act(maps, agent))


def test_exploration_noise_stays_in_the_map():
    rng = np.random.default_rng(3)
    maps, agent, _ = _random_case(rng, 64)
    planner = prior_planner()
    g = np.random.default_rng(0)
    sub = planner.act(maps, agent, explore_noise=0.5, rng=g, random_prob=0.3)
    pts = agent + sub
    assert np.all(pts >= -1e-9) and np.all(pts < 20)
    assert not np.allclose(sub, planner.act(maps, agent))


def test_pair_ids_give_the_same_plan():
    rng = np.random.default_rng(7)
    maps, agent, _ = _random_case(rng, 8)
    maps = np.concatenate([maps, maps])
    agent = np.concatenate([agent, agent[::-1]])
    planner = prior_planner()
    ids = np.r_[np.arange(8), np.arange(8)]
    assert np.array_equal(planner.plan(maps, agent).cell, planner.plan(maps, agent, pair=ids).cell)
