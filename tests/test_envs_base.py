"""The shared goal-environment base (hidecli/envs/base.py), exercised through the ball and the ant."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from hidecli.envs.ant import ANT_SUCCESS_THRESHOLD, AntMazeEnv
from hidecli.envs.ball import BALL_SUCCESS_THRESHOLD, BallMazeEnv
from hidecli.envs.base import HIDDEN_Z, SUBGOAL_FRACTION, SUBGOAL_MARKER
from hidecli.envs.mazes import block_centre_xy, wall_rectangles
from hidecli.errors import EnvError
from hidecli.layouts.named import NAMED, named_layout

MAZE_NAMES = [n for n in NAMED if named_layout(n).family == "maze"]


@pytest.fixture(scope="module")
def ball():
    e = BallMazeEnv("complex-training")
    yield e
    e.close()


# ---------------------------------------------------------------------- thresholds and the goal test
def test_thresholds_are_the_single_constants():
    assert AntMazeEnv.success_threshold == ANT_SUCCESS_THRESHOLD == 1.0
    assert BallMazeEnv.success_threshold == BALL_SUCCESS_THRESHOLD == 1.0
    assert SUBGOAL_FRACTION == 0.5


def test_goal_test_fires_exactly_below_the_threshold(ball):
    g = ball.goal
    assert np.array_equal(g, [2.0, 6.0])
    at = g + [1.0, 0.0]  # exactly at the threshold: |dx| = 1.0, not < 1.0
    below = np.array([np.nextafter(3.0, 0.0), 6.0])  # |dx| just below 1.0
    assert ball.compute_reward(at, g, {}) == -1.0
    assert ball.compute_reward(below, g, {}) == 0.0
    # L∞, not L2: inside the box on both axes succeeds even though the L2 distance exceeds 1
    assert ball.compute_reward(g + [0.9, -0.9], g, {}) == 0.0
    assert ball.compute_reward(g + [0.2, -1.0], g, {}) == -1.0
    # vectorised
    batch_a = np.stack([at, below, g, g + [0.0, 5.0]])
    r = ball.compute_reward(batch_a, np.broadcast_to(g, batch_a.shape), {})
    assert r.shape == (4,) and r.tolist() == [-1.0, 0.0, 0.0, -1.0]
    assert ball.is_success(batch_a, g).tolist() == [False, True, True, False]
    assert ball.subgoal_threshold == 0.5


def test_step_success_matches_compute_reward_and_terminates(ball):
    obs, _ = ball.reset(seed=0)
    # place the ball exactly on the goal: the next step succeeds, rewards 0 and terminates
    ball.data.qpos[0:2] = ball.goal
    mujoco.mj_forward(ball.model, ball.data)
    obs, r, term, trunc, info = ball.step(np.zeros(2, np.float32))
    assert info["is_success"] and r == 0.0 and term and not trunc
    assert ball.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == r
    # just outside the box on x (1.0 + the drift of one step at rest is ~0)
    ball.reset(seed=0)
    ball.data.qpos[0:2] = ball.goal + [-1.0, 0.0]
    mujoco.mj_forward(ball.model, ball.data)
    obs, r, term, trunc, info = ball.step(np.zeros(2, np.float32))
    assert r == ball.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    assert info["is_success"] == (r == 0.0) and term == info["is_success"]


def test_continuing_task_option():
    e = BallMazeEnv("complex-training", terminate_on_success=False)
    e.reset(seed=0)
    e.data.qpos[0:2] = e.goal
    mujoco.mj_forward(e.model, e.data)
    _, r, term, _, info = e.step(np.zeros(2, np.float32))
    assert info["is_success"] and r == 0.0 and not term


def test_truncation_at_layout_max_steps():
    lay = dataclasses.replace(named_layout("complex-training"), max_steps=5)
    e = BallMazeEnv(lay)
    e.reset(seed=0)
    flags = [e.step(np.zeros(2, np.float32))[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]
    assert e.elapsed_steps == 5


# ---------------------------------------------------------------------- projection
def test_proj_cell_centres_and_round_trip(ball):
    H, W = ball.map_shape
    assert (H, W) == (24, 24)
    ii, jj = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    centres = np.stack([ii + 0.5, jj + 0.5], axis=-1)
    world = ball.proj_inv(centres)
    # map (row, col) centre -> world: x = col + 0.5 - 12, y = 12 - (row + 0.5); exact, no corner bias
    assert np.array_equal(world[..., 0], jj + 0.5 - 12.0)
    assert np.array_equal(world[..., 1], 12.0 - (ii + 0.5))
    assert np.array_equal(ball.proj(world), centres)
    rng = np.random.default_rng(0)
    x = rng.uniform(-12, 12, size=(1000, 2))
    assert np.allclose(ball.proj_inv(ball.proj(x)), x, rtol=0, atol=1e-12)
    m = rng.uniform(0, 24, size=(1000, 2))
    assert np.allclose(ball.proj(ball.proj_inv(m)), m, rtol=0, atol=1e-12)
    # displacements (the seam's relative subgoals): one map row down = one unit towards -y
    assert np.array_equal(ball.proj_inv_vec([1.0, 0.0]), [0.0, -1.0])
    assert np.array_equal(ball.proj_vec([0.0, -1.0]), [1.0, 0.0])
    # each map cell's centre lies in that cell
    for p in world.reshape(-1, 2)[::37]:
        i, j = ball.map_cell(p)
        assert np.array_equal(ball.proj(p), [i + 0.5, j + 0.5])


@pytest.mark.parametrize("name,start,goal", [
    ("simple-training", (-4, -4), (-4, 4)), ("simple-backward", (-4, 4), (-4, -4)),
    ("simple-flipped", (4, -4), (4, 4)), ("complex-training", (-6, 6), (2, 6)),
    ("complex-backward", (2, 6), (-6, 6)), ("complex-flipped", (2, -6), (-6, -6)),
])
def test_start_and_goal_world_match_the_authors(name, start, goal):
    e = BallMazeEnv(name)
    obs, _ = e.reset(seed=0)
    assert np.array_equal(obs["achieved_goal"], start)
    assert np.array_equal(obs["desired_goal"], goal)
    lay = named_layout(name)
    assert block_centre_xy(lay, *lay.goal) == tuple(float(v) for v in goal)


# ---------------------------------------------------------------------- the map
@pytest.mark.parametrize("name", MAZE_NAMES)
def test_map_of_every_named_maze_matches_its_cells(name):
    lay = named_layout(name)
    e = BallMazeEnv(name)
    obs, _ = e.reset(seed=0)
    m = obs["map"]
    assert m.dtype == np.float32 and m.shape == (3, 4 * lay.shape[0], 4 * lay.shape[1])
    assert np.array_equal(m[0], np.kron(lay.free.astype(np.float32), np.ones((4, 4), np.float32)))
    for ch, cell in ((1, lay.goal), (2, lay.start)):
        assert m[ch].sum() == 1.0
        i, j = np.argwhere(m[ch])[0]
        assert (i // 4, j // 4) == cell and (i % 4, j % 4) == (2, 2)  # the cell holding the block centre
    assert e.observation_space.contains(obs)


def test_agent_channel_follows_the_agent(ball):
    obs, _ = ball.reset(seed=0)
    for _ in range(30):
        obs, *_ = ball.step(np.array([0.0, -1.0], np.float32))
        m = obs["map"]
        assert m[2].sum() == 1.0
        assert tuple(np.argwhere(m[2])[0]) == ball.map_cell(obs["achieved_goal"])
        assert m[1].sum() == 1.0
    obs2, *_ = ball.step(np.zeros(2, np.float32))
    assert obs2["map"] is not obs["map"]  # copies: a stored observation never changes later


def test_wall_rectangles_cover_walls_exactly():
    rng = np.random.default_rng(1)
    for _ in range(50):
        free = rng.random((7, 9)) < 0.6
        cover = np.zeros(free.shape, int)
        for r0, c0, r1, c1 in wall_rectangles(free):
            cover[r0:r1 + 1, c0:c1 + 1] += 1
        assert np.array_equal(cover, (~free).astype(int))
    lay = named_layout("complex-training")
    assert len(wall_rectangles(lay.free)) < (~lay.free).sum()  # merged: 6 boxes for 24 wall blocks


# ---------------------------------------------------------------------- layouts
def test_layouts_that_do_not_fit_are_refused():
    with pytest.raises(EnvError, match=r"^ant needs a 2-D maze layout; reacher-default is a 3-D reacher layout$"):
        AntMazeEnv("reacher-default")
    with pytest.raises(EnvError, match=r"^ball needs a 2-D maze layout; arm-maze is a 2-D arm layout$"):
        BallMazeEnv("arm-maze")
    with pytest.raises(EnvError, match="ball needs a 2-D maze layout; reacher-default"):
        BallMazeEnv("reacher-default")
    with pytest.raises(EnvError, match="share one map shape"):
        BallMazeEnv([named_layout("simple-training"), named_layout("complex-training")])


def test_layout_sets_cycle_in_order_and_options_pick():
    names = ["complex-training", "complex-backward", "complex-flipped", "empty-maze"]
    e = BallMazeEnv([named_layout(n) for n in names])
    got = [e.reset(seed=k)[1]["layout"] for k in range(6)]
    assert got == names + names[:2]
    _, info = e.reset(options={"layout": 3})
    assert info["layout"] == "empty-maze" and info["layout_index"] == 3
    _, info = e.reset(options={"layout": "complex-flipped"})
    assert info["layout_index"] == 2
    assert e.reset()[1]["layout"] == names[2]  # an explicit pick does not move the cycle
    obs, info = e.reset(options={"layout": named_layout("complex-backward")})
    assert info["layout_index"] == -1 and np.array_equal(obs["desired_goal"], [-6, 6])
    with pytest.raises(EnvError, match="no layout named"):
        e.reset(options={"layout": "nope"})
    with pytest.raises(EnvError, match="out of range"):
        e.reset(options={"layout": 9})


def test_models_are_cached_by_wall_pattern():
    e = BallMazeEnv([named_layout(n) for n in ("complex-training", "complex-backward", "complex-flipped")])
    e.reset()
    m0 = e.model
    e.reset()
    assert e.model is m0  # backward: same walls, no rebuild
    e.reset()
    m2 = e.model
    assert m2 is not m0  # flipped: other walls
    e.reset()
    assert e.model is m0  # back to the first: from the cache


# ---------------------------------------------------------------------- controller observation, subgoal
def test_controller_observation_drops_global_position_batched(ball):
    obs, _ = ball.reset(seed=0)
    v = obs["observation"]
    assert np.array_equal(ball.controller_observation(v), v[2:])
    batch = np.stack([v, v + 1, v + 2])
    assert np.array_equal(ball.controller_observation(batch), batch[:, 2:])
    assert ball.controller_observation_dim == ball.observation_dim - 2


def test_set_subgoal_moves_the_marker_and_not_the_dynamics():
    def run(with_subgoal):
        e = BallMazeEnv("complex-training")
        e.reset(seed=3)
        rng = np.random.default_rng(0)
        out = []
        for k in range(20):
            if with_subgoal:
                e.set_subgoal([-6.0, 2.0 - 0.1 * k])
            out.append(e.step(rng.uniform(-1, 1, 2).astype(np.float32))[0]["observation"])
        return e, np.array(out)

    e, a = run(True)
    _, b = run(False)
    assert np.array_equal(a, b)
    mid = e.model.body_mocapid[mujoco.mj_name2id(e.model, mujoco.mjtObj.mjOBJ_BODY, SUBGOAL_MARKER)]
    assert np.allclose(e.data.mocap_pos[mid], [-6.0, 2.0 - 1.9, e.marker_height])
    assert np.allclose(e.subgoal, [-6.0, 0.1])
    e.set_subgoal(None)
    assert e.subgoal is None and e.data.mocap_pos[mid][2] == HIDDEN_Z
    with pytest.raises(EnvError):
        e.set_subgoal([1.0, 2.0, 3.0])


@pytest.mark.parametrize("agent", ["ant", "ball"])
def test_fast_model_builder_equals_the_mjcf_path(agent):
    import importlib

    from hidecli.envs.mazes import compile_mjcf
    from hidecli.layouts import load_layouts

    builder = importlib.import_module(f"hidecli.envs.{agent}").BUILDER
    for lay in [named_layout("complex-training"), named_layout("simple-training"), load_layouts("random-500")[7]]:
        fast, ref = builder.build(lay), compile_mjcf(builder.mjcf_root(lay))
        assert (fast.nq, fast.nv, fast.nu, fast.ngeom, fast.nbody) == (ref.nq, ref.nv, ref.nu, ref.ngeom, ref.nbody)
        for attr in ("geom_size", "geom_pos", "geom_friction", "geom_margin", "geom_contype", "geom_conaffinity",
                     "geom_condim", "geom_rgba", "body_mass", "dof_damping", "actuator_gear", "cam_pos"):
            assert np.array_equal(getattr(fast, attr), getattr(ref, attr)), attr
        d1, d2 = mujoco.MjData(fast), mujoco.MjData(ref)
        d1.ctrl[:] = d2.ctrl[:] = 0.5
        mujoco.mj_step(fast, d1, nstep=20)
        mujoco.mj_step(ref, d2, nstep=20)
        assert np.array_equal(d1.qpos, d2.qpos)
