"""DDPG for the controller: target copies, clamped targets, learning a toy task, state round trip."""

import numpy as np
import pytest
import torch

from hidecli.control import Controller, ControllerConfig
from hidecli.training.ddpg import DDPG




def _ddpg(**kw):
    torch.manual_seed(0)
    return DDPG(Controller(ControllerConfig(3, 1, [-1.0], [1.0], subgoal_dim=1, horizon=10)), **kw)


def _batch(rng, n=256):
    obs = rng.normal(size=(n, 3)).astype(np.float32)
    goal = rng.normal(size=(n, 1)).astype(np.float32)
    act = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    done = (np.abs(act[:, 0] - goal[:, 0]) < 0.3).astype(np.float32)  # toy: the action must match the goal
    return {"obs": obs, "goal": goal, "action": act, "reward": done - 1.0, "next_obs": obs, "next_goal": goal,
            "done": done}


def test_targets_start_as_copies_and_follow_softly():
    d = _ddpg(tau=0.5)
    for p, q in zip(d.controller.parameters(), d.target.parameters()):
        assert torch.equal(p, q)
    before = [p.clone() for p in d.target.parameters()]
    d.update(_batch(np.random.default_rng(0)))
    for b, t, o in zip(before, d.target.parameters(), d.controller.parameters()):
        assert torch.allclose(t, 0.5 * b + 0.5 * o, atol=1e-6)


def test_critic_target_is_clamped_to_minus_h_zero():
    d = _ddpg()
    b = _batch(np.random.default_rng(1))
    b["reward"] = np.full_like(b["reward"], -50.0)  # far below -H
    b["done"] = np.zeros_like(b["done"])
    for _ in range(100):
        d.update(b)
    q = d.controller.q_value(b["obs"], b["goal"], b["action"])
    assert q.min() > -10.0 - 1e-3 and q.mean() < -8.0


def test_ddpg_learns_a_toy_goal_reaching_task():
    d = _ddpg()
    rng = np.random.default_rng(2)
    for _ in range(300):
        d.update(_batch(rng))
    d.controller.refresh()
    g = np.linspace(-0.8, 0.8, 9, dtype=np.float32)[:, None]
    a = d.controller.act(np.zeros((9, 3)), g)
    assert np.mean(np.abs(a - g) < 0.3) >= 0.75


def test_state_round_trip_restores_optimisers_and_targets():
    d = _ddpg()
    rng = np.random.default_rng(3)
    for _ in range(5):
        d.update(_batch(rng))
    t, m = d.state()
    e = _ddpg()
    e.controller.load_tensors(d.controller.tensors())
    e.load_state(t, m)
    b = _batch(np.random.default_rng(4))
    d.update(b)
    e.update(b)
    for p, q in zip(d.controller.parameters(), e.controller.parameters()):
        assert torch.equal(p, q)
    assert e.updates == d.updates == 6
