"""The fallback planner's result: a status per outcome, the path, the planner and timing."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class PlanningStatus(enum.Enum):
    SOLVED = "solved"  # a path that passed the swept re-check
    START_INVALID = "start_invalid"  # the start is in collision (or outside the limits)
    GOAL_INVALID = "goal_invalid"  # the goal is in collision (or outside the limits)
    TIMEOUT = "timeout"  # no re-checked path within the time budget
    CLOSURE_IMPOSSIBLE = "closure_impossible"  # a bimanual hold's start/goal violate the closure


@dataclass
class PlanningResult:
    """What :meth:`FallbackPlanner.plan` returns.

    Attributes:
        status: :class:`PlanningStatus`.
        path: [N, 12] joint path from start to goal (interpolated to ``output_step``);
            empty [0, 12] unless SOLVED.
        planner: name of the planner ("RRTConnect", or "straight" when the straight
            segment was already free).
        time_ms: total wall time; solve_ms, simplify_ms, recheck_ms: its parts [ms].
        attempts: planning attempts used.
        reason: None or a sentence.
        min_distance: smallest distance along the path at the re-check resolution [m].
    """

    status: PlanningStatus
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 12)))
    planner: str = "RRTConnect"
    time_ms: float = 0.0
    solve_ms: float = 0.0
    simplify_ms: float = 0.0
    recheck_ms: float = 0.0
    attempts: int = 0
    reason: str | None = None
    min_distance: float = float("nan")
    waypoints: int = 0

    @property
    def ok(self) -> bool:
        return self.status is PlanningStatus.SOLVED

    def summary(self) -> str:
        return (f"planning: {self.status.value} by {self.planner} in {self.time_ms:.1f} ms (solve "
                f"{self.solve_ms:.1f}, simplify {self.simplify_ms:.1f}, re-check {self.recheck_ms:.1f}), "
                f"{len(self.path)} states, min distance {1e3 * self.min_distance:.1f} mm"
                + (f"; {self.reason}" if self.reason else ""))
