"""OMPL fallback planning where the QP projection meets a local minimum.

    from rotri_exec.planning import PlannerConfig, FallbackPlanner, PlanningResult, PlanningStatus
    res = FallbackPlanner(model, cfg).plan(q_from, q_to, scene=None, held=None, time_budget_s=1.0)
"""

from rotri_exec.planning.config import PlannerConfig
from rotri_exec.planning.planner import FallbackPlanner
from rotri_exec.planning.recheck import interpolate, swept_min_distance
from rotri_exec.planning.result import PlanningResult, PlanningStatus
from rotri_exec.planning.validity import HoldClosure, StateValidity

__all__ = [
           "FallbackPlanner",
           "HoldClosure",
           "PlannerConfig",
           "PlanningResult",
           "PlanningStatus",
           "StateValidity",
           "interpolate",
           "swept_min_distance",
]
