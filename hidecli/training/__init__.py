"""Hierarchical training (SPEC §6): configs, replay with HER, DDPG, Algorithm 1, run folders.

Library entry points (the CLI's `hide train` calls these):

    train_controller(cfg, out)   train_planner(cfg, out)   train_hide(cfg, out)   resume(run_dir)
"""

from hidecli.training.config import ControllerTrainConfig, HiDeTrainConfig, PlannerTrainConfig
from hidecli.training.api import resume, train_controller, train_hide, train_planner, train_run

__all__ = ["ControllerTrainConfig", "PlannerTrainConfig", "HiDeTrainConfig", "train_controller", "train_planner",
           "train_hide", "train_run", "resume"]
