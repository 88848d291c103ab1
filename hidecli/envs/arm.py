"""The Fetch arm pushing a 5 cm object through the 9 x 9 table maze: `hide/ArmPush-v0`."""

from __future__ import annotations

import mujoco
import numpy as np

from hidecli.envs import fetch_model as fm
from hidecli.envs.base import HideGoalEnv
from hidecli.errors import EnvError
from hidecli.layouts import Layout

ARM_SUCCESS_THRESHOLD = 0.035  # L∞ on the object's (x, y), metres: the authors' Fetch threshold (facts §1.8)
ARM_VIEW_MARGIN = 0.5  # the view is the maze ± half a block: ±0.25 m for 9 x 9 x 0.05 m, as the authors
ARM_INIT_QPOS_NOISE = 0.02  # uniform ± on the 7 arm joint angles (rad); velocities start at 0
ARM_FALL_DEPTH = 0.05  # the object counts as gone when its centre drops this far below the table top

# Observation layout (36 values, float64; positions in metres in the maze frame: origin at the maze
# centre on the table top, x and y as MuJoCo's world axes; velocities in m/s and rad/s).
OBS_ARM_QPOS = slice(0, 7)
OBS_ARM_QVEL = slice(7, 14)
OBS_GRIP_POS = slice(14, 17)
OBS_GRIP_VEL = slice(17, 20)
OBS_OBJ_POS = slice(20, 23)
OBS_OBJ_REL = slice(23, 26)
OBS_OBJ_QUAT = slice(26, 30)
OBS_OBJ_LINVEL = slice(30, 33)
OBS_OBJ_ANGVEL = slice(33, 36)
OBS_DIM = 36
# What controller_observation drops: the absolute planar positions (gripper x, y and object x, y).
ARM_GLOBAL_POSITION_INDICES = (14, 15, 20, 21)


class ArmPushEnv(HideGoalEnv):
    """The Fetch robot on its table, driven by joint torques, pushing a 5 cm cube through a table maze.

    Model: see `hidecli.envs.fetch_model` (gymnasium-robotics' Fetch assets `fetch/push.xml`,
    `fetch/shared.xml`, `fetch/robot.xml`, meshes `stls/fetch/*.stl`; mocap weld removed, base, torso,
    head and fingers fixed, gravity compensation on the arm, 7 torque motors with the Fetch URDF effort
    limits 33.82, 131.76, 76.94, 66.18, 29.35, 25.70, 7.36 N·m). Timestep 0.002, 20 substeps: 0.04 s per
    action.

    Action: 7 values in [-1, 1] (shoulder_pan, shoulder_lift, upperarm_roll, elbow_flex, forearm_roll,
    wrist_flex, wrist_roll), each the fraction of that joint's torque limit; clipped.

    Frame: the world origin of this environment is the maze centre on the table top (facts §1.6's C:
    MuJoCo (1.0994, 0.7441, 0.4)); x, y are MuJoCo's world axes; layout row 0 is +y.

    Observation (36): arm joint angles (7) and velocities (7); gripper position (3) and linear velocity (3)
    (site `robot0:grip`); object position (3); object minus gripper position (3); object orientation
    quaternion w x y z (4); object linear velocity (3, world frame) and angular velocity (3, body frame).
    Positions are read from the state after the step (forward kinematics is recomputed).

    `controller_observation` drops the absolute planar positions, gripper (x, y) and object (x, y)
    (indices 14, 15, 20, 21): 32 values. The controller keeps the joint state (which, the base being
    bolted to the floor, fixes the gripper by forward kinematics), heights, the object relative to the
    gripper and all velocities.

    Goal: `achieved_goal` = the object's (x, y); `desired_goal` = the goal block centre. Success:
    max(|dx|, |dy|) < 0.035 m (the authors' threshold, 0.7 of a 5 cm block); subgoals within 0.0175 m.
    The object starts at rest at the start block centre on the table; the arm at the authors' pose plus
    U(±0.02) rad per joint, at rest.

    Termination: success, or the object leaves the top-down view: |x| or |y| beyond the maze's half
    extent plus half a block (0.25 m for 9 x 9 x 0.05 m, the authors' ±0.25), or it falls below the table
    top. Truncation at the layout's `max_steps` (800 for the named arm layouts).

    Map: 9 x 9, one cell per block, 1 free / 0 wall; map (row, col) <-> (y from the top, x).

    Version history:
      v0: initial.
    """

    agent = "arm"
    family = "arm"
    layout_ndim = 2
    success_threshold = ARM_SUCCESS_THRESHOLD
    frame_skip = fm.N_SUBSTEPS
    map_cells_per_block = 1
    global_position_indices = ARM_GLOBAL_POSITION_INDICES
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (fm.TIMESTEP * fm.N_SUBSTEPS)))}

    def __init__(self, layout="arm-maze", render_mode=None, **kwargs):
        super().__init__(layout, render_mode, **kwargs)

    # ------------------------------------------------------------------ model
    def _check_layout(self, layout: Layout) -> None:
        super()._check_layout(layout)
        half = self.view_half_extent(layout)
        room = np.minimum(fm.MAZE_CENTRE[:2] - fm.TABLE_XY_MIN, fm.TABLE_XY_MAX - fm.MAZE_CENTRE[:2])
        if np.any(half > room):
            raise EnvError(f"arm: layout {layout.name} ({layout.shape[0]} x {layout.shape[1]} blocks of "
                           f"{layout.block_size[0]:g} x {layout.block_size[1]:g} m) does not fit on the table, "
                           f"which holds at most ±{room[0]:.3f} x ±{room[1]:.3f} m around the maze centre "
                           "(view margin included)")

    def _build_model(self, layout: Layout) -> mujoco.MjModel:
        return fm.build_arm_model(layout.free, layout.block_size, self.success_threshold, self.subgoal_threshold)

    def _index_model(self) -> None:
        """Addresses in the current model (identical across wall patterns; cached per model)."""
        m = self.model
        if getattr(self, "_indexed_model", None) is m:
            return
        self._arm_qadr = np.array([m.jnt_qposadr[m.joint(f"robot0:{j}_joint").id] for j in fm.ARM_JOINTS])
        self._arm_vadr = np.array([m.jnt_dofadr[m.joint(f"robot0:{j}_joint").id] for j in fm.ARM_JOINTS])
        oj = m.joint(fm.OBJECT_JOINT).id
        self._obj_qadr = int(m.jnt_qposadr[oj])
        self._obj_vadr = int(m.jnt_dofadr[oj])
        self._grip_site = m.site(fm.GRIP_SITE).id
        self._vel6 = np.zeros(6)
        if getattr(self, "_view_half", None) is None:
            self._view_half = self.view_half_extent(self.layout)
        self._indexed_model = m

    def view_half_extent(self, layout: Layout | None = None) -> np.ndarray:
        """Half extent (x, y) in metres of the top-down view: the maze ± half a block."""
        layout = layout or self.layout
        nr, nc = layout.shape
        bs = layout.block_size
        return np.array([(nc / 2.0 + ARM_VIEW_MARGIN) * bs[0], (nr / 2.0 + ARM_VIEW_MARGIN) * bs[1]])

    def _reset_agent(self, layout: Layout) -> None:
        self._index_model()
        self._view_half = self.view_half_extent(layout)
        d, rng = self.data, self.np_random
        d.qpos[self._arm_qadr] = np.asarray(fm.INITIAL_ARM_QPOS) + rng.uniform(
            -ARM_INIT_QPOS_NOISE, ARM_INIT_QPOS_NOISE, size=len(fm.ARM_JOINTS))
        d.qvel[:] = 0.0
        x, y = self._start_world(layout)
        a = self._obj_qadr
        d.qpos[a:a + 3] = fm.MAZE_CENTRE + (x, y, fm.OBJECT_HALF)
        d.qpos[a + 3:a + 7] = (1.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ observation
    def _observation(self) -> np.ndarray:
        self._index_model()
        m, d = self.model, self.data
        # After mj_step the kinematic quantities lag the state by one substep: recompute them (positions
        # and velocities only; no collision, no dynamics, so the next step is unaffected).
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._grip_site, self._vel6, 0)
        grip = d.site_xpos[self._grip_site] - fm.MAZE_CENTRE
        a, v = self._obj_qadr, self._obj_vadr
        obj = d.qpos[a:a + 3] - fm.MAZE_CENTRE
        return np.concatenate((d.qpos[self._arm_qadr], d.qvel[self._arm_vadr], grip, self._vel6[3:6], obj,
                               obj - grip, d.qpos[a + 3:a + 7], d.qvel[v:v + 3], d.qvel[v + 3:v + 6]))

    def _achieved_goal(self) -> np.ndarray:
        self._index_model()
        a = self._obj_qadr
        return self.data.qpos[a:a + 2] - fm.MAZE_CENTRE[:2]

    # ------------------------------------------------------------------ task
    def object_in_view(self) -> bool:
        """False once the object has left the top-down view (the maze ± half a block) or the table."""
        self._index_model()
        a = self._obj_qadr
        p = self.data.qpos[a:a + 3] - fm.MAZE_CENTRE
        return bool(np.all(np.abs(p[:2]) <= self._view_half) and p[2] > -ARM_FALL_DEPTH)

    def _terminated_extra(self) -> bool:
        return not self.object_in_view()

    def _marker_xyz(self, world: np.ndarray) -> np.ndarray:
        return fm.MAZE_CENTRE + (world[0], world[1], 0.001)
