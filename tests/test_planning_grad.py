"""The fast planner update gives the same loss and gradients as the plain-autograd reference."""

import numpy as np
import pytest
import torch

from hidecli.planning import Planner, PlannerConfig, PlannerLearner, mvprop
from test_planning_helpers import maps_of  # noqa: F401


def batch(rng, B, shape, pairs):
    """B transitions over `pairs` random (map, goal) pairs; some terminal, some penalties."""
    nd = len(shape)
    frees = [rng.random(shape) > 0.3 for _ in range(pairs)]
    maps, agent = [], []
    for b in range(B):
        free = frees[b % pairs]
        cells = np.argwhere(free)
        maps.append(maps_of(free, cells[(b * 7919) % len(cells)]))
        agent.append(cells[rng.integers(len(cells))] + rng.random(nd))
    agent = np.array(agent, np.float32)
    return {"maps": np.stack(maps), "agent": agent,
            "action": (np.round(rng.normal(size=(B, nd)) * 2) + 0.5 - agent % 1).astype(np.float32),
            "reward": np.where(rng.random(B) < 0.1, -40.0, -1.0).astype(np.float32),
            "next_agent": np.clip(agent + rng.normal(size=(B, nd)), 0, np.array(shape) - 1e-3).astype(np.float32),
            "done": (rng.random(B) < 0.15).astype(np.float32)}


def grads(learner, b, fast):
    learner.planner.zero_grad(set_to_none=True)
    loss, _ = learner.loss(b, fast=fast)
    loss.backward()
    return float(loss.detach()), {n: p.grad.clone() for n, p in learner.planner.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("ndim,shape,pairs,window,converge", [
    (2, (24, 24), 256, "learned", False),
    (2, (24, 24), 40, "learned", True),
    (2, (17, 13), 9, "5", True),
    (3, (7, 6, 8), 12, "learned", True),
])
def test_fast_update_has_reference_gradients(ndim, shape, pairs, window, converge, monkeypatch):
    monkeypatch.setattr(mvprop, "_CHUNK_FLOATS", 5000)  # several chunks
    rng = np.random.default_rng(ndim + pairs)
    torch.manual_seed(pairs)
    learner = PlannerLearner(Planner(PlannerConfig(ndim=ndim, window=window, converge=converge)))
    for _ in range(2):  # a target that differs from the online planner
        learner.update(batch(rng, 64, shape, pairs))
    b = batch(rng, 256, shape, pairs)
    l_fast, g_fast = grads(learner, b, True)
    l_ref, g_ref = grads(learner, b, False)
    assert abs(l_fast - l_ref) <= 1e-5 * abs(l_ref)
    assert g_fast.keys() == g_ref.keys() and len(g_ref) == len(list(learner.planner.parameters()))
    for name in g_ref:
        err = (g_fast[name] - g_ref[name]).norm() / g_ref[name].norm().clamp(min=1e-12)
        assert err < 1e-5, (name, float(err))


@pytest.mark.parametrize("all_done", [False, True])
def test_fast_update_with_pair_ids_and_terminal_batches(all_done):
    """Pair ids from the caller (as training passes them) and batches without a live transition
    (no target propagation at all) give the reference loss and gradients too."""
    rng = np.random.default_rng(5)
    torch.manual_seed(5)
    learner = PlannerLearner(Planner(PlannerConfig(window="learned", converge=True)))
    learner.update(batch(rng, 64, (14, 12), 6))
    b = batch(rng, 128, (14, 12), 6)
    if all_done:
        b["done"][:] = 1.0
    from hidecli.planning.planner import unique_pairs
    b["pair"] = unique_pairs(torch.from_numpy(b["maps"]))[1].numpy() + 100  # any equal-means-equal ids
    l_fast, g_fast = grads(learner, b, True)
    l_ref, g_ref = grads(learner, b, False)
    assert abs(l_fast - l_ref) <= 1e-5 * abs(l_ref)
    for name in g_ref:
        err = (g_fast[name] - g_ref[name]).norm() / g_ref[name].norm().clamp(min=1e-12)
        assert err < 1e-5, (name, float(err))
