"""hide/Reacher3D-v0: a 3-joint reacher whose goals are configurations in joint space."""

from __future__ import annotations

import hidecli  # noqa: F401  (first: it picks the headless GL backend before mujoco is imported)
import math
import time

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hidecli.errors import EnvError
from hidecli.envs.reacher import (JOINTS, OBSTACLE_PRESETS, REACHER_SUCCESS_THRESHOLD, Reacher3DEnv,
                                  build_reacher_model, cell_centres, collision_map)
from hidecli.layouts import bfs_distances, load_layout
from hidecli.layouts.generate import random_reacher_layouts
from hidecli.layouts.model import layout_from_dict

CELL = 2 * math.pi / 12


@pytest.fixture(scope="module")
def env():
    e = Reacher3DEnv("reacher-default")
    yield e
    e.close()


@pytest.fixture(scope="module")
def env_obst():
    e = Reacher3DEnv("reacher-default", obstacles="one-box")
    yield e
    e.close()


@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
def test_registered_and_check_env(env_obst):
    e = gym.make("hide/Reacher3D-v0")
    assert isinstance(e.unwrapped, Reacher3DEnv)
    e.close()
    e = gym.make("hide/Reacher3D-v0", obstacles="one-box")
    assert e.unwrapped.obstacles == OBSTACLE_PRESETS["one-box"]
    e.close()
    check_env(Reacher3DEnv("reacher-default"), skip_render_check=True)
    check_env(env_obst, skip_render_check=True)
    assert env_obst.observation_space["map"].shape == (3, 12, 12, 12)
    assert env_obst.observation_space["observation"].shape == (15,)
    assert env_obst.observation_space["achieved_goal"].shape == (3,)
    assert env_obst.action_space.shape == (3,)


def test_three_joints_three_motors(env):
    m = env.model
    assert m.njnt == 3 and m.nq == 3 and m.nv == 3 and m.nu == 3
    assert [m.joint(j).name for j in range(3)] == list(JOINTS)
    assert all(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(3))
    np.testing.assert_allclose(m.jnt_range, [[-math.pi, math.pi]] * 3)
    assert m.jnt_limited.all()
    for i in range(3):
        assert m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[i, 0] == i
        assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE
    # the pitch joint really takes the fingertip out of the plane of the planar reacher
    tip0 = env.fingertip([0.0, 0.0, 0.0])
    tip1 = env.fingertip([0.0, 0.5, 0.0])
    assert abs(tip1[2] - tip0[2]) > 0.05


def test_determinism():
    def run(seed):
        e = Reacher3DEnv("reacher-default", obstacles="one-box")
        obs, _ = e.reset(seed=seed)
        rng = np.random.default_rng(0)
        traj = [obs["observation"]]
        for _ in range(50):
            obs, *_ = e.step(rng.uniform(-1, 1, 3).astype(np.float32))
            traj.append(obs["observation"])
        return np.array(traj)

    a = run(3)
    np.testing.assert_array_equal(a, run(3))
    assert not np.array_equal(a, run(4))


def test_goal_is_a_configuration(env):
    layout = load_layout("reacher-default")
    obs, info = env.reset(seed=0)
    g = -math.pi + (np.asarray(layout.goal) + 0.5) * CELL  # cell k <-> lo + (k + 0.5) cell
    np.testing.assert_allclose(obs["desired_goal"], g, atol=1e-12)
    s = -math.pi + (np.asarray(layout.start) + 0.5) * CELL
    assert np.abs(obs["achieved_goal"] - s).max() <= 0.1 + 1e-12  # start cell centre + U(±0.1)
    np.testing.assert_array_equal(obs["achieved_goal"], env.data.qpos)
    assert obs["map"][1][layout.goal] == 1 and obs["map"][1].sum() == 1
    assert obs["map"][2][layout.start] == 1 and obs["map"][2].sum() == 1
    # the goal marker is drawn at the fingertip of the goal configuration
    mocap = env.model.body_mocapid[env.model.body("goal_marker").id]
    np.testing.assert_allclose(env.data.mocap_pos[mocap], env.fingertip(g))


def test_success_threshold_is_exact(env):
    thr = REACHER_SUCCESS_THRESHOLD
    assert env.success_threshold == thr == pytest.approx(CELL / 2)
    assert env.subgoal_threshold == pytest.approx(CELL / 4)
    g = np.zeros(3)  # differences are then exact in floating point
    eps = 1e-9
    ach = g + np.array([[thr - eps, 0, 0], [0, -(thr - eps), thr - eps], [0, 0, thr], [thr + eps, 0, 0],
                        [0.1, 0.1, 0.1]])
    np.testing.assert_array_equal(env.compute_reward(ach, np.broadcast_to(g, ach.shape), None),
                                  [0.0, 0.0, -1.0, -1.0, 0.0])
    # through step(): at rest just inside, then just outside, of the goal box (one joint at a time)
    for axis in range(3):
        for offset, expect in ((thr - 0.01, True), (thr + 0.01, False)):
            env.reset(seed=0)
            q = env.goal.copy()
            q[axis] += offset if axis != 1 else -offset
            env.data.qpos[:] = q
            env.data.qvel[:] = 0.0
            mujoco.mj_forward(env.model, env.data)
            _, r, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
            assert info["is_success"] is expect and term is expect and r == (0.0 if expect else -1.0)


def test_truncates_at_max_steps(env):
    env.reset(seed=0)
    for k in range(200):
        _, _, term, trunc, _ = env.step(np.zeros(3, dtype=np.float32))
        assert not term
        assert trunc is (k == 199)


def test_projection_round_trip(env):
    rng = np.random.default_rng(0)
    q = rng.uniform(-math.pi, math.pi, size=(200, 3))
    np.testing.assert_allclose(env.proj_inv(env.proj(q)), q, atol=1e-12)
    u = rng.uniform(0, 12, size=(200, 3))
    np.testing.assert_allclose(env.proj(env.proj_inv(u)), u, atol=1e-12)
    for k in (0, 5, 11):
        np.testing.assert_allclose(env.proj_inv([k + 0.5] * 3), [-math.pi + (k + 0.5) * CELL] * 3, atol=1e-12)
        assert env.map_cell([-math.pi + (k + 0.5) * CELL] * 3) == (k, k, k)
    np.testing.assert_allclose(env.proj_inv_vec([1.0, 0.0, -2.0]), [CELL, 0.0, -2 * CELL])


def test_map_without_obstacles_is_the_layout(env):
    for layout in [load_layout("reacher-default")] + random_reacher_layouts(2, seed=1):
        obs, _ = env.reset(options={"layout": layout})
        np.testing.assert_array_equal(obs["map"][0], layout.free.astype(np.float32))
    assert not env.collision_cells(load_layout("reacher-default")).any()


def test_map_marks_colliding_configurations(env_obst):
    layout = load_layout("reacher-default")
    model = env_obst.model
    # MuJoCo's collision check at single configurations: straight ahead into the box / pointing away
    hit = collision_map(model, np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [math.pi / 2, 0.0, 0.0],
                                         [math.pi, 0.0, 0.0], [0.0, -1.2, 0.0]]))
    np.testing.assert_array_equal(hit, [True, True, False, False, False])
    obs, _ = env_obst.reset(seed=0)
    occ = obs["map"][0]
    blocked = env_obst.collision_cells(layout)
    assert 0 < blocked.sum() < 200
    np.testing.assert_array_equal(occ, (layout.free & ~blocked).astype(np.float32))
    np.testing.assert_array_equal(blocked, collision_map(model, cell_centres(layout)))
    near = env_obst.map_cell([0.26, 0.26, -0.26])  # arm pointing into the box
    far = env_obst.map_cell([math.pi / 2 + 0.2, 0.26, 0.0])  # pointing 90 degrees away from it
    assert near == (6, 6, 5) and occ[near] == 0
    assert occ[far] == 1
    # start and goal stay free and connected, around the obstacle
    assert occ[layout.start] == 1 and occ[layout.goal] == 1
    d_free = bfs_distances(layout.free, layout.start)[layout.goal]
    d_obst = bfs_distances(occ.astype(bool), layout.start)[layout.goal]
    assert d_obst > d_free > 0


def test_collision_map_is_fast():
    layout = load_layout("reacher-default")
    model = build_reacher_model(layout, OBSTACLE_PRESETS["one-box"])
    t = time.perf_counter()
    collision_map(model, cell_centres(layout))
    assert time.perf_counter() - t < 1.0  # about 5 ms here


def test_obstacle_blocks_the_arm_physically(env_obst):
    env_obst.reset(seed=0)
    m, d = env_obst.model, env_obst.data
    d.qpos[:] = (-1.0, 0.0, 0.0)
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    deepest = 0.0
    for _ in range(100):
        env_obst.step(np.array([1.0, 0.0, 0.0], dtype=np.float32))  # full yaw torque towards the box
        if d.ncon:
            deepest = min(deepest, float(d.contact.dist[: d.ncon].min()))
    assert deepest < 0.0  # it touched the box
    assert deepest > -0.005  # ... and stayed outside it (links are 1 cm in radius)
    assert d.qpos[0] < 0.0  # did not sweep through the box at yaw 0


def test_controller_observation(env):
    obs, _ = env.reset(seed=0)
    o = obs["observation"]
    c = env.controller_observation(o)
    assert c.shape == (9,) and env.controller_observation_dim == 9
    q = o[0:3]
    np.testing.assert_allclose(c, np.concatenate([o[3:6], np.cos(q), np.sin(q)]))
    np.testing.assert_allclose(o[6:9], env.fingertip(q) - (0, 0, 0.3), atol=1e-12)


def test_refuses_colliding_start_and_bad_obstacles():
    cells = [["." * 12 for _ in range(12)] for _ in range(12)]
    cells[6][6] = "." * 5 + "S" + "." * 6  # (6, 6, 5): into the box
    cells[9][6] = "." * 6 + "G" + "." * 5
    layout = layout_from_dict({"format": "hide-layout/1", "name": "bad-start", "family": "reacher",
                               "cells": cells, "block_size": [CELL] * 3, "max_steps": 200,
                               "source": {"generator": "test"}}, "test")
    with pytest.raises(EnvError, match="start configuration"):
        Reacher3DEnv(layout, obstacles="one-box")
    Reacher3DEnv(layout)  # fine without the obstacle
    with pytest.raises(EnvError, match="unknown obstacle set"):
        Reacher3DEnv(obstacles="two-boxes")
    with pytest.raises(EnvError, match="obstacles\\[0\\]"):
        Reacher3DEnv(obstacles=[((0.1, 0.0), (0.02, 0.02, 0.02))])
    with pytest.raises(EnvError, match="3-D reacher layout"):
        Reacher3DEnv("arm-maze")


@pytest.mark.skipif(mujoco.GLContext.__module__ not in ("mujoco.osmesa", "mujoco.egl"),
                    reason="headless rendering needs MuJoCo on OSMesa or EGL (MUJOCO_GL set before mujoco is "
                           "imported; make test does); a failed GLFW context aborts the process on a retry")
def test_top_down_picture():
    e = Reacher3DEnv("reacher-default", obstacles="one-box", render_mode="rgb_array", render_width=96,
                     render_height=96)
    assert e.model.stat.extent < 5  # markers are compiled in the scene, so the near clipping plane is sane
    e.reset(seed=0)
    try:
        img = e.render()
    except EnvError as err:  # no OpenGL backend here
        pytest.skip(str(err))
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    assert img.std() > 10
    e.close()
