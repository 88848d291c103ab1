"""Planning layer (SPEC §4): MVProp value propagation, the attention window, the planner, its learner, RRT."""

from hidecli.planning.learner import PlannerLearner
from hidecli.planning.planner import Plan, Planner, PlannerConfig
from hidecli.planning.rrt import RRTConfig, RRTPlanner

__all__ = ["Plan", "Planner", "PlannerConfig", "PlannerLearner", "RRTConfig", "RRTPlanner"]
