"""hide: HiDe hierarchical RL as separate, shareable planning and control layers.

Importing `hidecli` registers the Gymnasium environments `hide/AntMaze-v0`, `hide/BallMaze-v0`,
`hide/ArmPush-v0` and `hide/Reacher3D-v0`.
"""

__version__ = "0.1.0"

from hidecli.envs.registration import register_envs as _register_envs

_register_envs()
