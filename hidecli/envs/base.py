"""The goal-conditioned MuJoCo environment base shared by every hide agent (SPEC §3).

`HideGoalEnv` holds everything that is not agent-specific: layouts (one or a set, cycled one per reset),
the compiled-model cache, the dict observation with the planning map, the sparse L∞ reward, truncation,
the world <-> map projection, the subgoal marker and top-down rendering. An agent module (`ant.py`,
`ball.py`, `arm.py`, `reacher.py`) subclasses it and only describes its body.

Subclass contract
=================

Class attributes (set them; the defaults are shown)::

    agent = ""                      # short name used in messages: "ant", "ball", "arm", "reacher"
    family = "maze"                 # the Layout.family this agent accepts
    layout_ndim = 2                 # the Layout.ndim this agent accepts (2 or 3)
    success_threshold = 1.0         # end-goal L∞ threshold in world units (ONE constant per env)
    frame_skip = 1                  # mj_step calls per env step
    map_cells_per_block = 1         # map resolution: map cells per layout block and axis
    global_position_indices = ()    # indices of `observation` that controller_observation drops
    metadata = {"render_modes": ["rgb_array"], "render_fps": ...}

Methods a subclass MUST implement::

    _build_model(self, layout) -> mujoco.MjModel
        Compile the model for this layout's *walls* (it is cached by `_wall_key`; start and goal must not
        be baked in). It must contain a mocap body named GOAL_MARKER ("goal_marker"), and should contain
        a mocap body SUBGOAL_MARKER ("subgoal_marker") and a fixed camera TOPDOWN_CAMERA ("topdown").
        Marker geoms must not collide (contype = conaffinity = 0).
    _reset_agent(self, layout) -> None
        Called after `mj_resetData`: write `self.data.qpos`/`qvel` (and anything else) for the start of an
        episode. Draw randomness ONLY from `self.np_random`. The base calls `mj_forward` afterwards.
    _observation(self) -> np.ndarray
        The full body state, a NEW float64 1-D array (it is returned to the user as is).
    _achieved_goal(self) -> np.ndarray
        The planning position in world units, a NEW float64 array of shape (d,).

Methods a subclass MAY override (defaults suit a 2-D maze centred on the world origin)::

    _projection(layout) -> (A, b)       map = A @ world + b; A is (ndim, d) and invertible (ndim == d).
                                        Default: grid centred at the world origin; 2-D: col <-> +x,
                                        row <-> -y (row 0 at the top); 3-D: (slice, row, col) <-> world
                                        axes (0, 1, 2), no flip.
    _occupancy(layout) -> bool array    map_shape, True = free. Default: `layout.free` upsampled.
    _goal_world(layout), _start_world(layout)
                                        Default: the world position of the goal/start block centre.
    _wall_key(layout) -> hashable       Default: (shape, free bytes, block_size).
    _apply_action(action) -> None       Default: clip to the actuator ctrlrange into `data.ctrl`.
    _terminated_extra() -> bool         Default False (the arm ends when the object leaves the view).
    _marker_xyz(world) -> (3,) array    Where a marker for a world position is drawn. Default (x, y, z0).
    controller_observation(obs_vec)     Default drops `global_position_indices` (works batched).

What the base provides (stable names)::

    reset(seed=, options={"layout": index | name | Layout}), step(action), render(), close()
    render_frame(width=None, height=None)     the top-down picture whatever render_mode is
    compute_reward(achieved, desired, info)   vectorised: 0.0 where max_i |a_i - d_i| < threshold else -1.0
    compute_terminated(...), compute_truncated(...), is_success(achieved, desired) (vectorised bool)
    proj(world) -> map, proj_inv(map) -> world      affine, exact inverses, batched over leading axes
    proj_vec(world_delta), proj_inv_vec(map_delta)  the same for displacements (the seam's relative subgoal)
    map_cell(world) -> index tuple                   the map cell holding a world position (clipped)
    block_centre(index) -> world                     the world position of a layout block centre
    controller_observation(obs_vec), set_subgoal(world_or_None)
    attributes: model, data (current mujoco MjModel/MjData), layout, layouts, layout_index, goal (world),
                subgoal (world or None), map_shape, success_threshold, subgoal_threshold, elapsed_steps,
                terminate_on_success, observation_dim, goal_dim, controller_observation_dim

Observation (dict): `observation` float64 body state; `achieved_goal`, `desired_goal` float64 world
planning positions; `map` float32 (3, *map_shape): 0 occupancy (1 free / 0 wall), 1 goal one-hot,
2 agent one-hot. Reward 0 on success else -1; `terminated` on success (unless
`terminate_on_success=False`) or `_terminated_extra()`; `truncated` at `layout.max_steps` steps.
info: `is_success`, `layout` (name), `layout_index` (index in `layouts`, -1 for a Layout passed in options).

Layout sets: without `options["layout"]`, reset k uses `layouts[k % len(layouts)]` of this instance
(seeding does not move the cycle; an explicit options layout does not advance it). All layouts of a set
must give the same map shape (the observation space is fixed).
"""

from __future__ import annotations

import atexit
import collections
import math
import os
import weakref
from typing import Any, Hashable, Sequence

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from hidecli.errors import EnvError, HideError
from hidecli.layouts import Layout, load_layouts

GOAL_MARKER = "goal_marker"
SUBGOAL_MARKER = "subgoal_marker"
TOPDOWN_CAMERA = "topdown"
HIDDEN_Z = -50.0  # a hidden marker is moved far below the floor
SUBGOAL_FRACTION = 0.5  # subgoals are reached within half the end-goal threshold (SPEC §3)

_RENDERING: "weakref.WeakSet[HideGoalEnv]" = weakref.WeakSet()


@atexit.register
def _close_renderers() -> None:  # GL contexts freed at interpreter shutdown fail noisily
    for env in list(_RENDERING):
        env._close_renderer()


class HideGoalEnv(gym.Env):
    """Base class of hide's goal-conditioned MuJoCo environments; see the module docstring for the contract."""

    agent: str = ""
    family: str = "maze"
    layout_ndim: int = 2
    success_threshold: float = 1.0
    frame_skip: int = 1
    map_cells_per_block: int = 1
    global_position_indices: tuple[int, ...] = ()
    marker_height: float = 0.5
    model_cache_size: int = 64
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    # ------------------------------------------------------------------ construction
    def __init__(self, layout: "str | os.PathLike | Layout | Sequence[Layout]", render_mode: str | None = None,
                 *, terminate_on_success: bool = True, render_width: int = 480, render_height: int = 480):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvError(f"{self.agent}: render_mode {render_mode!r} is not one of "
                           f"{', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self.terminate_on_success = bool(terminate_on_success)
        layouts = load_layouts(list(layout) if isinstance(layout, (list, tuple)) else layout)
        if not layouts:
            raise EnvError(f"{self.agent}: empty layout set")
        for lay in layouts:
            self._check_layout(lay)
        shapes = {self._map_shape_of(lay) for lay in layouts}
        if len(shapes) != 1:
            raise EnvError(f"{self.agent}: the layouts of a set must share one map shape, got "
                           f"{', '.join(str(s) for s in sorted(shapes))}")
        self.layouts: list[Layout] = layouts
        self.map_shape: tuple[int, ...] = shapes.pop()
        self._next_layout = 0
        self._cache: "collections.OrderedDict[Hashable, _ModelEntry]" = collections.OrderedDict()
        self._entry: _ModelEntry | None = None
        self._renderer = None
        self._renderer_model = None
        self.subgoal: np.ndarray | None = None
        self.elapsed_steps = 0
        self.layout_index = 0

        self._activate(layouts[0])
        self.layout = layouts[0]
        mujoco.mj_resetData(self.model, self.data)
        self._set_goal(layouts[0])
        mujoco.mj_forward(self.model, self.data)
        obs0 = np.asarray(self._observation())
        ag0 = np.asarray(self._achieved_goal())
        self.observation_dim = int(obs0.shape[0])
        self.goal_dim = int(ag0.shape[0])
        keep = [i for i in range(self.observation_dim) if i not in set(self.global_position_indices)]
        self._ctrl_keep = np.asarray(keep, dtype=np.intp)
        self.controller_observation_dim = len(keep)
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(-np.inf, np.inf, obs0.shape, np.float64),
            "achieved_goal": spaces.Box(-np.inf, np.inf, ag0.shape, np.float64),
            "desired_goal": spaces.Box(-np.inf, np.inf, ag0.shape, np.float64),
            "map": spaces.Box(0.0, 1.0, (3, *self.map_shape), np.float32),
        })
        self.action_space = self._make_action_space()

    def _make_action_space(self) -> spaces.Box:
        rng = np.asarray(self.model.actuator_ctrlrange, dtype=np.float32)
        return spaces.Box(rng[:, 0].copy(), rng[:, 1].copy(), (self.model.nu,), np.float32)

    # ------------------------------------------------------------------ subclass hooks (see module doc)
    def _build_model(self, layout: Layout) -> mujoco.MjModel:
        raise NotImplementedError

    def _reset_agent(self, layout: Layout) -> None:
        raise NotImplementedError

    def _observation(self) -> np.ndarray:
        raise NotImplementedError

    def _achieved_goal(self) -> np.ndarray:
        raise NotImplementedError

    def _check_layout(self, layout: Layout) -> None:
        if layout.family != self.family or layout.ndim != self.layout_ndim:
            raise EnvError(f"{self.agent} needs a {self.layout_ndim}-D {self.family} layout; "
                           f"{layout.name} is a {layout.ndim}-D {layout.family} layout")

    def _wall_key(self, layout: Layout) -> Hashable:
        return (layout.shape, layout.free.tobytes(), tuple(layout.block_size))

    def _map_shape_of(self, layout: Layout) -> tuple[int, ...]:
        k = self.map_cells_per_block
        return tuple(int(n) * k for n in layout.shape)

    def _projection(self, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
        k = self.map_cells_per_block
        shape = self._map_shape_of(layout)
        if layout.ndim == 2:
            rx = layout.block_size[0] / k  # world units per map cell along x (columns)
            ry = layout.block_size[1] / k  # ... along y (rows, flipped)
            A = np.array([[0.0, -1.0 / ry], [1.0 / rx, 0.0]])
            b = np.array([shape[0] / 2.0, shape[1] / 2.0])
            return A, b
        r = np.asarray(layout.block_size[: layout.ndim], dtype=np.float64) / k
        A = np.diag(1.0 / r)
        b = np.asarray(shape, dtype=np.float64) / 2.0
        return A, b

    def _occupancy(self, layout: Layout) -> np.ndarray:
        k = self.map_cells_per_block
        free = layout.free
        for ax in range(free.ndim):
            free = np.repeat(free, k, axis=ax)
        return free

    def _goal_world(self, layout: Layout) -> np.ndarray:
        return self.block_centre(layout.goal)

    def _start_world(self, layout: Layout) -> np.ndarray:
        return self.block_centre(layout.start)

    def _apply_action(self, action) -> None:
        np.clip(action, self._ctrl_lo, self._ctrl_hi, out=self.data.ctrl)

    def _terminated_extra(self) -> bool:
        return False

    def _marker_xyz(self, world: np.ndarray) -> np.ndarray:
        return np.array([world[0], world[1], self.marker_height], dtype=np.float64)

    # ------------------------------------------------------------------ model cache / activation
    def _activate(self, layout: Layout) -> None:
        key = self._wall_key(layout)
        entry = self._cache.get(key)
        if entry is None:
            model = self._build_model(layout)
            entry = _ModelEntry(model, layout, self)
            self._cache[key] = entry
            while len(self._cache) > self.model_cache_size:
                old_key, old = self._cache.popitem(last=False)
                if old is self._entry:  # never evict the active one
                    self._cache[old_key] = old
                    self._cache.move_to_end(old_key, last=False)
                    break
        else:
            self._cache.move_to_end(key)
        if entry is not self._entry:
            self._entry = entry
            self.model = entry.model
            self.data = entry.data
            self._ctrl_lo = entry.ctrl_lo
            self._ctrl_hi = entry.ctrl_hi
            self._A, self._b, self._Ainv = entry.A, entry.b, entry.Ainv
            self._map = np.zeros((3, *self.map_shape), dtype=np.float32)
            self._map[0] = entry.occupancy
            self._map_flat = self._map.reshape(3, -1)
            self._strides = np.array([int(np.prod(self.map_shape[i + 1:])) for i in range(len(self.map_shape))],
                                     dtype=np.int64)
            self._hi_idx = np.asarray(self.map_shape, dtype=np.int64) - 1
            self._cell_rows = [(self._A[i].tolist(), float(self._b[i]), int(self._hi_idx[i]), int(self._strides[i]))
                               for i in range(len(self.map_shape))]
            self._agent_flat = -1
            self._goal_flat = -1

    # ------------------------------------------------------------------ projection (the seam)
    def proj(self, world) -> np.ndarray:
        """World position(s) (..., d) -> continuous map coordinates (..., ndim); cell (i, j) covers [i, i+1)."""
        return np.asarray(world, dtype=np.float64) @ self._A.T + self._b

    def proj_inv(self, map_coords) -> np.ndarray:
        """Continuous map coordinates (..., ndim) -> world position(s) (..., d); a cell centre maps to the
        world point at that cell's centre (no corner bias)."""
        return (np.asarray(map_coords, dtype=np.float64) - self._b) @ self._Ainv.T

    def proj_vec(self, world_delta) -> np.ndarray:
        """A world displacement -> the same displacement in map cells."""
        return np.asarray(world_delta, dtype=np.float64) @ self._A.T

    def proj_inv_vec(self, map_delta) -> np.ndarray:
        """A displacement in map cells (e.g. the planner's relative subgoal) -> world units."""
        return np.asarray(map_delta, dtype=np.float64) @ self._Ainv.T

    def map_cell(self, world) -> tuple[int, ...]:
        """Index of the map cell that holds `world` (clipped to the map)."""
        idx = np.clip(np.floor(self.proj(world)).astype(np.int64), 0, self._hi_idx)
        return tuple(int(i) for i in idx)

    def block_centre(self, index: Sequence[int]) -> np.ndarray:
        """World position of the centre of layout block `index`."""
        k = self.map_cells_per_block
        return self.proj_inv((np.asarray(index, dtype=np.float64) + 0.5) * k)

    def _flat_cell(self, world) -> int:
        """Flat index of `map_cell(world)` (plain Python on a few floats: this runs every step)."""
        w = world.tolist()
        flat = 0
        for coef, b, hi, stride in self._cell_rows:
            v = b
            for c, x in zip(coef, w):
                v += c * x
            i = math.floor(v)
            flat += stride * (0 if i < 0 else hi if i > hi else i)
        return flat

    # ------------------------------------------------------------------ goals and rewards
    @property
    def subgoal_threshold(self) -> float:
        return self.success_threshold * SUBGOAL_FRACTION

    def is_success(self, achieved_goal, desired_goal) -> np.ndarray:
        """Vectorised L∞ goal test: max_i |a_i - d_i| < success_threshold (over the last axis)."""
        a = np.asarray(achieved_goal, dtype=np.float64)
        d = np.asarray(desired_goal, dtype=np.float64)
        return np.max(np.abs(a - d), axis=-1) < self.success_threshold

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray | float:
        """Sparse reward, vectorised: 0.0 where the goal test holds, else -1.0."""
        r = self.is_success(achieved_goal, desired_goal).astype(np.float64) - 1.0
        return float(r) if np.ndim(r) == 0 else r

    def compute_terminated(self, achieved_goal, desired_goal, info=None):
        s = self.is_success(achieved_goal, desired_goal)
        return s if self.terminate_on_success else np.zeros_like(s)

    def compute_truncated(self, achieved_goal, desired_goal, info=None):
        return np.zeros(np.shape(self.is_success(achieved_goal, desired_goal)), dtype=bool)

    @property
    def goal(self) -> np.ndarray:
        return self._goal.copy()

    def controller_observation(self, obs_vec) -> np.ndarray:
        """Body state without the global position (drops `global_position_indices`); works batched."""
        return np.asarray(obs_vec)[..., self._ctrl_keep]

    # ------------------------------------------------------------------ markers
    def _set_goal(self, layout: Layout) -> None:
        self._goal = np.asarray(self._goal_world(layout), dtype=np.float64)
        self._goal_list = self._goal.tolist()
        e = self._entry
        if e.goal_mocap >= 0:
            self.data.mocap_pos[e.goal_mocap] = self._marker_xyz(self._goal)
        self._hide_subgoal()

    def _hide_subgoal(self) -> None:
        self.subgoal = None
        e = self._entry
        if e.subgoal_mocap >= 0:
            self.data.mocap_pos[e.subgoal_mocap] = (0.0, 0.0, HIDDEN_Z)

    def set_subgoal(self, world_or_none) -> None:
        """Show the subgoal marker at a world position (absolute, world units), or hide it with None.
        Markers never touch the dynamics."""
        if world_or_none is None:
            self._hide_subgoal()
            return
        w = np.array(world_or_none, dtype=np.float64).reshape(-1)
        if w.shape[0] != self.goal_dim:
            raise EnvError(f"{self.agent}: a subgoal has {self.goal_dim} coordinates, got {w.shape[0]}")
        self.subgoal = w
        e = self._entry
        if e.subgoal_mocap >= 0:
            self.data.mocap_pos[e.subgoal_mocap] = self._marker_xyz(w)

    # ------------------------------------------------------------------ Gymnasium API
    def _pick_layout(self, ref) -> tuple[int, Layout]:
        if isinstance(ref, Layout):
            self._check_layout(ref)
            if self._map_shape_of(ref) != self.map_shape:
                raise EnvError(f"{self.agent}: layout {ref.name} has map shape {self._map_shape_of(ref)}, "
                               f"this environment's is {self.map_shape}")
            return -1, ref
        if isinstance(ref, (int, np.integer)) and not isinstance(ref, bool):
            i = int(ref)
            if not -len(self.layouts) <= i < len(self.layouts):
                raise EnvError(f"{self.agent}: layout index {i} out of range (the set has {len(self.layouts)})")
            i %= len(self.layouts)
            return i, self.layouts[i]
        if isinstance(ref, str):
            for i, lay in enumerate(self.layouts):
                if lay.name == ref:
                    return i, lay
            names = ", ".join(lay.name for lay in self.layouts[:10])
            raise EnvError(f"{self.agent}: no layout named {ref!r} in this environment's set ({names}"
                           f"{', ...' if len(self.layouts) > 10 else ''})")
        raise EnvError(f"{self.agent}: options['layout'] must be an index, a name or a Layout, not {type(ref).__name__}")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        ref = (options or {}).get("layout")
        if ref is None:
            idx = self._next_layout % len(self.layouts)
            self._next_layout += 1
            layout = self.layouts[idx]
        else:
            idx, layout = self._pick_layout(ref)
        self._activate(layout)
        self.layout = layout
        self.layout_index = idx
        mujoco.mj_resetData(self.model, self.data)
        self._reset_agent(layout)
        self._set_goal(layout)
        mujoco.mj_forward(self.model, self.data)
        self.elapsed_steps = 0
        flat = self._map_flat
        if self._goal_flat >= 0:
            flat[1, self._goal_flat] = 0.0
        self._goal_flat = self._flat_cell(self._goal)
        flat[1, self._goal_flat] = 1.0
        if self._agent_flat >= 0:
            flat[2, self._agent_flat] = 0.0
        self._agent_flat = -1
        obs = self._get_obs()
        info = {"is_success": bool(self.is_success(obs["achieved_goal"], self._goal)),
                "layout": layout.name, "layout_index": idx}
        return obs, info

    def _get_obs(self) -> dict[str, np.ndarray]:
        ag = self._achieved_goal()
        cell = self._flat_cell(ag)
        if cell != self._agent_flat:
            flat = self._map_flat
            if self._agent_flat >= 0:
                flat[2, self._agent_flat] = 0.0
            flat[2, cell] = 1.0
            self._agent_flat = cell
        return {"observation": self._observation(), "achieved_goal": ag,
                "desired_goal": self._goal.copy(), "map": self._map.copy()}

    def step(self, action):
        self._apply_action(action)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self.elapsed_steps += 1
        obs = self._get_obs()
        success = max(abs(a - g) for a, g in zip(obs["achieved_goal"].tolist(), self._goal_list)) < self.success_threshold
        terminated = (success and self.terminate_on_success) or bool(self._terminated_extra())
        truncated = (not terminated) and self.elapsed_steps >= self.layout.max_steps
        return obs, (0.0 if success else -1.0), terminated, truncated, {"is_success": success}

    # ------------------------------------------------------------------ rendering
    def render(self):
        """An RGB image (H, W, 3) uint8 from the fixed top-down camera (render_mode 'rgb_array')."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; construct the env with render_mode='rgb_array'")
            return None
        return self.render_frame()

    def render_frame(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """The top-down picture regardless of render_mode (needs an OpenGL backend: MUJOCO_GL=egl|osmesa)."""
        w = int(width or self.render_width)
        h = int(height or self.render_height)
        if self._renderer is None or self._renderer_model is not self.model or \
                (self._renderer.width, self._renderer.height) != (w, h):
            self._close_renderer()
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, w)
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, h)
            try:
                self._renderer = mujoco.Renderer(self.model, height=h, width=w)
            except Exception as e:  # no GL backend
                raise EnvError(f"{self.agent}: cannot render ({e}); headless rendering needs MUJOCO_GL=egl "
                               "(GPU) or MUJOCO_GL=osmesa with the system package libosmesa6") from None
            self._renderer_model = self.model
            _RENDERING.add(self)
        mujoco.mj_forward(self.model, self.data)  # positions for the picture; does not change the next step
        cam = self._entry.camera if self._entry.camera >= 0 else -1
        self._renderer.update_scene(self.data, camera=cam)
        return self._renderer.render().copy()

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception:
                pass
        self._renderer = None
        self._renderer_model = None

    def close(self) -> None:
        self._close_renderer()
        super().close()


class _ModelEntry:
    """A compiled model for one wall pattern, with what the base precomputes for it."""

    def __init__(self, model: mujoco.MjModel, layout: Layout, env: HideGoalEnv):
        self.model = model
        self.data = mujoco.MjData(model)
        self.goal_mocap = _mocap_id(model, GOAL_MARKER)
        self.subgoal_mocap = _mocap_id(model, SUBGOAL_MARKER)
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, TOPDOWN_CAMERA)
        rng = np.asarray(model.actuator_ctrlrange, dtype=np.float64)
        limited = np.asarray(model.actuator_ctrllimited, dtype=bool)
        self.ctrl_lo = np.where(limited, rng[:, 0], -np.inf)
        self.ctrl_hi = np.where(limited, rng[:, 1], np.inf)
        A, b = env._projection(layout)
        self.A = np.asarray(A, dtype=np.float64)
        self.b = np.asarray(b, dtype=np.float64)
        self.Ainv = np.linalg.inv(self.A)
        occ = np.asarray(env._occupancy(layout), dtype=bool)
        if occ.shape != env.map_shape:
            raise HideError(f"internal: occupancy shape {occ.shape} != map shape {env.map_shape}")
        self.occupancy = occ.astype(np.float32)


def _mocap_id(model: mujoco.MjModel, body_name: str) -> int:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name)
    if bid < 0:
        return -1
    return int(model.body_mocapid[bid])
