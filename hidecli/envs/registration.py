"""Gymnasium registration of hide's environments (lazy: nothing heavy is imported here)."""

from __future__ import annotations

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


def register_envs() -> None:
    import gymnasium as gym

    for env_id, entry in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry)
