"""The rolling ball in a navigation maze: `hide/BallMaze-v0`."""

from __future__ import annotations

import os

import mujoco
import numpy as np
from dm_control import mjcf

from hidecli.envs.base import SUBGOAL_FRACTION, HideGoalEnv
from hidecli.envs.mazes import MazeModelBuilder
from hidecli.layouts import Layout

BALL_RADIUS = 0.75
BALL_MASS = 0.3  # point_mass.xml's mass
BALL_GEAR = 4.0  # force per unit action; with BALL_SLIDE_DAMPING 1 the top speed is 4 units/s (a block a second)
BALL_SLIDE_DAMPING = 1.0  # point_mass.xml's joint damping, kept
BALL_FRICTION = (1.0, 0.005, 0.0001)  # sliding, torsional, rolling (condim 6)
BALL_TIMESTEP = 0.02
BALL_FRAME_SKIP = 5
BALL_SUCCESS_THRESHOLD = 1.0  # L∞, world units (SPEC §3)
BALL_INIT_QUAT_NOISE = 0.1


def _point_mass_path() -> str:
    import dm_control

    return os.path.join(os.path.dirname(dm_control.__file__), "suite", "point_mass.xml")


def ball_mjcf() -> mjcf.RootElement:
    """dm_control's suite `point_mass.xml`, changed so that the point mass is a ball that rolls:

    * contacts enabled (the suite disables them); its arena (ground, 4 walls), target, cameras, light and
      skybox removed (the maze builder adds its own floor, light and camera);
    * the body gets a z slide (gravity loads the floor contact, so friction can roll it) and a ball joint;
      the x/y slides are made unlimited with damping 1; the new joints set `limited` and damping
      explicitly (the suite's default would make them limited hinges);
    * the geom becomes a sphere of radius 0.75 (fits 4-unit blocks), mass 0.3, friction (1, 0.005, 0.0001)
      with condim 6 (rolling friction);
    * the two tendon motors (t1 = x, t2 = y) push at the centre; their gear goes from 0.1 to 4.
    """
    root = mjcf.from_path(_point_mass_path())
    root.model = "hide_ball"
    root.option.timestep = BALL_TIMESTEP
    root.option.flag.contact = "enable"
    for name in ("ground", "wall_x", "wall_y", "wall_neg_x", "wall_neg_y", "target"):
        root.find("geom", name).remove()
    root.find("camera", "fixed").remove()
    root.find("light", "light").remove()
    root.find("texture", "skybox").remove()  # an 800 x 800 cube map: slow to compile, unseen from the top
    body = root.find("body", "pointmass")
    body.find("camera", "cam0").remove()
    body.pos = [0.0, 0.0, BALL_RADIUS]
    for name in ("root_x", "root_y"):
        j = body.find("joint", name)
        j.limited = False
        j.range = None
        j.damping = BALL_SLIDE_DAMPING
    body.insert("joint", 2, name="root_z", type="slide", axis=[0, 0, 1], limited=False, damping=0.0)
    body.insert("joint", 3, name="rot", type="ball", limited=False, damping=0.0)
    geom = body.find("geom", "pointmass")
    geom.size = [BALL_RADIUS]
    geom.mass = BALL_MASS
    geom.friction = list(BALL_FRICTION)
    geom.condim = 6
    for motor in root.actuator.motor:
        motor.gear = [BALL_GEAR]
    return root


BUILDER = MazeModelBuilder(ball_mjcf, goal_half=BALL_SUCCESS_THRESHOLD,
                           subgoal_half=BALL_SUCCESS_THRESHOLD * SUBGOAL_FRACTION)


class BallMazeEnv(HideGoalEnv):
    """A ball that rolls through a maze layout (SPEC §3), built from dm_control's PointMass (see
    `ball_mjcf` for every change).

    Physics: timestep 0.02 (Euler), frame skip 5 (0.1 s per action), 2 actions in ±1: the force along
    world x and y at the ball's centre (gear 4; top speed 4 units/s, time constant about 0.4 s). MuJoCo's
    contacts stop it at walls (no manual position rollback, unlike the authors' code). Joints: slides x,
    y, z then a ball joint (qpos 7, qvel 6).
    Observation (9, world frame): centre position (x, y, z), linear velocity (vx, vy, vz), angular
    velocity (wx, wy, wz). The orientation is left out: a uniform sphere's orientation does not matter.
    `achieved_goal` = (x, y); goal = the goal block centre. Success: max(|x - gx|, |y - gy|) < 1.0.
    `controller_observation` drops x, y (7 values). Map: 1 cell per world unit.
    Reset: at the start block centre, resting on the floor, at rest, orientation = identity + U(±0.1)
    normalised.

    Version history:
      v0: initial.
    """

    agent = "ball"
    family = "maze"
    layout_ndim = 2
    success_threshold = BALL_SUCCESS_THRESHOLD
    frame_skip = BALL_FRAME_SKIP
    map_cells_per_block = 4
    global_position_indices = (0, 1)
    marker_height = 0.02
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (BALL_TIMESTEP * BALL_FRAME_SKIP)))}

    def __init__(self, layout="complex-training", render_mode=None, **kwargs):
        self._w_buf = np.zeros(3)
        super().__init__(layout, render_mode, **kwargs)

    def _build_model(self, layout: Layout):
        return BUILDER.build(layout)

    def _reset_agent(self, layout: Layout) -> None:
        d = self.data
        d.qpos[0:2] = self._start_world(layout)
        d.qpos[2] = 0.0
        q = np.array([1.0, 0.0, 0.0, 0.0]) + self.np_random.uniform(-BALL_INIT_QUAT_NOISE, BALL_INIT_QUAT_NOISE, 4)
        d.qpos[3:7] = q / np.linalg.norm(q)
        d.qvel[:] = 0.0

    def _observation(self) -> np.ndarray:
        qpos, qvel = self.data.qpos, self.data.qvel
        out = np.empty(9)
        out[0:2] = qpos[0:2]
        out[2] = qpos[2] + BALL_RADIUS
        out[3:6] = qvel[0:3]
        mujoco.mju_rotVecQuat(self._w_buf, qvel[3:6], qpos[3:7])  # body-frame angular velocity -> world
        out[6:9] = self._w_buf
        return out

    def _achieved_goal(self) -> np.ndarray:
        return self.data.qpos[0:2].copy()
