"""hide/AntMaze-v0: the rllab/HAC ant in a maze."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hidecli  # noqa: F401  (registers the environments)
from hidecli.envs.ant import ANT_FRAME_SKIP, AntMazeEnv


@pytest.fixture(scope="module")
def env():
    e = AntMazeEnv("complex-training")
    yield e
    e.close()


def _rollout(seed, actions):
    e = AntMazeEnv("complex-training")
    obs, _ = e.reset(seed=seed)
    out = [obs["observation"]]
    for a in actions:
        out.append(e.step(a)[0]["observation"])
    e.close()
    return np.array(out)


@pytest.mark.filterwarnings("ignore:.*Box observation space m:UserWarning")
def test_check_env_passes():
    e = AntMazeEnv("complex-training")
    check_env(e, skip_render_check=True)
    e.close()


def test_registered_id():
    e = gym.make("hide/AntMaze-v0", layout="simple-training")
    obs, _ = e.reset(seed=0)
    assert obs["observation"].shape == (29,) and obs["map"].shape == (3, 20, 20)
    e.close()


def test_compiled_model_is_the_hac_ant(env):
    m = env.model
    assert m.opt.timestep == 0.02
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert env.frame_skip == ANT_FRAME_SKIP == 10
    assert m.nu == 8 and m.nq == 15 and m.nv == 14
    assert np.all(m.actuator_gear[:, 0] == 16.0)
    assert np.array_equal(m.actuator_ctrlrange, np.tile([-1.0, 1.0], (8, 1)))
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(8)]
    assert names == ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"]
    joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
    assert joints == ["root"] + [f"{j}_{n}" for n in (1, 2, 3, 4) for j in ("hip", "ankle")]
    assert env.observation_space["observation"].shape == (29,)
    assert env.action_space.shape == (8,) and np.all(env.action_space.high == 1.0)
    # walls are 2 units tall boxes
    walls = [i for i in range(m.ngeom) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) or "").startswith("wall_")]
    assert walls and all(m.geom_size[i][2] == 1.0 and m.geom_pos[i][2] == 1.0 for i in walls)


def test_reset_noise_and_placement(env):
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        qpos, qvel = env.data.qpos, env.data.qvel
        assert np.array_equal(qpos[0:2], [-6.0, 6.0])  # start block centre, exactly
        assert np.isclose(np.linalg.norm(qpos[3:7]), 1.0, atol=1e-12)  # quaternion normalised
        assert np.all(np.abs(qpos[7:] - env.model.qpos0[7:]) <= 0.1)
        assert abs(qpos[2] - 0.75) <= 0.1
        assert np.any(qvel != 0) and np.all(np.abs(qvel) < 1.0)
        assert np.array_equal(obs["observation"], np.concatenate([qpos, qvel]))
        assert np.array_equal(obs["achieved_goal"], qpos[0:2])
        assert np.array_equal(env.controller_observation(obs["observation"]), obs["observation"][2:])


def test_same_seed_same_actions_same_trajectory():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(40, 8)).astype(np.float32)
    a, b = _rollout(7, actions), _rollout(7, actions)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[0], _rollout(8, actions[:1])[0])


def test_one_step_is_frame_skip_physics_steps(env):
    env.reset(seed=0)
    d = mujoco.MjData(env.model)
    mujoco.mj_copyData(d, env.model, env.data)
    a = np.full(8, 0.5, np.float32)
    env.step(a)
    d.ctrl[:] = a
    for _ in range(10):
        mujoco.mj_step(env.model, d)
    assert np.array_equal(d.qpos, env.data.qpos) and np.isclose(d.time, 0.2)


def test_walls_stop_the_ant(env):
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(150):
        obs, *_ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        x, y = obs["achieved_goal"]
        assert -12 < x < 12 and -12 < y < 12
        assert x < -4.0 + 0.5  # the wall block right of the start cell (col 2) is never entered
