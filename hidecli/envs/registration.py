"""Gymnasium registration of hide's environments (lazy: nothing heavy is imported here).

The ids are versioned: any change to an environment's dynamics, reward or termination bumps its version
(and is listed in the class docstring's version history). Each environment truncates itself at its
layout's `max_steps`, so no TimeLimit is registered.
"""

from __future__ import annotations

import importlib

from hidecli.errors import EnvError

ENV_IDS = {
    "ant": "hide/AntMaze-v0",
    "ball": "hide/BallMaze-v0",
    "arm": "hide/ArmPush-v0",
    "reacher": "hide/Reacher3D-v0",
}

_ENTRY_POINTS = {
    "hide/AntMaze-v0": "hidecli.envs.ant:AntMazeEnv",
    "hide/BallMaze-v0": "hidecli.envs.ball:BallMazeEnv",
    "hide/ArmPush-v0": "hidecli.envs.arm:ArmPushEnv",
    "hide/Reacher3D-v0": "hidecli.envs.reacher:Reacher3DEnv",
}

AGENTS = tuple(ENV_IDS)


def register_envs() -> None:
    import gymnasium as gym

    for env_id, entry in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry, disable_env_checker=False)
    # The reacher with one box obstacle in its workspace (blocked map cells found by collision checks).
    if "hide/Reacher3DObstacle-v0" not in gym.registry:
        gym.register(id="hide/Reacher3DObstacle-v0", entry_point=_ENTRY_POINTS["hide/Reacher3D-v0"],
                     kwargs={"obstacles": "one-box"}, disable_env_checker=False)


def env_class(agent: str):
    """The environment class of an agent name; EnvError for an unknown agent or one not available."""
    if agent not in ENV_IDS:
        raise EnvError(f"unknown agent {agent!r} (agents: {', '.join(AGENTS)})")
    module, cls = _ENTRY_POINTS[ENV_IDS[agent]].split(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name == module:
            raise EnvError(f"agent {agent!r} is not available in this build ({module} is missing)") from None
        raise
    return getattr(mod, cls)
