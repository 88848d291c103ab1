"""hide/ArmPush-v0: the torque-driven Fetch arm pushing an object through the table maze."""

from __future__ import annotations

import hidecli  # noqa: F401  (first: it picks the headless GL backend before mujoco is imported)
import copy

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hidecli.errors
from hidecli.envs import fetch_model as fm
from hidecli.envs.arm import ARM_SUCCESS_THRESHOLD, ArmPushEnv
from hidecli.layouts import load_layouts
from hidecli.layouts.generate import random_arm_layouts
from hidecli.layouts.named import named_layout


@pytest.fixture(scope="module")
def env():
    e = ArmPushEnv("arm-maze")
    yield e
    e.close()


def _put_object(env, xy, vel=(0.0, 0.0)):
    """Teleport the object (maze frame) at rest on the table."""
    a = env._obj_qadr
    v = env._obj_vadr
    env.data.qpos[a:a + 3] = fm.MAZE_CENTRE + (xy[0], xy[1], fm.OBJECT_HALF)
    env.data.qpos[a + 3:a + 7] = (1, 0, 0, 0)
    env.data.qvel[v:v + 6] = 0.0
    env.data.qvel[v:v + 2] = vel
    mujoco.mj_forward(env.model, env.data)


def _push(env, force_xy, steps):
    """Step with zero torques while an external force pushes the object's centre; returns per-step info."""
    body = env.model.body(fm.OBJECT_BODY).id
    out = []
    for _ in range(steps):
        env.data.xfrc_applied[body, :2] = force_xy
        obs, r, term, trunc, info = env.step(np.zeros(7, dtype=np.float32))
        out.append((obs["achieved_goal"].copy(), term, info["is_success"]))
        if term:
            break
    env.data.xfrc_applied[body] = 0.0
    return out


@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
def test_registered_and_check_env():
    e = gym.make("hide/ArmPush-v0")
    assert isinstance(e.unwrapped, ArmPushEnv)
    e.close()
    raw = ArmPushEnv("arm-maze")
    check_env(raw, skip_render_check=True)
    assert raw.observation_space["observation"].shape == (36,)
    assert raw.observation_space["map"].shape == (3, 9, 9)
    assert raw.action_space.shape == (7,)
    np.testing.assert_array_equal(raw.action_space.low, -1.0)
    np.testing.assert_array_equal(raw.action_space.high, 1.0)


def test_model_is_torque_driven_without_mocap(env):
    m = env.model
    assert m.nu == 7
    assert [m.actuator(i).name for i in range(7)] == list(fm.ARM_JOINTS)
    for i in range(7):
        assert m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.joint(m.actuator_trnid[i, 0]).name == f"robot0:{fm.ARM_JOINTS[i]}_joint"
        assert m.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_NONE
        assert m.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_FIXED
        assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE  # a motor, not a position servo
        np.testing.assert_allclose(m.actuator_gainprm[i, 0], 1.0)
    np.testing.assert_allclose(m.actuator_gear[:, 0], fm.EFFORT_LIMITS)
    np.testing.assert_allclose(m.actuator_forcerange, np.c_[-np.array(fm.EFFORT_LIMITS), fm.EFFORT_LIMITS])
    assert m.actuator_forcelimited.all() and m.actuator_ctrllimited.all()
    assert m.neq == 0  # the mocap weld is gone
    mocap_bodies = {m.body(b).name for b in range(m.nbody) if m.body_mocapid[b] >= 0}
    assert mocap_bodies == {"goal_marker", "subgoal_marker"}
    for name in ("goal_marker_geom", "subgoal_marker_geom"):
        g = m.geom(name).id
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    # only the 7 arm hinges and the object's free joint remain: base, torso, head and fingers are fixed
    names = [m.joint(j).name for j in range(m.njnt)]
    assert names == [f"robot0:{j}_joint" for j in fm.ARM_JOINTS] + [fm.OBJECT_JOINT]
    assert m.opt.timestep == pytest.approx(0.002) and env.frame_skip == 20


def test_gravcomp_holds_pose_at_zero_torque(env):
    env.reset(seed=3)
    q_noisy = env.data.qpos[env._arm_qadr].copy()
    for _ in range(100):
        env.step(np.zeros(7, dtype=np.float32))
    # forearm_roll carries the stock model's spring (stiffness 10) towards 0, so allow the noise back
    assert np.abs(env.data.qpos[env._arm_qadr] - q_noisy).max() < 0.03
    # exactly the initial pose: it stays put
    env.reset(seed=3)
    env.data.qpos[env._arm_qadr] = fm.INITIAL_ARM_QPOS
    mujoco.mj_forward(env.model, env.data)
    for _ in range(100):
        env.step(np.zeros(7, dtype=np.float32))
    assert np.abs(env.data.qpos[env._arm_qadr] - fm.INITIAL_ARM_QPOS).max() < 1e-3
    # and without gravity compensation the same arm falls
    m = copy.copy(env.model)
    m.body_gravcomp[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[:] = env.data.qpos
    d.qpos[env._arm_qadr] = fm.INITIAL_ARM_QPOS
    mujoco.mj_step(m, d, 100 * 20)
    assert np.abs(d.qpos[env._arm_qadr] - fm.INITIAL_ARM_QPOS).max() > 0.1


def test_determinism():
    def run(seed):
        e = ArmPushEnv("arm-maze")
        obs, _ = e.reset(seed=seed)
        rng = np.random.default_rng(0)
        traj = [obs["observation"]]
        for _ in range(30):
            obs, r, term, trunc, _ = e.step(rng.uniform(-1, 1, 7).astype(np.float32))
            traj.append(obs["observation"])
        return np.array(traj)

    a, b = run(7), run(7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(8))  # the seed draws the initial joint noise


def test_reset_places_object_and_goal(env):
    for layout in load_layouts("arm-maze") + load_layouts("empty-arm"):
        obs, info = env.reset(seed=0, options={"layout": layout})
        np.testing.assert_allclose(obs["achieved_goal"], env.block_centre(layout.start), atol=1e-12)
        np.testing.assert_allclose(obs["desired_goal"], env.block_centre(layout.goal), atol=1e-12)
        assert env.map_cell(obs["achieved_goal"]) == layout.start
        assert obs["map"][2, layout.start[0], layout.start[1]] == 1 and obs["map"][2].sum() == 1
        assert obs["map"][1, layout.goal[0], layout.goal[1]] == 1 and obs["map"][1].sum() == 1
        assert not info["is_success"]
    # block (row 1, col 1) of a 9 x 9 x 0.05 maze: 3 blocks left of and 3 blocks above the centre
    np.testing.assert_allclose(env.block_centre((1, 1)), (-0.15, 0.15))


def test_object_leaving_the_view_terminates(env):
    env.reset(seed=0, options={"layout": named_layout("empty-arm")})
    half = env.view_half_extent()
    np.testing.assert_allclose(half, (0.25, 0.25))
    _put_object(env, (-0.15, 0.0))
    steps = _push(env, (-40.0, 0.0), 400)
    xs = [ag[0] for ag, _, _ in steps]
    terms = [t for _, t, _ in steps]
    assert terms[-1] and not any(terms[:-1])  # ends exactly once, at the step it leaves
    assert xs[-1] < -0.25 and all(x >= -0.25 for x in xs[:-1])
    # teleported off the side of the table (y): terminated on the next step, reward -1, no success
    env.reset(seed=0)
    _put_object(env, (0.0, 0.26))
    _, r, term, trunc, info = env.step(np.zeros(7, dtype=np.float32))
    assert term and not trunc and r == -1.0 and not info["is_success"]


def test_object_is_blocked_by_a_wall(env):
    layout = named_layout("arm-maze")  # row 3, columns 0-4 are walls
    assert not layout.free[3, 1]
    env.reset(seed=0, options={"layout": layout})
    above = env.block_centre((2, 1))
    _put_object(env, above)
    steps = _push(env, (0.0, -40.0), 150)  # push it down the map, into the wall
    wall_top_edge = env.block_centre((3, 1))[1] + layout.block_size[1] / 2
    ys = np.array([ag[1] for ag, _, _ in steps])
    assert ys.min() > wall_top_edge + fm.OBJECT_HALF - 0.004  # resting against the wall, never through it
    assert env.map_cell(steps[-1][0]) == (2, 1)
    # the same push where there is no wall carries it across that row
    env.reset(seed=0, options={"layout": named_layout("empty-arm")})
    _put_object(env, above)
    steps = _push(env, (0.0, -40.0), 150)
    assert min(ag[1] for ag, _, _ in steps) < env.block_centre((3, 1))[1]


def test_success_threshold_is_exact(env):
    assert env.success_threshold == ARM_SUCCESS_THRESHOLD == 0.035
    assert env.subgoal_threshold == pytest.approx(0.0175)
    g = np.zeros(2)  # differences are then exact in floating point
    eps = 1e-9
    ach = g + np.array([[ARM_SUCCESS_THRESHOLD - eps, 0.0], [0.0, -(ARM_SUCCESS_THRESHOLD - eps)],
                        [ARM_SUCCESS_THRESHOLD, 0.0], [0.0, ARM_SUCCESS_THRESHOLD + eps],
                        [0.03, 0.03]])
    np.testing.assert_array_equal(env.compute_reward(ach, np.broadcast_to(g, ach.shape), {}),
                                  [0.0, 0.0, -1.0, -1.0, 0.0])
    # through step(): the object at rest just inside / just outside the goal box
    env.reset(seed=0, options={"layout": named_layout("empty-arm")})
    goal = env.goal
    _put_object(env, goal + (ARM_SUCCESS_THRESHOLD - 5e-4, 0.0))
    _, r, term, _, info = env.step(np.zeros(7, dtype=np.float32))
    assert r == 0.0 and term and info["is_success"]
    env.reset(seed=0, options={"layout": named_layout("empty-arm")})
    _put_object(env, goal + (0.0, -(ARM_SUCCESS_THRESHOLD + 5e-4)))
    _, r, term, _, info = env.step(np.zeros(7, dtype=np.float32))
    assert r == -1.0 and not term and not info["is_success"]


def test_projection_round_trip(env):
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.3, 0.3, size=(100, 2))
    np.testing.assert_allclose(env.proj_inv(env.proj(x)), x, atol=1e-12)
    u = rng.uniform(0, 9, size=(100, 2))
    np.testing.assert_allclose(env.proj(env.proj_inv(u)), u, atol=1e-12)
    # cell centres <-> block centres, row 0 at +y, column 0 at -x; 1 map cell per 5 cm block
    np.testing.assert_allclose(env.proj([0.0, 0.0]), (4.5, 4.5))
    np.testing.assert_allclose(env.proj_inv([0.5, 0.5]), (-0.2, 0.2))
    np.testing.assert_allclose(env.proj_inv_vec([1.0, 0.0]), (0.0, -0.05))


def test_map_matches_layout_cells():
    layouts = load_layouts("arm-maze") + load_layouts("empty-arm") + random_arm_layouts(4, seed=5)
    e = ArmPushEnv(layouts)
    for layout in layouts:
        obs, info = e.reset()
        assert info["layout"] == layout.name
        np.testing.assert_array_equal(obs["map"][0], layout.free.astype(np.float32))
        # the compiled walls are exactly the layout's wall blocks, each where the map says
        np.testing.assert_array_equal(fm.wall_mask(e.model, layout.shape), ~layout.free)
        for r, c in np.argwhere(~layout.free):
            xy = e.model.geom(fm.wall_name(r, c)).pos[:2] - fm.MAZE_CENTRE[:2]
            assert e.map_cell(xy) == (r, c)
            np.testing.assert_allclose(xy, e.block_centre((r, c)), atol=1e-12)
    e.close()


def test_controller_observation_drops_planar_positions(env):
    obs, _ = env.reset(seed=0)
    o = obs["observation"]
    c = env.controller_observation(o)
    assert c.shape == (32,) and env.controller_observation_dim == 32
    keep = [i for i in range(36) if i not in (14, 15, 20, 21)]
    np.testing.assert_array_equal(c, o[keep])
    np.testing.assert_allclose(o[20:22], obs["achieved_goal"])
    np.testing.assert_allclose(o[23:26], o[20:23] - o[14:17])
    batch = np.stack([o, o])
    assert env.controller_observation(batch).shape == (2, 32)


def test_torques_move_the_arm_and_push_the_object():
    """A Jacobian-transpose controller on the torque interface pushes the cube: the task is doable."""
    e = ArmPushEnv("empty-arm")
    obs, _ = e.reset(seed=0)
    m, d = e.model, e.data
    jac = np.zeros((3, m.nv))
    site = m.site(fm.GRIP_SITE).id
    lim = np.asarray(fm.EFFORT_LIMITS)
    obj0 = obs["achieved_goal"].copy()

    def act(target):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jac, None, site)
        J = jac[:, e._arm_vadr]
        x = d.site_xpos[site] - fm.MAZE_CENTRE
        f = 400.0 * (target - x) - 40.0 * (J @ d.qvel[e._arm_vadr])
        return np.clip(J.T @ f / lim, -1, 1).astype(np.float32)

    for target, n in (((obj0[0] - 0.06, obj0[1], 0.10), 60), ((obj0[0] - 0.06, obj0[1], 0.03), 60),
                      ((obj0[0] + 0.10, obj0[1], 0.03), 100)):
        for _ in range(n):
            obs, *_ = e.step(act(np.asarray(target)))
    assert obs["achieved_goal"][0] - obj0[0] > 0.04  # pushed along +x by more than 4 cm
    e.close()


@pytest.mark.skipif(mujoco.GLContext.__module__ not in ("mujoco.osmesa", "mujoco.egl"),
                    reason="headless rendering needs MuJoCo on OSMesa or EGL (MUJOCO_GL set before mujoco is "
                           "imported; make test does); a failed GLFW context aborts the process on a retry")
def test_top_down_picture():
    e = ArmPushEnv("arm-maze", render_mode="rgb_array", render_width=96, render_height=96)
    assert e.model.stat.extent < 5  # markers are compiled in the scene, so the near clipping plane is sane
    e.reset(seed=0)
    try:
        img = e.render()
    except hidecli.errors.EnvError as err:  # no OpenGL backend here
        pytest.skip(str(err))
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    assert img.std() > 10  # the table, the walls and the object, not a blank frame
    e.close()


def test_refuses_layouts_that_do_not_fit():
    with pytest.raises(hidecli.errors.EnvError, match="arm needs a 2-D arm layout"):
        ArmPushEnv("complex-training")
    with pytest.raises(hidecli.errors.EnvError, match="arm needs a 2-D arm layout"):
        ArmPushEnv("reacher-default")
    big = named_layout("arm-maze")
    big = type(big)("huge", "arm", big.free, big.start, big.goal, (0.1, 0.1, 0.03), 800, {})
    with pytest.raises(hidecli.errors.EnvError, match="does not fit on the table"):
        ArmPushEnv(big)
