"""Building a navigation maze into an mjcf model: floor, wall boxes, goal/subgoal markers, top-down camera.

World frame (facts §1.1, HAC mode): the origin is the maze centre; block (row r from the top, col c) of an
nr x nc maze with block size S has its centre at x = (c + 0.5) S - nc S / 2, y = nr S / 2 - (r + 0.5) S.
Walls are boxes 2 units tall (half-size S/2, S/2, 1 centred at z = 1). Adjacent wall blocks are merged
into fewer, larger boxes (greedy rectangles), which keeps the contact broad phase cheaper.
Markers are sites on mocap bodies, so they never collide and never change the dynamics.
"""

from __future__ import annotations

import math
from typing import Callable

import mujoco
import numpy as np
from dm_control import mjcf

from hidecli.envs.base import GOAL_MARKER, SUBGOAL_MARKER, TOPDOWN_CAMERA, HIDDEN_Z
from hidecli.layouts import Layout

WALL_HEIGHT = 2.0
WALL_RGBA = (0.25, 0.27, 0.32, 1.0)
GOAL_RGBA = (0.1, 0.8, 0.2, 0.6)
SUBGOAL_RGBA = (0.9, 0.15, 0.1, 0.6)
MARKER_THICKNESS = 0.02
CAMERA_FOVY = 45.0


def maze_extent(layout: Layout) -> tuple[float, float]:
    """World extent (Lx, Ly) of a 2-D maze layout."""
    nr, nc = layout.shape
    return nc * layout.block_size[0], nr * layout.block_size[1]


def block_centre_xy(layout: Layout, r: float, c: float) -> tuple[float, float]:
    """World (x, y) of the centre of block (r, c) (row from the top)."""
    nr, nc = layout.shape
    sx, sy = layout.block_size[0], layout.block_size[1]
    return (c + 0.5) * sx - nc * sx / 2.0, nr * sy / 2.0 - (r + 0.5) * sy


def wall_rectangles(free: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the wall cells (free == False) by disjoint rectangles (r0, c0, r1, c1), inclusive, greedily:
    take the longest horizontal run starting at the first uncovered wall cell, then extend it downwards
    while the whole run stays wall and uncovered."""
    wall = ~np.asarray(free, dtype=bool)
    covered = np.zeros_like(wall)
    nr, nc = wall.shape
    rects = []
    for r in range(nr):
        c = 0
        while c < nc:
            if not wall[r, c] or covered[r, c]:
                c += 1
                continue
            c1 = c
            while c1 + 1 < nc and wall[r, c1 + 1] and not covered[r, c1 + 1]:
                c1 += 1
            r1 = r
            while r1 + 1 < nr and wall[r1 + 1, c:c1 + 1].all() and not covered[r1 + 1, c:c1 + 1].any():
                r1 += 1
            covered[r:r1 + 1, c:c1 + 1] = True
            rects.append((r, c, r1, c1))
            c = c1 + 1
    return rects


def add_maze(root: mjcf.RootElement, layout: Layout, *, goal_half: float, subgoal_half: float) -> None:
    """Add the floor, the walls of `layout`, the goal and subgoal markers (flat squares of half-width
    `goal_half`/`subgoal_half`: the L∞ success boxes) and the top-down camera to `root`."""
    add_maze_fixtures(root, layout, goal_half=goal_half, subgoal_half=subgoal_half)
    add_walls(root, layout)


def _wall_boxes(layout: Layout):
    """(name, pos, half-size) of the merged wall boxes of `layout`."""
    sx, sy = layout.block_size[0], layout.block_size[1]
    for k, (r0, c0, r1, c1) in enumerate(wall_rectangles(layout.free)):
        x0, y0 = block_centre_xy(layout, r0, c0)
        x1, y1 = block_centre_xy(layout, r1, c1)
        yield (f"wall_{k}", [(x0 + x1) / 2, (y0 + y1) / 2, WALL_HEIGHT / 2],
               [(c1 - c0 + 1) * sx / 2, (r1 - r0 + 1) * sy / 2, WALL_HEIGHT / 2])


_WALL_ATTRS = {"type": "box", "rgba": WALL_RGBA, "contype": 1, "conaffinity": 1, "condim": 3}


def add_walls(root: mjcf.RootElement, layout: Layout) -> None:
    """The wall boxes of `layout` (merged blocks, 2 units tall) in `root`'s worldbody."""
    for name, pos, size in _wall_boxes(layout):
        root.worldbody.add("geom", name=name, pos=pos, size=size, **_WALL_ATTRS)


def add_maze_fixtures(root: mjcf.RootElement, layout: Layout, *, goal_half: float, subgoal_half: float,
                      floor_rgba=(0.92, 0.92, 0.9, 1.0)) -> None:
    """Everything of a maze but its walls (it depends only on the maze's size): floor, goal and subgoal
    markers, top-down camera and light."""
    lx, ly = maze_extent(layout)
    wb = root.worldbody
    root.asset.add("texture", name="hide_grid", type="2d", builtin="checker", width=256, height=256,
                   rgb1=floor_rgba[:3], rgb2=[0.82 * v for v in floor_rgba[:3]])
    root.asset.add("material", name="hide_floor", texture="hide_grid",
                   texrepeat=[layout.shape[1] / 2, layout.shape[0] / 2], reflectance=0.0)
    wb.add("geom", name="floor", type="plane", pos=[0, 0, 0], size=[lx / 2, ly / 2, 0.1],
           material="hide_floor", rgba=[1, 1, 1, 1], contype=1, conaffinity=1, condim=3)
    for name, half, rgba in ((GOAL_MARKER, goal_half, GOAL_RGBA), (SUBGOAL_MARKER, subgoal_half, SUBGOAL_RGBA)):
        body = wb.add("body", name=name, mocap=True, pos=[0, 0, HIDDEN_Z])
        body.add("site", name=f"{name}_site", type="box", size=[half, half, MARKER_THICKNESS], rgba=rgba)
    # a fixed camera looking straight down (image up = +y, right = +x) that sees the whole maze
    span = max(lx, ly) * 1.04
    height = WALL_HEIGHT + (span / 2) / math.tan(math.radians(CAMERA_FOVY) / 2)
    wb.add("camera", name=TOPDOWN_CAMERA, pos=[0, 0, height], xyaxes=[1, 0, 0, 0, 1, 0], fovy=CAMERA_FOVY)
    wb.add("light", name="hide_top_light", pos=[0, 0, height], dir=[0, 0, -1], directional=True,
           diffuse=[0.45, 0.45, 0.45], specular=[0.0, 0.0, 0.0])
    root.visual.headlight.ambient = [0.25, 0.25, 0.25]
    root.visual.headlight.diffuse = [0.2, 0.2, 0.2]
    root.visual.headlight.specular = [0.0, 0.0, 0.0]
    root.visual.map.zfar = max(float(getattr(root.visual.map, "zfar", 50) or 50), 4 * height)


class MazeModelBuilder:
    """Compiles agent-in-maze models quickly (random-500 evaluation builds one per episode).

    The agent and the maze fixtures go through dm_control's mjcf once per maze size (`agent_root()`
    returns a fresh mjcf root of the agent; `add_maze_fixtures` is applied to it); each wall pattern then
    only adds its wall boxes, written as the same MJCF `add_walls` would produce, and is compiled by
    MuJoCo directly. mjcf's Python parse/serialise costs ~30 ms a model; this path ~3 ms.
    """

    def __init__(self, agent_root: Callable[[], mjcf.RootElement], *, goal_half: float, subgoal_half: float):
        self._agent_root = agent_root
        self._goal_half = goal_half
        self._subgoal_half = subgoal_half
        self._templates: dict = {}

    def mjcf_root(self, layout: Layout) -> mjcf.RootElement:
        """The full mjcf tree of the agent in `layout` (the slow, reference path)."""
        root = self._agent_root()
        add_maze(root, layout, goal_half=self._goal_half, subgoal_half=self._subgoal_half)
        return root

    def build(self, layout: Layout) -> mujoco.MjModel:
        key = (layout.shape, tuple(layout.block_size))
        tpl = self._templates.get(key)
        if tpl is None:
            root = self._agent_root()
            add_maze_fixtures(root, layout, goal_half=self._goal_half, subgoal_half=self._subgoal_half)
            xml = root.to_xml_string()
            if xml.count("</worldbody>") != 1:
                raise RuntimeError("internal: cannot find the worldbody of the maze template")
            # mjcf names the top default class "/" and writes class="/" on every element it emits
            cls = ' class="/"' if 'class="/"' in xml else ""
            tpl = self._templates[key] = (xml, root.get_assets(), cls)
        xml, assets, cls = tpl
        walls = "".join(
            f'<geom name="{name}"{cls} type="box" pos="{_fmt(pos)}" size="{_fmt(size)}" rgba="{_fmt(WALL_RGBA)}" '
            f'contype="1" conaffinity="1" condim="3"/>' for name, pos, size in _wall_boxes(layout))
        return mujoco.MjModel.from_xml_string(xml.replace("</worldbody>", walls + "</worldbody>"), assets=assets)


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def compile_mjcf(root: mjcf.RootElement) -> mujoco.MjModel:
    """Compile an mjcf tree into a plain `mujoco.MjModel` (stepped with `mujoco.mj_step`, not dm_control's
    Physics, which is ~5x slower per step)."""
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
