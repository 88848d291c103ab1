"""The ant in a navigation maze: `hide/AntMaze-v0`."""

from __future__ import annotations

import numpy as np
from dm_control import mjcf

from hidecli.envs.base import SUBGOAL_FRACTION, HideGoalEnv
from hidecli.envs.mazes import MazeModelBuilder
from hidecli.layouts import Layout

ANT_GEAR = 16.0
ANT_TIMESTEP = 0.02
ANT_FRAME_SKIP = 10
ANT_SUCCESS_THRESHOLD = 1.0  # L∞, world units (SPEC §3)
ANT_INIT_QPOS_NOISE = 0.1  # uniform ±0.1 on all 15 qpos entries
ANT_INIT_QVEL_NOISE = 0.1  # 0.1 * N(0, 1) on all 14 qvel entries

# The rllab/HAC ant, written from its description (facts §1.4): a 0.25 sphere torso on a free joint at
# z 0.75, four legs of capsules (radius 0.08; aux 0.2√2, leg 0.2√2, foot 0.4√2), hips about z (±30°),
# ankles about (∓1, 1, 0); joint defaults armature 1, damping 1, limited; geom friction (1, 0.5, 0.5),
# density 5, conaffinity 0 (the floor and walls carry conaffinity 1). Motors: gear 16, ctrl ±1, in the
# authors' order hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3.
_LEGS = (  # (n, direction in the plane, ankle axis, ankle range in degrees)
    (1, (1, 1), (-1, 1, 0), (30, 70)),
    (2, (-1, 1), (1, 1, 0), (-70, -30)),
    (3, (-1, -1), (-1, 1, 0), (-70, -30)),
    (4, (1, -1), (1, 1, 0), (30, 70)),
)


def _ant_xml() -> str:
    legs = []
    for n, (dx, dy), axis, (lo, hi) in _LEGS:
        a = (0.2 * dx, 0.2 * dy)
        f = (0.4 * dx, 0.4 * dy)
        legs.append(f"""
      <body name="leg_{n}" pos="0 0 0">
        <geom name="aux_{n}_geom" type="capsule" fromto="0 0 0 {a[0]} {a[1]} 0"/>
        <body name="aux_{n}" pos="{a[0]} {a[1]} 0">
          <joint name="hip_{n}" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="leg_{n}_geom" type="capsule" fromto="0 0 0 {a[0]} {a[1]} 0"/>
          <body name="foot_{n}" pos="{a[0]} {a[1]} 0">
            <joint name="ankle_{n}" type="hinge" pos="0 0 0" axis="{axis[0]} {axis[1]} {axis[2]}" range="{lo} {hi}"/>
            <geom name="foot_{n}_geom" type="capsule" fromto="0 0 0 {f[0]} {f[1]} 0"/>
          </body>
        </body>
      </body>""")
    motors = "".join(f'\n    <motor name="{j}_{n}" joint="{j}_{n}" gear="{ANT_GEAR:g}" ctrlrange="-1 1" ctrllimited="true"/>'
                     for n in (4, 1, 2, 3) for j in ("hip", "ankle"))
    return f"""<mujoco model="hide_ant">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="{ANT_TIMESTEP:g}" integrator="RK4"/>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom condim="3" density="5.0" friction="1 0.5 0.5" margin="0.01" contype="1" conaffinity="0"
          size="0.08" rgba="0.8 0.6 0.4 1"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom name="torso_geom" type="sphere" size="0.25" pos="0 0 0"/>{"".join(legs)}
    </body>
  </worldbody>
  <actuator>{motors}
  </actuator>
</mujoco>"""


def ant_mjcf() -> mjcf.RootElement:
    """The ant alone, as an mjcf tree."""
    return mjcf.from_xml_string(_ant_xml())


BUILDER = MazeModelBuilder(ant_mjcf, goal_half=ANT_SUCCESS_THRESHOLD,
                           subgoal_half=ANT_SUCCESS_THRESHOLD * SUBGOAL_FRACTION)


class AntMazeEnv(HideGoalEnv):
    """The rllab/HAC ant navigating a maze layout (SPEC §3, facts §1.4).

    Physics: timestep 0.02 (RK4, as the authors), frame skip 10 (0.2 s per action), 8 motors with gear 16
    and control ±1 (actuator order hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3).
    Observation (29): qpos (x, y, z, quaternion w x y z, 8 joint angles in the order hip_1, ankle_1, ...,
    hip_4, ankle_4) then qvel (3 linear, 3 angular, 8 joint). `achieved_goal` = torso (x, y); goal = the
    goal block centre, exactly. Success: max(|x - gx|, |y - gy|) < 1.0. `controller_observation` drops
    qpos[0:2] (27 values). Map: 1 cell per world unit (24 x 24 for the 6 x 6 complex maze).
    Reset: qpos = qpos0 + U(±0.1) on all entries, quaternion renormalised (the authors did not), qvel =
    0.1·N(0, 1), then (x, y) = the start block centre.

    Version history:
      v0: initial.
    """

    agent = "ant"
    family = "maze"
    layout_ndim = 2
    success_threshold = ANT_SUCCESS_THRESHOLD
    frame_skip = ANT_FRAME_SKIP
    map_cells_per_block = 4
    global_position_indices = (0, 1)
    marker_height = 0.02
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (ANT_TIMESTEP * ANT_FRAME_SKIP)))}

    def __init__(self, layout="complex-training", render_mode=None, **kwargs):
        super().__init__(layout, render_mode, **kwargs)

    def _build_model(self, layout: Layout):
        return BUILDER.build(layout)

    def _reset_agent(self, layout: Layout) -> None:
        m, d, rng = self.model, self.data, self.np_random
        qpos = m.qpos0 + rng.uniform(-ANT_INIT_QPOS_NOISE, ANT_INIT_QPOS_NOISE, size=m.nq)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        qpos[0:2] = self._start_world(layout)
        d.qpos[:] = qpos
        d.qvel[:] = ANT_INIT_QVEL_NOISE * rng.standard_normal(m.nv)

    def _observation(self) -> np.ndarray:
        return np.concatenate((self.data.qpos, self.data.qvel))

    def _achieved_goal(self) -> np.ndarray:
        return self.data.qpos[0:2].copy()
