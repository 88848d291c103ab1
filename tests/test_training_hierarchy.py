"""Algorithm 1's bookkeeping on the real ball: subgoal tests, penalties, hindsight actions, the seam."""

import numpy as np
import pytest
import torch

from hidecli.seeding import seed_everything
from hidecli.training.config import ControllerTrainConfig, HiDeTrainConfig
from hidecli.training.hierarchy import RandomSubgoals, build_levels, run_episode




class _FixedPlanner:
    """Always proposes the same relative subgoal (map cells); learns nothing."""

    def __init__(self, rel):
        self.rel = np.asarray(rel, dtype=np.float64)
        self.calls = 0

    def propose(self, maps, pos):
        self.calls += 1
        return np.repeat(self.rel[None], len(pos), axis=0)

    def train(self, replay, rng, updates, batch_size):
        return {}

    def state(self):
        return {"x": torch.zeros(1)}, {}

    def load_state(self, tensors, meta):
        pass


def _levels(rel, **kw):
    cfg = HiDeTrainConfig(layout="simple-training", horizon=5, planner_random_prob=0.0, planner_noise=0.0,
                          eval_every=0, **kw)
    planner = _FixedPlanner(rel)
    return build_levels(cfg, seed_everything(0), planner_factory=lambda c, e: planner), planner


def test_missed_tested_subgoals_are_penalised_with_the_proposed_action():
    lv, _ = _levels([-8.0, 0.0], subgoal_test_prob=1.0)  # 2 blocks up from the start: inside a wall
    noises = []
    act = lv.controller.act
    lv.controller.act = lambda o, g, noise=0.0, rng=None, random_prob=0.0: (noises.append((noise, random_prob)),
                                                                           act(o, g, noise, rng, random_prob))[1]
    ep = run_episode(lv, lv.env, train=True)
    assert noises and set(noises) == {(0.0, 0.0)}  # a tested subgoal: the controller acts greedily
    assert ep.attempts == 5 and ep.reached == 0 and ep.penalties == 5
    d = {k: v[: lv.planner_replay.trans.size] for k, v in lv.planner_replay.trans.data.items()}
    pen = d["reward"] == -5.0  # the penalty is -H
    assert pen.sum() == 5 and np.all(d["done"][pen] == 1.0)
    assert np.allclose(d["action"][pen], [-8.0, 0.0])  # the penalty keeps the proposed subgoal
    hind = np.flatnonzero(~pen)[:5]  # then the hindsight actions: what the controller achieved
    assert np.allclose(d["action"][hind], d["next_pos"][hind] - d["pos"][hind], atol=1e-5)
    assert not np.allclose(d["action"][hind], [-8.0, 0.0])


def test_untested_subgoals_are_not_penalised_and_the_seam_is_in_map_cells():
    lv, _ = _levels([0.0, 1.0], subgoal_test_prob=0.0)  # one cell to the right = +1 world unit in x
    noises = []
    act = lv.controller.act
    lv.controller.act = lambda o, g, noise=0.0, rng=None, random_prob=0.0: (noises.append((noise, random_prob)),
                                                                           act(o, g, noise, rng, random_prob))[1]
    env = lv.env
    obs, _ = env.reset(seed=3)
    pos = obs["achieved_goal"]
    target = env.proj_inv(env.proj(pos) + np.array([0.0, 1.0]))
    assert np.allclose(target - pos, [1.0, 0.0])  # 1 map cell = 1 world unit, columns go along +x
    ep = run_episode(lv, lv.env, train=True)
    assert ep.penalties == 0 and set(noises) == {(0.1, 0.2)}  # untested: exploration noise 0.1
    assert not np.any(lv.planner_replay.trans.data["reward"][: lv.planner_replay.trans.size] == -5.0)


def test_random_subgoals_stay_in_free_cells_away_from_walls():
    cfg = ControllerTrainConfig(eval_every=0)
    lv = build_levels(cfg, seed_everything(1))
    env = lv.env
    obs, _ = env.reset(seed=0)
    prop = RandomSubgoals(4.0, margin=1)
    safe = prop.safe_cells(obs["map"][0])
    assert not safe[:5].any() and not safe[-5:].any() and safe[5:-5, 5:-5].all()  # 4-cell fence + margin
    rng = np.random.default_rng(0)
    for _ in range(200):
        rel = prop.propose(env, obs, rng)
        cell = np.floor(env.proj(obs["achieved_goal"]) + rel).astype(int)
        assert safe[tuple(cell)] and np.all(np.abs(env.proj_inv_vec(rel)) <= 4.0)
