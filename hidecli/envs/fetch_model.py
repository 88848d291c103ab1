"""The torque-driven Fetch arm on its table with the 9 x 9 table maze: the MuJoCo model of `hide/ArmPush-v0`.

Assets: the Fetch robot as gymnasium-robotics ships it (not its environment code, which fails under
mujoco 4): `gymnasium_robotics/envs/assets/fetch/push.xml`, which includes `fetch/shared.xml` (assets,
defaults, the mocap weld) and `fetch/robot.xml` (the robot), with the meshes of
`envs/assets/stls/fetch/*.stl` and the texture `envs/assets/textures/block.png`. The package is located
without importing it (importing it registers its own environments and prints a warning).

What is changed, with `mujoco.MjSpec` (no XML is written):

* The mocap body `robot0:mocap` and its weld to the gripper are deleted: nothing moves the arm but
  the motors.
* Fixed: the base (slides `robot0:slide0..2` removed; the base is placed where the authors' `push.py`
  put it, slides (0.05, 0.48, 0)), the torso lift (at 0), the head (pan, tilt at 0) and the two fingers
  (closed, at 0). The arm keeps its 7 hinges: shoulder_pan, shoulder_lift, upperarm_roll, elbow_flex,
  forearm_roll, wrist_flex, wrist_roll, with the stock joint damping 50 and armature 1 (forearm_roll:
  its own stiffness 10, damping 3.52, armature 2.75).
* 7 `motor` actuators on those hinges, `gear` = the Fetch URDF effort limit of the joint
  (`EFFORT_LIMITS`, N·m), control range [-1, 1] and `forcerange` = ± the same limit, so an action in
  [-1, 1]^7 is a torque in [-limit, +limit]. No position servos, no inverse kinematics.
* Gravity compensation (`gravcomp = 1`) on every body from `robot0:shoulder_pan_link` down, so the arm
  holds its pose at zero torque; the object is not compensated.
* The table `table0` is resized to half-size (0.40, 0.35, 0.20) centred at (1.15, 0.75, 0.20) so that it
  holds the maze (the stock table is too small; the authors used a 0.75-half-size table), top at z 0.4.
* The maze (facts §1.6): its centre is `MAZE_CENTRE`, the world origin of the environment. Block (r, c)
  of an nr x nc layout with block size (sx, sy, h) sits at x = C_x + (c + 0.5 - nc/2) sx,
  y = C_y + (nr/2 - r - 0.5) sy (row 0 is +y, the top of the map). A wall is a box of full size
  sx x sy x h standing on the table (for the default 0.05 x 0.05 x 0.03 m: 3 cm tall).
  One box is compiled for *every* block; a layout switches its walls on (collide, visible) and the
  others off (contype = conaffinity = 0, invisible, group 4) by editing a copy of one compiled template,
  so a new wall pattern costs a 5 ms model copy instead of a 110 ms compile.
* The object `object0` is the stock 5 cm cube (mass 2 kg) on a free joint.
* Added: mocap bodies `goal_marker` (green) and `subgoal_marker` (red) holding flat, non-colliding
  squares of half-size = the goal and the subgoal threshold; a top-down camera `topdown` above the maze
  centre (image up = +y).
"""

from __future__ import annotations

import copy
import functools
import importlib.util
from pathlib import Path

import mujoco
import numpy as np

from hidecli.errors import EnvError

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "upperarm_roll", "elbow_flex", "forearm_roll",
              "wrist_flex", "wrist_roll")
# Effort limits of the Fetch URDF (fetch_description/robots/fetch.urdf), N·m, in ARM_JOINTS order.
EFFORT_LIMITS = (33.82, 131.76, 76.94, 66.18, 29.35, 25.70, 7.36)
# Initial arm pose of the authors' push.py (facts §1.6): the gripper starts 9 cm above the table top,
# 29 cm in front of the maze centre (outside the maze, on the robot's side), clear of every wall.
INITIAL_ARM_QPOS = (-0.05, -0.95, 0.0, 1.8, 0.0, 1.0, 0.0)
BASE_SLIDES = (0.05, 0.48, 0.0)  # where the authors' push.py put the mobile base
MAZE_CENTRE = np.array([1.09944425, 0.7441, 0.4], dtype=np.float64)  # C of facts §1.6 in x, y; z = table top
TABLE_TOP = 0.4
TABLE_POS = (1.15, 0.75, 0.2)
TABLE_HALF = (0.40, 0.35, 0.2)
TABLE_XY_MIN = np.array([TABLE_POS[0] - TABLE_HALF[0], TABLE_POS[1] - TABLE_HALF[1]])
TABLE_XY_MAX = np.array([TABLE_POS[0] + TABLE_HALF[0], TABLE_POS[1] + TABLE_HALF[1]])
OBJECT_HALF = 0.025  # the stock 5 cm cube
TIMESTEP = 0.002
N_SUBSTEPS = 20
WALL_RGBA = (0.35, 0.22, 0.12, 1.0)  # dark wood on the white table
GOAL_RGBA = (0.1, 0.8, 0.2, 0.6)
SUBGOAL_RGBA = (0.9, 0.15, 0.1, 0.6)
HIDDEN_GROUP = 4  # geom group of switched-off walls (not drawn by default)
CAMERA_HEIGHT = 0.75  # above the table top
CAMERA_FOVY = 45.0
GRIP_SITE = "robot0:grip"
OBJECT_JOINT = "object0:joint"
OBJECT_BODY = "object0"
_FIXED_JOINTS = ("robot0:slide0", "robot0:slide1", "robot0:slide2", "robot0:torso_lift_joint",
                 "robot0:head_pan_joint", "robot0:head_tilt_joint", "robot0:r_gripper_finger_joint",
                 "robot0:l_gripper_finger_joint")


def fetch_assets_dir() -> Path:
    """`gymnasium_robotics/envs/assets` (found without importing gymnasium_robotics)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise EnvError("arm: the Fetch model comes from the package gymnasium-robotics, which is not installed "
                       "(pip install gymnasium-robotics)")
    path = Path(list(spec.submodule_search_locations)[0]) / "envs" / "assets"
    if not (path / "fetch" / "push.xml").exists():
        raise EnvError(f"arm: {path / 'fetch' / 'push.xml'} is missing from gymnasium-robotics")
    return path


def wall_name(r: int, c: int) -> str:
    return f"wall_{r}_{c}"


def block_xy(shape: tuple[int, int], block_size, r: float, c: float) -> tuple[float, float]:
    """Maze-frame (x, y) of the centre of block (r, c) (row 0 = +y)."""
    nr, nc = shape
    return (c + 0.5 - nc / 2.0) * block_size[0], (nr / 2.0 - r - 0.5) * block_size[1]


def _descendants(body):
    yield body
    for child in body.bodies:
        yield from _descendants(child)


def build_fetch_spec(shape: tuple[int, int], block_size, goal_half: float, subgoal_half: float) -> mujoco.MjSpec:
    """The MjSpec of the arm task with one (switchable) wall box per block of an nr x nc maze."""
    spec = mujoco.MjSpec.from_file(str(fetch_assets_dir() / "fetch" / "push.xml"))
    spec.modelname = "hide_arm_push"
    spec.option.timestep = TIMESTEP
    for eq in list(spec.equalities):
        spec.delete(eq)
    spec.delete(spec.body("robot0:mocap"))
    for name in _FIXED_JOINTS:
        spec.delete(spec.joint(name))
    base = spec.body("robot0:base_link")
    base.pos = np.asarray(base.pos) + np.asarray(BASE_SLIDES)
    for name in ("floor0",):  # the stock target site lives on this body; hide draws its own markers
        spec.delete(spec.body(name))

    for joint, limit in zip(ARM_JOINTS, EFFORT_LIMITS):
        act = spec.add_actuator(name=joint, target=f"robot0:{joint}_joint", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.gear[0] = limit
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-1.0, 1.0]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-limit, limit]
    for body in _descendants(spec.body("robot0:shoulder_pan_link")):
        body.gravcomp = 1.0

    table = spec.body("table0")
    table.pos = TABLE_POS
    table.first_geom().size = TABLE_HALF

    world = spec.worldbody
    spec.add_material(name="hide_wall_mat", specular=0.0, shininess=0.0, reflectance=0.0)
    cx, cy, cz = MAZE_CENTRE
    sx, sy, h = (float(v) for v in block_size)
    nr, nc = shape
    for r in range(nr):
        for c in range(nc):
            x, y = block_xy(shape, block_size, r, c)
            world.add_geom(name=wall_name(r, c), type=mujoco.mjtGeom.mjGEOM_BOX,
                           pos=[cx + x, cy + y, cz + h / 2.0], size=[sx / 2.0, sy / 2.0, h / 2.0],
                           rgba=WALL_RGBA, material="hide_wall_mat", contype=1, conaffinity=1, condim=3)
    for name, half, rgba in (("goal_marker", goal_half, GOAL_RGBA), ("subgoal_marker", subgoal_half, SUBGOAL_RGBA)):
        # compiled in the scene (a far-away position would inflate the model's extent, and with it the
        # renderer's near clipping plane); the environment moves the markers at reset
        marker = world.add_body(name=name, mocap=True, pos=[cx, cy, cz + 0.001])
        marker.add_geom(name=f"{name}_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, 0.0005],
                        rgba=rgba, contype=0, conaffinity=0, group=1, mass=0.0)
    world.add_camera(name="topdown", pos=[cx, cy, cz + CAMERA_HEIGHT], quat=[1.0, 0.0, 0.0, 0.0], fovy=CAMERA_FOVY)
    return spec


@functools.lru_cache(maxsize=8)
def _template(shape: tuple[int, int], block_size: tuple[float, float, float], goal_half: float,
              subgoal_half: float) -> mujoco.MjModel:
    return build_fetch_spec(shape, block_size, goal_half, subgoal_half).compile()


def build_arm_model(free: np.ndarray, block_size, goal_half: float, subgoal_half: float) -> mujoco.MjModel:
    """A compiled model whose wall boxes are on exactly where `free` (bool, (rows, cols)) is False."""
    free = np.asarray(free, dtype=bool)
    template = _template(tuple(int(n) for n in free.shape), tuple(float(v) for v in block_size),
                         float(goal_half), float(subgoal_half))
    model = copy.copy(template)
    for (r, c), is_free in np.ndenumerate(free):
        g = model.geom(wall_name(r, c)).id
        if is_free:
            model.geom_contype[g] = 0
            model.geom_conaffinity[g] = 0
            model.geom_rgba[g, 3] = 0.0
            model.geom_group[g] = HIDDEN_GROUP
    return model


def wall_mask(model: mujoco.MjModel, shape: tuple[int, int]) -> np.ndarray:
    """Which wall boxes of a compiled model are active (collide), as a bool (rows, cols) array."""
    out = np.zeros(shape, dtype=bool)
    for r in range(shape[0]):
        for c in range(shape[1]):
            g = model.geom(wall_name(r, c)).id
            out[r, c] = bool(model.geom_contype[g] or model.geom_conaffinity[g])
    return out
