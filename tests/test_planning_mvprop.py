"""Value propagation: fast == reference (values and gradients), BFS ordering, no saturation."""

import numpy as np
import pytest
import torch

from hidecli.planning import mvprop
from test_planning_helpers import bfs8, dfs_maze, lanes, random_grid  # noqa: F401

LOG_FREE, LOG_WALL = float(np.log(0.8)), -1e4


def fixed_logp(free: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.where(free, LOG_FREE, LOG_WALL).astype(np.float32))


def goal_map(shape, goal) -> torch.Tensor:
    g = torch.zeros(shape)
    g[tuple(goal)] = 1.0
    return g


def assert_orders_by_distance(w: np.ndarray, dist: np.ndarray):
    """Smaller 8-connected BFS distance <=> strictly larger value; equal distance, equal value."""
    reach = dist >= 0
    d, v = dist[reach], w[reach]
    order = np.argsort(d, kind="stable")
    d, v = d[order], v[order]
    for k in range(d.max() + 1):
        vals = v[d == k]
        assert vals.max() == vals.min(), f"distance {k}: values differ"
    per_d = np.array([v[d == k][0] for k in range(d.max() + 1)])
    assert np.all(np.diff(per_d) < 0), "values must strictly decrease with distance"
    assert np.isfinite(per_d).all()


@pytest.mark.parametrize("seed", range(4))
def test_bfs_ordering_on_random_mazes(seed):
    rng = np.random.default_rng(seed)
    free = dfs_maze(rng, 8) if seed % 2 == 0 else random_grid(rng, (23, 29), 0.3)
    cells = np.argwhere(free)
    goal = tuple(cells[rng.integers(len(cells))])
    logp = fixed_logp(free)[None]
    w = mvprop.propagate(logp, goal_map(free.shape, goal)[None], 35, converge=True)[0].numpy()
    dist = bfs8(free, goal)
    assert dist.max() > 35 or seed % 2 == 1  # DFS mazes are longer than K: converge must carry on
    assert_orders_by_distance(w, dist)
    # unreachable free cells and walls rank below every reachable cell
    assert w[dist < 0].max() < w[dist >= 0].min()


def test_no_saturation_on_a_big_corridor_map():
    free = lanes(200)
    goal = (1, 1)
    dist = bfs8(free, goal)
    assert dist.max() > 500
    logp = fixed_logp(free)[None]
    g = goal_map(free.shape, goal)[None]
    w = mvprop.propagate(logp, g, 35, converge=True)[0].numpy()
    assert_orders_by_distance(w, dist)
    # the authors' linear-domain formulation is flat there (fault 6): every far cell within a few
    # float32 ulps of -1, so its arg-max cannot tell the way to the goal
    torch.set_flush_denormal(True)  # the linear domain underflows into (slow) denormals
    try:
        v = mvprop.propagate_linear_reference(logp.exp(), g, 120)[0].numpy()
    finally:
        torch.set_flush_denormal(False)
    far = (dist > 100) & (dist < 120)
    assert far.any() and np.ptp(v[far]) < 1e-6 and v[far].max() < -0.9999998


def test_k_steps_without_converge_matches_authors_update():
    """With converge=False it is the authors' K-step MVProp: exp(w) - 1 equals their v."""
    rng = np.random.default_rng(3)
    free = random_grid(rng, (16, 16), 0.25)
    goal = tuple(np.argwhere(free)[0])
    p = torch.from_numpy(np.where(free, 0.9, 0.05).astype(np.float32))[None]
    g = goal_map(free.shape, goal)[None]
    w = mvprop.propagate(p.log(), g, 10, converge=False)
    v = mvprop.propagate_linear_reference(p, g, 10)
    assert torch.allclose(torch.exp(w) - 1, v, atol=1e-6)
    assert torch.isinf(w).any()  # cells more than 10 steps away are not reached in 10 steps


def _batch(rng, N, shape, ties: bool):
    free = rng.random((N, *shape)) > 0.3
    if ties:  # binary p -> many exactly equal values
        logp = torch.from_numpy(np.where(free, np.log(0.75), np.log(0.25)).astype(np.float32))
        logp.requires_grad_(True)
    else:
        logp = (torch.rand(N, *shape) * -2).requires_grad_(True)
    goal = torch.zeros(N, *shape).view(N, -1)
    goal[torch.arange(N), torch.from_numpy(rng.integers(0, goal.shape[1], N))] = 1
    return logp, goal.view(N, *shape)


@pytest.mark.parametrize("shape", [(13, 11), (5, 6, 7)])
@pytest.mark.parametrize("converge", [False, True])
@pytest.mark.parametrize("ties", [False, True])
def test_fast_equals_reference(shape, converge, ties, monkeypatch):
    monkeypatch.setattr(mvprop, "_CHUNK_FLOATS", 800)  # several chunks, stopping at different steps
    rng = np.random.default_rng(len(shape) + 2 * converge + 4 * ties)
    logp, goal = _batch(rng, 23, shape, ties)
    K = 9
    w = mvprop.propagate(logp, goal, K, converge=converge)
    steps = mvprop.count_iterations(logp, goal, K, converge=converge)
    w_ref = mvprop.propagate_reference(logp, goal, steps)
    assert torch.equal(w, w_ref)
    # sparse upstream gradient (a few cells, like the TD loss) and a dense one
    for density in (0.02, 1.0):
        mask = torch.from_numpy(rng.random(w.shape) < density) & torch.isfinite(w)
        up = torch.where(mask, torch.randn(w.shape), torch.zeros(()))
        (g_fast,) = torch.autograd.grad(mvprop.propagate(logp, goal, K, converge=converge), logp, up)
        (g_ref,) = torch.autograd.grad(mvprop.propagate_reference(logp, goal, steps), logp, up)
        assert torch.allclose(g_fast, g_ref, rtol=1e-5, atol=1e-5)


def test_workspace_is_reused_and_two_graphs_can_coexist():
    rng = np.random.default_rng(0)
    logp, goal = _batch(rng, 4, (9, 9), False)
    a = mvprop.propagate(logp, goal, 6)
    b = mvprop.propagate(logp * 2, goal, 6)  # a second pending graph must not clobber the first
    (ga,) = torch.autograd.grad(a.exp().sum(), logp, retain_graph=False)
    (gb,) = torch.autograd.grad(b.exp().sum(), logp)
    (ra,) = torch.autograd.grad(mvprop.propagate_reference(logp, goal, 6).exp().sum(), logp)
    (rb,) = torch.autograd.grad(mvprop.propagate_reference(logp * 2, goal, 6).exp().sum(), logp)
    assert torch.allclose(ga, ra, atol=1e-6) and torch.allclose(gb, rb, atol=1e-6)


def test_prior_sets_p_exactly():
    net = mvprop.PropagationNet(2).set_prior(0.8, 1e-3)
    occ = torch.from_numpy(random_grid(np.random.default_rng(1), (10, 12)).astype(np.float32))[None]
    p = net(occ).exp()
    assert torch.allclose(p[occ > 0.5], torch.tensor(0.8), atol=1e-5)
    assert torch.allclose(p[occ < 0.5], torch.tensor(1e-3), rtol=1e-3)
