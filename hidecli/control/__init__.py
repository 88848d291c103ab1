"""The control layer: a goal-conditioned actor and its bounded critic (SPEC §5)."""

from hidecli.control.networks import Actor, Controller, ControllerConfig, Critic
from hidecli.control import artifact as _artifact

_artifact.register()  # the zoo checks controller artifacts' tensor shapes with it

__all__ = ["Actor", "Controller", "ControllerConfig", "Critic"]
