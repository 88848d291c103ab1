"""The fast planner update's own code paths give exactly what the plain versions give.

* ``propagate`` with a step ``hint`` (maps reordered into chunks, later fixed-point checks) and
  ``propagate_at`` (the backward starting from given cells, skipping ahead to each path's first move)
  equal ``propagate`` / the plain-autograd reference, values and gradients;
* ``propagate_values`` (no history, with step estimates) equals the reference's values;
* ``Planner.select`` (float masks) picks the cell of the plain boolean rule, ties and fallback included;
* ``unique_pairs`` keeps pairs apart that differ in a single bit;
* ``initial_values`` thresholds the goal channel at > 0.5.
"""

import numpy as np
import pytest
import torch

from hidecli.planning import mvprop
from hidecli.planning.planner import Planner, PlannerConfig, agent_cells, unflatten, unique_pairs
from hidecli.planning.window import distances2


def _batch(rng, N, shape, ties: bool):
    free = rng.random((N, *shape)) > 0.3
    if ties:  # binary p -> many exactly equal values
        logp = torch.from_numpy(np.where(free, np.log(0.75), np.log(0.25)).astype(np.float32))
    else:
        logp = torch.rand(N, *shape) * -2
    goal = torch.zeros(N, *shape).view(N, -1)
    goal[torch.arange(N), torch.from_numpy(rng.integers(0, goal.shape[1], N))] = 1
    return logp.requires_grad_(True), goal.view(N, *shape)


@pytest.mark.parametrize("shape", [(13, 11), (5, 6, 7)])
@pytest.mark.parametrize("converge", [False, True])
@pytest.mark.parametrize("ties", [False, True])
def test_hint_and_propagate_at_equal_the_reference(shape, converge, ties, monkeypatch):
    monkeypatch.setattr(mvprop, "_CHUNK_FLOATS", 800)  # several chunks, stopping at different steps
    rng = np.random.default_rng(7 + len(shape) + 2 * converge + 4 * ties)
    N, K = 23, 9
    logp, goal = _batch(rng, N, shape, ties)
    w_plain = mvprop.propagate(logp, goal, K, converge=converge)
    w_vals, est = mvprop.propagate_values(logp, goal, K, converge=converge)
    assert torch.equal(w_vals, w_plain) and est.shape == (N,)
    steps = mvprop.count_iterations(logp, goal, K, converge=converge)
    assert torch.equal(w_plain, mvprop.propagate_reference(logp, goal, steps))
    M = int(np.prod(shape))
    at = torch.from_numpy(rng.integers(0, N * M, 60))  # some cells several times
    up = torch.randn(60)
    (g_ref,) = torch.autograd.grad(mvprop.propagate_reference(logp, goal, steps).reshape(-1)[at], logp, up)
    for hint in (None, est, torch.from_numpy(rng.integers(0, 3 * K, N)), torch.zeros(N, dtype=torch.long)):
        w = mvprop.propagate(logp, goal, K, converge=converge, hint=hint)
        assert torch.equal(w, w_plain)
        (g,) = torch.autograd.grad(w.reshape(-1)[at], logp, up)
        assert torch.allclose(g, g_ref, rtol=1e-5, atol=1e-5)
        w2, w_at = mvprop.propagate_at(logp, goal, at, K, converge=converge, hint=hint)
        assert torch.equal(w2, w_plain) and torch.equal(w_at, w_plain.reshape(-1)[at])
        assert not w2.requires_grad
        (g2,) = torch.autograd.grad(w_at, logp, up)
        assert torch.allclose(g2, g_ref, rtol=1e-5, atol=1e-5)


def test_history_longer_than_one_block_keeps_gradients():
    """Past one history block (36 steps) the backward follows every path from the last step."""
    rng = np.random.default_rng(3)
    free = np.ones((4, 60, 3), bool)
    logp = torch.from_numpy(np.where(free, np.log(0.8), np.log(0.1)).astype(np.float32)).requires_grad_(True)
    goal = torch.zeros(4, 60, 3)
    goal[:, 0, 1] = 1
    at = torch.from_numpy(rng.integers(0, 4 * 180, 12))
    w, w_at = mvprop.propagate_at(logp, goal, at, 10, converge=True)
    steps = mvprop.count_iterations(logp, goal, 10, converge=True)
    assert steps > 36
    (g,) = torch.autograd.grad(w_at.sum(), logp)
    (g_ref,) = torch.autograd.grad(mvprop.propagate_reference(logp, goal, steps).reshape(-1)[at].sum(), logp)
    assert torch.allclose(g, g_ref, atol=1e-6)


def _select_plain(w_pairs, free_pairs, inverse, win, agent):
    """The boolean-mask selection rule (the planner module's docstring), written plainly."""
    box = win.box
    shape = tuple(w_pairs.shape[1:])
    idx = inverse.unsqueeze(1) * w_pairs[0].numel() + box.flat
    w = torch.take(w_pairs, idx)
    mask = win.scores >= 0 if win.scores is not None else win.mask
    cand = mask & (torch.take(free_pairs, idx) > 0.5)
    none = ~cand.any(dim=1)
    own, _ = box.local(agent_cells(agent, shape))
    own_m = torch.zeros_like(cand)
    own_m[torch.arange(cand.shape[0]), own] = True
    cand = torch.where(none.unsqueeze(1), own_m, cand)
    score = torch.where(cand, w, torch.full((), float("-inf")))
    tie = cand & (score == score.max(dim=1, keepdim=True).values)
    d2 = torch.where(tie, distances2(agent, box), torch.full((), float("inf")))
    return box.origin + unflatten(d2.argmin(dim=1), box.size)


@pytest.mark.parametrize("window", ["learned", "3"])
def test_select_is_the_plain_rule(window):
    rng = np.random.default_rng(11)
    torch.manual_seed(1)
    planner = Planner(PlannerConfig(window=window))
    N, B, shape = 6, 300, (12, 10)
    w = torch.from_numpy(rng.integers(-4, 1, (N, *shape)).astype(np.float32))  # many equal values
    w[w == -4] = float("-inf")                                               # unreached cells tie too
    free = torch.from_numpy((rng.random((N, *shape)) > 0.4).astype(np.float32))
    free[0] = 0.0                                                            # no free cell: fallback
    inverse = torch.from_numpy(rng.integers(0, N, B))
    agent = torch.from_numpy(rng.random((B, 2)) * np.array(shape)).float()
    agent[:20] = torch.floor(agent[:20]) + 0.5                               # equidistant ties
    win = planner.window(w, inverse, agent)
    assert torch.equal(planner.select(w, free, inverse, win, agent), _select_plain(w, free, inverse, win, agent))


def test_unique_pairs_is_exact():
    rng = np.random.default_rng(0)
    maps = torch.from_numpy((rng.random((5, 2, 9, 9)) > 0.5).astype(np.float32))
    batch = maps[torch.tensor([0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0])].clone()
    batch[10, 0, 4, 4] = 1.0 - batch[10, 0, 4, 4]          # one cell differs from pair 0
    reps, inverse = unique_pairs(batch)
    assert reps.numel() == 6
    assert torch.equal(inverse[:5], inverse[5:10]) and len(set(inverse[:5].tolist())) == 5
    assert int(inverse[10]) not in inverse[:10].tolist()
    assert torch.equal(batch[reps[inverse]], batch)


def test_initial_values_threshold():
    goal = torch.tensor([[0.0, 0.5, 0.51, 1.0, 2.0, -1.0]])
    w0 = mvprop.initial_values(goal)
    inf = float("inf")
    assert torch.equal(w0, torch.tensor([[-inf, -inf, 0.0, 0.0, 0.0, -inf]]))
