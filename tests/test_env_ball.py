"""hide/BallMaze-v0: a ball built from dm_control's PointMass that rolls through a maze."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hidecli  # noqa: F401
from hidecli.envs.ball import BALL_FRAME_SKIP, BALL_RADIUS, BallMazeEnv


@pytest.mark.filterwarnings("ignore:.*Box observation space m:UserWarning")
def test_check_env_passes():
    e = BallMazeEnv("complex-training")
    check_env(e, skip_render_check=True)
    e.close()


def test_registered_id_and_model():
    e = gym.make("hide/BallMaze-v0")
    obs, _ = e.reset(seed=0)
    u = e.unwrapped
    assert u.model.opt.timestep == 0.02 and u.frame_skip == BALL_FRAME_SKIP == 5
    assert u.model.nu == 2 and e.action_space.shape == (2,) and np.all(e.action_space.high == 1.0)
    assert obs["observation"].shape == (9,) and u.controller_observation_dim == 7
    assert obs["observation"][2] == pytest.approx(BALL_RADIUS)
    g = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_GEOM, "pointmass")
    assert u.model.geom_size[g][0] == BALL_RADIUS
    assert not (u.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT)
    e.close()


def _run(seed, actions):
    e = BallMazeEnv("complex-training")
    obs, _ = e.reset(seed=seed)
    out = [obs["observation"]]
    for a in actions:
        out.append(e.step(a)[0]["observation"])
    return np.array(out)


def test_same_seed_same_actions_same_trajectory():
    actions = np.random.default_rng(1).uniform(-1, 1, size=(100, 2)).astype(np.float32)
    assert np.array_equal(_run(5, actions), _run(5, actions))


@pytest.mark.parametrize("push,axis,limit", [((1.0, 0.0), 0, -4.0), ((0.0, 1.0), 1, 8.0), ((1.0, 1.0), 0, -4.0)])
def test_pushed_into_a_wall_for_200_steps_it_does_not_pass(push, axis, limit):
    # start cell (1, 1) centre (-6, 6): a one-block wall to its right (x > -4), the fence above (y > 8)
    e = BallMazeEnv("complex-training")
    e.reset(seed=0)
    worst = -np.inf
    for _ in range(200):
        obs, *_ = e.step(np.array(push, np.float32))
        worst = max(worst, obs["achieved_goal"][axis])
    assert worst <= limit - BALL_RADIUS + 0.05  # the sphere's surface stays at the wall
    assert worst >= limit - BALL_RADIUS - 0.05  # and it did reach it


def test_it_rolls_about_a_horizontal_axis():
    e = BallMazeEnv("complex-training")
    e.reset(seed=0)
    rolled = 0
    for _ in range(25):  # down the free column from the start: -y
        obs, *_ = e.step(np.array([0.0, -1.0], np.float32))
        v, w = obs["observation"][3:6], obs["observation"][6:9]
        speed = np.linalg.norm(v[:2])
        if speed > 0.5:
            rolled += 1
            assert abs(w[2]) < 0.05 * np.linalg.norm(w)  # the spin axis is horizontal
            # rolling without slipping: v = w x (R z)
            assert np.allclose(np.cross(w, [0.0, 0.0, BALL_RADIUS]), v, atol=0.05 * speed)
    assert rolled > 10
