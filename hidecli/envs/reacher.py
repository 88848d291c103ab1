"""Gymnasium's reacher with a shoulder pitch joint, reaching configurations in 3-D joint space:
`hide/Reacher3D-v0`.

Model (built with `mujoco.MjSpec` from Gymnasium's `gymnasium/envs/mujoco/assets/reacher.xml`, the
2-link planar arm; the asset is located without importing Gymnasium's MuJoCo environments):

* Kept: the two capsule links (0.1 m, radius 0.01), the fingertip sphere, joint armature 1, the RK4
  integrator, timestep 0.01 and Gymnasium's frame skip 2 (0.02 s per action), motors with control ±1,
  the arena's ground and border (visual only).
* Changed: motor gear 30 (Gymnasium: 200) and joint damping 10 (Gymnasium: 1). Gymnasium's values give a
  terminal speed of 200 rad/s, so the arm overshoots its joint limits and drives its links a full radius
  into an obstacle; with 30 and 10 the terminal speed is 3 rad/s (0.06 rad, about 1/9 of a cell, per
  action), reached with a time constant of about 0.1 s (5 actions), and contacts stay shallow.
* Added: a shoulder pitch hinge `joint_pitch` in `body0` after the yaw `joint0` (axis y of the yawed
  frame, positive = tip down), so the fingertip moves on a sphere shell, and its motor.
  The shoulder is lifted on a (non-colliding) post to `SHOULDER_HEIGHT` so the arm never meets the floor.
* Joint order = layout axis order: (yaw `joint0`, pitch `joint_pitch`, elbow `joint1`) <-> (slice, row,
  column) of the 12 x 12 x 12 layout. Every joint is limited to [-n b / 2, +n b / 2] (n cells of block
  size b along that axis; 2π by default, so [-π, π]); the yaw (unlimited in Gymnasium) and the elbow
  (±3.0 in Gymnasium) are given that range so that joint space is exactly the planner's box, with no
  wrap-around the map cannot show. Cell k of a joint covers [lo + k b, lo + (k + 1) b); its centre is
  lo + (k + 0.5) b (the base's default 3-D projection: map = q / b + n / 2).
* Removed: Gymnasium's target body (goals here are configurations); the goal and subgoal are drawn as
  spheres (mocap bodies, non-colliding) at the fingertip position of the goal/subgoal configuration.
* Obstacles (optional): boxes `obstacle_<i>` fixed in the workspace, given as (centre, half size) in
  metres in the shoulder frame (origin at the shoulder, axes of the world). Each is compiled as an
  8-vertex convex mesh, not a MuJoCo box: MuJoCo's dedicated capsule-box test misses a link lying wholly
  inside a box, its general convex collider (used for meshes) does not. Obstacles collide with the
  links and the fingertip (and nothing else: Gymnasium's arm has no self-collision), so they block the
  arm physically; the map marks every cell whose centre configuration collides.
"""

from __future__ import annotations

import copy
import functools
import importlib.util
import itertools
import math
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from hidecli.envs.base import HideGoalEnv
from hidecli.errors import EnvError
from hidecli.layouts import Layout

REACHER_SUCCESS_THRESHOLD = math.pi / 12  # L∞ over the 3 joint angles, rad: half a cell (2π/12 / 2)
REACHER_TIMESTEP = 0.01
REACHER_FRAME_SKIP = 2
REACHER_GEAR = 30.0  # Gymnasium: 200 (see the module docstring)
REACHER_DAMPING = 10.0  # Gymnasium: 1
REACHER_INIT_QPOS_NOISE = 0.1  # uniform ± rad around the start cell centre (Gymnasium's reacher: ±0.1)
REACHER_INIT_QVEL_NOISE = 0.005  # uniform ± rad/s (Gymnasium's reacher)
SHOULDER_HEIGHT = 0.3
JOINTS = ("joint0", "joint_pitch", "joint1")
ARM_GEOMS = ("link0", "link1", "fingertip")
MARKER_RADIUS = 0.015
CAMERA_HEIGHT = 0.6  # above the shoulder
CAMERA_FOVY = 45.0
GOAL_RGBA = (0.1, 0.8, 0.2, 0.6)
SUBGOAL_RGBA = (0.9, 0.15, 0.1, 0.6)
OBSTACLE_RGBA = (0.45, 0.45, 0.5, 1.0)

Obstacle = tuple[tuple[float, float, float], tuple[float, float, float]]
# Named obstacle sets. "one-box": a 6 cm cube 15 cm in front of the shoulder, straddling the plane of
# the reacher-default task, so the straight joint-space path from its start to its goal collides.
OBSTACLE_PRESETS: dict[str, tuple[Obstacle, ...]] = {
    "none": (),
    "one-box": (((0.15, 0.0, 0.0), (0.03, 0.03, 0.03)),),
}

# Observation layout (12 values, float64).
OBS_QPOS = slice(0, 3)  # joint angles (rad) = the planning position
OBS_QVEL = slice(3, 6)  # joint velocities (rad/s)
OBS_TIP = slice(6, 9)  # fingertip position relative to the shoulder (m)
OBS_COS = slice(9, 12)  # cos of the joint angles; sin follows at 12:15
OBS_SIN = slice(12, 15)
OBS_DIM = 15
# controller_observation drops the raw angles and the fingertip position (the configuration is the
# reacher's planning position): it keeps velocities and cos/sin of the angles.
REACHER_GLOBAL_POSITION_INDICES = (0, 1, 2, 6, 7, 8)


def gymnasium_reacher_xml() -> Path:
    spec = importlib.util.find_spec("gymnasium")
    if spec is None or not spec.submodule_search_locations:
        raise EnvError("reacher: the model comes from the package gymnasium, which is not installed")
    path = Path(list(spec.submodule_search_locations)[0]) / "envs" / "mujoco" / "assets" / "reacher.xml"
    if not path.exists():
        raise EnvError(f"reacher: {path} is missing from gymnasium")
    return path


def resolve_obstacles(obstacles) -> tuple[Obstacle, ...]:
    """`None`, a preset name or a sequence of (centre, half_size) -> a tuple of float triples."""
    if obstacles is None:
        return ()
    if isinstance(obstacles, str):
        try:
            return OBSTACLE_PRESETS[obstacles]
        except KeyError:
            raise EnvError(f"reacher: unknown obstacle set {obstacles!r} (known: "
                           f"{', '.join(sorted(OBSTACLE_PRESETS))})") from None
    out = []
    for i, ob in enumerate(obstacles):
        try:
            centre, half = ob
            centre = tuple(float(v) for v in centre)
            half = tuple(float(v) for v in half)
        except (TypeError, ValueError):
            raise EnvError(f"reacher: obstacles[{i}] must be (centre, half_size), two triples of metres") from None
        if len(centre) != 3 or len(half) != 3 or min(half) <= 0:
            raise EnvError(f"reacher: obstacles[{i}] must be (centre, half_size) with 3 coordinates each and "
                           "positive half sizes")
        out.append((centre, half))
    return tuple(out)


def joint_limits(layout: Layout) -> np.ndarray:
    """(3, 2) joint ranges: [-n b / 2, n b / 2] per axis of the layout."""
    n = np.asarray(layout.shape, dtype=np.float64)
    b = np.asarray(layout.block_size[:3], dtype=np.float64)
    return np.stack([-n * b / 2.0, n * b / 2.0], axis=1)


def build_reacher_spec(limits: np.ndarray, obstacles: Sequence[Obstacle] = ()) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(gymnasium_reacher_xml()))
    spec.modelname = "hide_reacher3d"
    spec.option.timestep = REACHER_TIMESTEP
    spec.delete(spec.body("target"))
    for act in list(spec.actuators):
        spec.delete(act)
    root = spec.geom("root")
    root.fromto = [0.0, 0.0, 0.0, 0.0, 0.0, SHOULDER_HEIGHT]
    body0 = spec.body("body0")
    body0.pos = [0.0, 0.0, SHOULDER_HEIGHT]
    yaw = spec.joint("joint0")
    pitch = body0.add_joint(name="joint_pitch", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0],
                            pos=[0.0, 0.0, 0.0])
    # joints of one body are applied in the order they are declared: yaw first, then pitch
    assert [j.name for j in body0.joints] == ["joint0", "joint_pitch"]
    for j, (lo, hi) in zip((yaw, pitch, spec.joint("joint1")), limits):
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.range = [float(lo), float(hi)]
        j.armature = 1.0  # Gymnasium's default
        j.damping = [REACHER_DAMPING, 0.0, 0.0]
    for name in JOINTS:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.gear[0] = REACHER_GEAR
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-1.0, 1.0]
    for name in ARM_GEOMS:  # collide with obstacles (contype 1, conaffinity 0), never with each other
        g = spec.geom(name)
        g.contype = 0
        g.conaffinity = 1
    world = spec.worldbody
    for i, (centre, half) in enumerate(obstacles):
        # A box written as an 8-vertex convex mesh: MuJoCo then uses its general convex collider (GJK/EPA),
        # which also reports a link lying wholly inside the box; its dedicated capsule-box test does not.
        corners = np.array(list(itertools.product(*[(-h, h) for h in half])), dtype=np.float64)
        spec.add_mesh(name=f"obstacle_{i}_mesh", uservert=corners.ravel().tolist())
        world.add_geom(name=f"obstacle_{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"obstacle_{i}_mesh",
                       pos=[centre[0], centre[1], centre[2] + SHOULDER_HEIGHT], rgba=OBSTACLE_RGBA,
                       contype=1, conaffinity=0, margin=0.0)
    for name, rgba in (("goal_marker", GOAL_RGBA), ("subgoal_marker", SUBGOAL_RGBA)):
        # compiled in the scene: a far-away position would inflate the extent and the near clipping plane
        marker = world.add_body(name=name, mocap=True, pos=[0.1, 0.0, SHOULDER_HEIGHT])
        marker.add_geom(name=f"{name}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[MARKER_RADIUS, 0, 0],
                        rgba=rgba, contype=0, conaffinity=0, group=1, mass=0.0)
    world.add_camera(name="topdown", pos=[0.0, 0.0, SHOULDER_HEIGHT + CAMERA_HEIGHT], quat=[1.0, 0.0, 0.0, 0.0],
                     fovy=CAMERA_FOVY)
    return spec


@functools.lru_cache(maxsize=16)
def _compiled(limits: tuple[tuple[float, float], ...], obstacles: tuple[Obstacle, ...]) -> mujoco.MjModel:
    return build_reacher_spec(np.asarray(limits), obstacles).compile()


def build_reacher_model(layout: Layout, obstacles: Sequence[Obstacle] = ()) -> mujoco.MjModel:
    """The compiled model (shared between layouts with the same joint ranges and obstacles: it does not
    depend on the layout's wall cells, which exist in joint space only)."""
    limits = tuple(tuple(float(v) for v in row) for row in joint_limits(layout))
    return copy.copy(_compiled(limits, tuple(obstacles)))


def cell_centres(layout: Layout) -> np.ndarray:
    """Joint configurations of every cell centre, shape (*layout.shape, 3)."""
    lim = joint_limits(layout)
    b = np.asarray(layout.block_size[:3], dtype=np.float64)
    axes = [lim[i, 0] + (np.arange(n) + 0.5) * b[i] for i, n in enumerate(layout.shape)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def collision_map(model: mujoco.MjModel, configs: np.ndarray) -> np.ndarray:
    """True where configuration `configs[..., :3]` puts an arm geom in contact with an obstacle geom
    (MuJoCo's own collision detection: set qpos, forward kinematics, `mj_collision`, then look at the
    contacts between arm geoms and obstacle geoms only)."""
    configs = np.asarray(configs, dtype=np.float64)
    arm = np.zeros(model.ngeom, dtype=bool)
    arm[[model.geom(n).id for n in ARM_GEOMS]] = True
    obst = np.array([model.geom(g).name.startswith("obstacle_") for g in range(model.ngeom)], dtype=bool)
    flat = configs.reshape(-1, 3)
    out = np.zeros(len(flat), dtype=bool)
    if obst.any():
        d = mujoco.MjData(model)
        for i, q in enumerate(flat):
            d.qpos[:3] = q
            mujoco.mj_kinematics(model, d)
            mujoco.mj_collision(model, d)
            n = d.ncon
            if n:
                g1 = d.contact.geom1[:n]
                g2 = d.contact.geom2[:n]
                hit = ((arm[g1] & obst[g2]) | (arm[g2] & obst[g1])) & (d.contact.dist[:n] < 0)
                out[i] = bool(hit.any())
    return out.reshape(configs.shape[:-1])


class Reacher3DEnv(HideGoalEnv):
    """A 3-joint reacher (Gymnasium's reacher plus a shoulder pitch) reaching joint configurations.

    Action: 3 motor commands in [-1, 1] (gear 30 N·m) for (yaw, pitch, elbow).

    Observation (15): joint angles (3, rad), joint velocities (3, rad/s), fingertip position relative to
    the shoulder (3, m), cos (3) and sin (3) of the joint angles. `controller_observation` drops the raw
    angles and the fingertip position (indices 0-2, 6-8) and keeps velocities and cos/sin (9 values): the
    configuration is this agent's planning position, like an ant's (x, y).

    Goal: `achieved_goal` = the 3 joint angles; `desired_goal` = the goal cell's centre configuration.
    Success: max_i |q_i - g_i| < π/12 rad (half a 2π/12 cell); subgoals within π/24. The episode starts
    at the start cell centre + U(±0.1) rad per joint, velocities U(±0.005) rad/s.
    Truncation at the layout's `max_steps` (200).

    Map: 12 x 12 x 12, one cell per layout block, axes (yaw, pitch, elbow); a cell is blocked (0) when the
    layout marks it a wall or when, with workspace obstacles (`obstacles=` a preset name, see
    `OBSTACLE_PRESETS`, or a list of (centre, half_size) boxes in the shoulder frame), the configuration
    at its centre collides. Layout walls exist in joint space only (no physical body: the arm is not
    stopped there); obstacles are physical. A layout whose start or goal cell collides is refused.

    Version history:
      v0: initial.
    """

    agent = "reacher"
    family = "reacher"
    layout_ndim = 3
    success_threshold = REACHER_SUCCESS_THRESHOLD
    frame_skip = REACHER_FRAME_SKIP
    map_cells_per_block = 1
    global_position_indices = REACHER_GLOBAL_POSITION_INDICES
    metadata = {"render_modes": ["rgb_array"],
                "render_fps": int(round(1.0 / (REACHER_TIMESTEP * REACHER_FRAME_SKIP)))}

    def __init__(self, layout="reacher-default", render_mode=None, *, obstacles=None, **kwargs):
        self.obstacles = resolve_obstacles(obstacles)
        self._collision_cache: dict = {}
        self._fk: tuple | None = None
        super().__init__(layout, render_mode, **kwargs)

    # ------------------------------------------------------------------ model and map
    def _wall_key(self, layout: Layout):
        return (layout.shape, layout.free.tobytes(), tuple(layout.block_size), self.obstacles)

    def _check_layout(self, layout: Layout) -> None:
        super()._check_layout(layout)
        if self.obstacles:
            blocked = self.collision_cells(layout)
            for name, cell in (("start", layout.start), ("goal", layout.goal)):
                if blocked[cell]:
                    raise EnvError(f"reacher: layout {layout.name}: the {name} configuration {cell} collides "
                                   "with an obstacle")

    def _build_model(self, layout: Layout) -> mujoco.MjModel:
        model = build_reacher_model(layout, self.obstacles)
        self._tip_body = model.body("fingertip").id  # the same in every model of this environment
        return model

    def collision_cells(self, layout: Layout, model: mujoco.MjModel | None = None) -> np.ndarray:
        """Bool array of layout.shape: True where the cell's centre configuration hits an obstacle."""
        key = (layout.shape, tuple(layout.block_size))
        if key not in self._collision_cache:
            model = model if model is not None else build_reacher_model(layout, self.obstacles)
            self._collision_cache[key] = collision_map(model, cell_centres(layout))
        return self._collision_cache[key]

    def _occupancy(self, layout: Layout) -> np.ndarray:
        return layout.free & ~self.collision_cells(layout)

    # ------------------------------------------------------------------ episode
    def _reset_agent(self, layout: Layout) -> None:
        d, rng = self.data, self.np_random
        lim = joint_limits(layout)
        q = self._start_world(layout) + rng.uniform(-REACHER_INIT_QPOS_NOISE, REACHER_INIT_QPOS_NOISE, size=3)
        d.qpos[:3] = np.clip(q, lim[:, 0], lim[:, 1])
        d.qvel[:3] = rng.uniform(-REACHER_INIT_QVEL_NOISE, REACHER_INIT_QVEL_NOISE, size=3)

    def _observation(self) -> np.ndarray:
        m, d = self.model, self.data
        q = d.qpos[:3]
        mujoco.mj_kinematics(m, d)  # after mj_step the positions lag the state by one substep
        tip = d.xpos[self._tip_body] - (0.0, 0.0, SHOULDER_HEIGHT)
        return np.concatenate((q, d.qvel[:3], tip, np.cos(q), np.sin(q)))

    def _achieved_goal(self) -> np.ndarray:
        return self.data.qpos[:3].copy()

    # ------------------------------------------------------------------ markers
    def fingertip(self, q) -> np.ndarray:
        """World position of the fingertip at configuration q (forward kinematics on a scratch copy)."""
        m = self.model
        if self._fk is None or self._fk[0] is not m:
            self._fk = (m, mujoco.MjData(m))
        data = self._fk[1]
        data.qpos[:3] = q
        mujoco.mj_kinematics(m, data)
        return data.xpos[m.body("fingertip").id].copy()

    def _marker_xyz(self, world: np.ndarray) -> np.ndarray:
        return self.fingertip(world)
