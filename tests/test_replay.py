"""Replay buffers: HER relabelling, hindsight actions, penalties, sizes, ring wrap-around, checkpoints."""

import numpy as np
import pytest

from hidecli.training.replay import ControllerReplay, PlannerReplay, Ring, _future_indices


def _controller_window(buf, positions, target, rng):
    """Steps between consecutive world positions (obs = the step index, action = -index)."""
    for t in range(len(positions) - 1):
        buf.add_step(np.full(3, t, np.float32), np.full(2, -t, np.float32), np.full(3, t + 1, np.float32),
                     positions[t], positions[t + 1])
    return buf.close_window(target, rng)


def test_controller_her_rewards_refer_to_each_transitions_own_goal():
    rng = np.random.default_rng(0)
    buf = ControllerReplay(3, 2, 2, threshold=0.5, episodes=2, max_steps=10, window=5, her_goals=2)
    pos = [np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([2.0, 0.0]), np.array([3.0, 0.0])]
    target = np.array([2.1, 0.0])  # reached by the second step's s'
    n = _controller_window(buf, pos, target, rng)
    assert n == 3 * (1 + 2)
    tr = buf.trans.data
    steps = tr["step"][:n]
    goals = tr["goal"][:n]
    # first 3 rows: the original transitions, goal = the subgoal target, reward tested on s'
    assert np.all(goals[:3] == target)
    assert list(tr["reward"][:3]) == [-1.0, 0.0, -1.0]
    assert list(tr["done"][:3]) == [0.0, 1.0, 0.0]
    # HER rows: goal = a position achieved at or after the transition's own step (FUTURE)
    for row in range(3, n):
        t = int(steps[row])
        achieved_later = [pos[j + 1] for j in range(t, 3)]
        assert any(np.array_equal(goals[row], a) for a in achieved_later)
        # reward 0 exactly when this transition's own s' achieves the relabelled goal
        hit = np.max(np.abs(pos[t + 1] - goals[row])) < 0.5
        assert tr["reward"][row] == (0.0 if hit else -1.0) and tr["done"][row] == float(hit)


def test_controller_sample_gives_relative_goals_for_s_and_s_next():
    rng = np.random.default_rng(1)
    buf = ControllerReplay(3, 2, 2, threshold=0.5, episodes=2, max_steps=10, window=5, her_goals=0)
    pos = [np.array([0.0, 0.0]), np.array([1.0, 2.0])]
    _controller_window(buf, pos, np.array([5.0, 5.0]), rng)
    b = buf.sample(4, rng)
    assert np.allclose(b["goal"], [5.0, 5.0])  # target - pos(s)
    assert np.allclose(b["next_goal"], [4.0, 3.0])  # the same world target, relative to s'
    assert np.allclose(b["obs"], 0.0) and np.allclose(b["next_obs"], 1.0)
    assert b["obs"].dtype == np.float32 and b["goal"].dtype == np.float32


def test_future_indices_stay_in_the_future():
    rng = np.random.default_rng(2)
    j = _future_indices(7, 2, "future", rng)
    assert np.all(j >= np.arange(7)[:, None]) and np.all(j <= 6)
    jf = _future_indices(7, 2, "future-final", rng)
    assert np.all(jf[:, 1] == 6)


def test_controller_buffer_holds_500_episodes():
    buf = ControllerReplay(7, 2, 2, threshold=0.5, episodes=500, max_steps=400, window=40, her_goals=2)
    assert buf.steps.capacity == 500 * 400 + 40
    assert buf.trans.capacity == 500 * 400 * 3
    # steps are stored once: observations are not copied per HER transition
    assert buf.trans.nbytes() < buf.steps.nbytes()


def test_ring_wraps_around_and_never_refers_to_overwritten_steps():
    rng = np.random.default_rng(3)
    buf = ControllerReplay(3, 2, 2, threshold=0.5, episodes=2, max_steps=6, window=3, her_goals=2)
    for w in range(20):  # 20 windows of 3 steps; the steps ring holds 15, transitions 36
        base = float(w * 10)
        pos = [np.array([base + t, 0.0]) for t in range(4)]
        _controller_window(buf, pos, pos[-1], rng)
    assert buf.trans.size == buf.trans.capacity == 36
    assert buf.steps.total == 60 and buf.steps.size == 15
    # the newest transitions survive, the oldest are gone
    ids = buf.trans.data["step"]
    assert ids.min() >= buf.steps.total - buf.steps.capacity
    assert ids.max() == 59
    b = buf.sample(256, rng)  # would raise on a stale reference
    assert np.all(b["obs"] >= 0)


def test_ring_state_round_trip():
    r = Ring(5, {"x": ((2,), np.float32), "i": ((), np.int64)})
    r.add(x=np.ones((7, 2), np.float32) * np.arange(7)[:, None], i=np.arange(7))
    t, m = r.state("r")
    r2 = Ring(5, {"x": ((2,), np.float32), "i": ((), np.int64)})
    r2.load_state("r", t, m)
    assert (r2.ptr, r2.size, r2.total) == (2, 5, 7)
    assert np.array_equal(r2.data["i"], r.data["i"])


def _planner(her_goals=2, episodes=4):
    return PlannerReplay((8, 8), 2, threshold=1.0, penalty=-40.0, episodes=episodes, max_attempts=5,
                         her_goals=her_goals)


def test_planner_hindsight_action_and_penalty():
    rng = np.random.default_rng(4)
    buf = _planner(her_goals=0)
    mid = buf.add_map(np.ones((8, 8)))
    goal = np.array([7.5, 7.5])
    # attempt 1: tested and missed -> penalty with the proposed action, then the hindsight action
    buf.add_attempt(mid, [1.5, 1.5], [2.0, 0.0], [2.5, 1.5], [1.5, 1.5], [2.5, 1.5], goal, goal,
                    reached=False, tested=True)
    d = {k: v[: buf.trans.size] for k, v in buf.trans.data.items()}
    assert buf.trans.size == 2
    assert np.allclose(d["action"][0], [2.0, 0.0]) and d["reward"][0] == -40.0 and d["done"][0] == 1.0
    assert np.allclose(d["action"][1], [1.0, 0.0])  # what was achieved: s' - s, in map cells
    assert d["reward"][1] == -1.0 and d["done"][1] == 0.0
    # attempt 2: reached (not tested): the proposed action is kept, no penalty; it reaches the goal
    buf.add_attempt(mid, [2.5, 1.5], [5.0, 6.0], [7.5, 7.5], [2.5, 1.5], [7.5, 7.5], goal, goal,
                    reached=True, tested=False)
    assert buf.trans.size == 3
    assert np.allclose(buf.trans.data["action"][2], [5.0, 6.0])
    assert buf.trans.data["reward"][2] == 0.0 and buf.trans.data["done"][2] == 1.0
    # a tested subgoal that was reached is not penalised
    buf.add_attempt(mid, [2.5, 1.5], [1.0, 0.0], [3.5, 1.5], [2.5, 1.5], [3.5, 1.5], goal, goal,
                    reached=True, tested=True)
    assert buf.trans.size == 4 and buf.trans.data["reward"][3] == -1.0
    assert buf.close_episode(rng) == 0


def test_planner_her_over_the_episode_and_maps_stored_once():
    rng = np.random.default_rng(5)
    buf = _planner(her_goals=2)
    occ = np.ones((8, 8))
    occ[3, 3] = 0
    mid = buf.add_map(occ)
    assert buf.add_map(occ.copy()) == mid and len(buf.maps) == 1
    path = [np.array([0.5 + t, 0.5]) for t in range(4)]
    goal = np.array([7.5, 7.5])
    for t in range(3):
        buf.add_attempt(mid, path[t], path[t + 1] - path[t], path[t + 1], path[t], path[t + 1], goal, goal,
                        reached=True, tested=False)
    assert buf.close_episode(rng) == 6
    d = {k: v[: buf.trans.size] for k, v in buf.trans.data.items()}
    her = slice(3, 9)
    for row in range(3, 9):
        t = (row - 3) // 2
        g = d["goal"][row]
        assert any(np.allclose(g, path[j + 1]) for j in range(t, 3))  # a future achieved position
        hit = np.max(np.abs(path[t + 1] - g)) < 1.0
        assert d["reward"][row] == (0.0 if hit else -1.0)
    assert np.all(d["map_id"][her] == mid)
    b = buf.sample(32, rng)
    assert b["maps"].shape == (1, 8, 8) and np.all(b["map_index"] == 0)
    assert b["pairs"].shape[1] == 3 and b["pair_index"].max() < len(b["pairs"])
    # equal pair ids mean equal (map, goal cell)
    for i in range(32):
        p = b["pairs"][b["pair_index"][i]]
        assert p[0] == b["map_index"][i] and np.array_equal(p[1:], b["goal_cell"][i])


def test_planner_buffer_size_and_state_round_trip():
    buf = PlannerReplay((24, 24), 2, threshold=1.0, penalty=-40.0, episodes=500, max_attempts=40, her_goals=2)
    assert buf.trans.capacity == 500 * 40 * 4  # hindsight + penalty + 2 HER per attempt
    assert buf.trans.nbytes() < 12e6  # no map per transition
    rng = np.random.default_rng(6)
    small = _planner()
    mid = small.add_map(np.ones((8, 8)))
    small.add_attempt(mid, [1, 1], [1, 0], [2, 1], [1, 1], [2, 1], [7, 7], [7, 7], reached=False, tested=True)
    small.close_episode(rng)
    t, m = small.state()
    other = _planner()
    other.load_state(t, m)
    assert other.trans.size == small.trans.size and len(other.maps) == 1
    assert other.add_map(np.ones((8, 8))) == mid


def test_planner_rejects_wrong_map_shape():
    with pytest.raises(ValueError):
        _planner().add_map(np.ones((4, 4)))
