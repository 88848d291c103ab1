"""MuJoCo agents and goal-conditioned environments (SPEC §3).

`base.HideGoalEnv` holds the goal logic; one module per agent builds its model from a layout:
`ant.AntMazeEnv`, `ball.BallMazeEnv` (navigation mazes), `arm.ArmPushEnv`, `reacher.Reacher3DEnv`.

Headless rendering: when neither MUJOCO_GL nor DISPLAY is set, hide picks `osmesa` if the OSMesa
library is installed (Debian/Ubuntu: `apt-get install libosmesa6`), else `egl` (GPU machines). Set
MUJOCO_GL yourself to override. (If `mujoco` was imported before hide, its GL context class is switched.)
"""

from __future__ import annotations

import ctypes.util
import importlib
import os
import sys


def _default_gl_backend() -> None:
    if os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    backend = "osmesa" if ctypes.util.find_library("OSMesa") else "egl"
    os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    gl = sys.modules.get("mujoco.rendering.classic.gl_context")
    if gl is not None:  # mujoco was imported first and chose GLFW, which needs a display: switch it
        try:
            ctx = importlib.import_module(f"mujoco.{backend}").GLContext
        except Exception:  # noqa: BLE001 - rendering then fails later with hide's own message
            return
        gl.GLContext = ctx
        if "mujoco" in sys.modules:
            sys.modules["mujoco"].GLContext = ctx


_default_gl_backend()

from hidecli.envs.registration import ENV_IDS, register_envs  # noqa: E402

__all__ = ["ENV_IDS", "register_envs", "make_env", "env_class"]


def env_class(agent: str):
    """The environment class for an agent name ('ant', 'ball', 'arm', 'reacher')."""
    from hidecli.envs.registration import env_class as _env_class

    return _env_class(agent)


def make_env(agent: str, layout="complex-training", **kwargs):
    """Construct the environment of `agent` directly (no Gymnasium wrappers)."""
    return env_class(agent)(layout=layout, **kwargs)
