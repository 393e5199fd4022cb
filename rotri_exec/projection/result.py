"""The projection's result: a status, the trajectory, the deviation it cost and timing."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotri_exec.types import JointTrajectory


class ProjectionStatus(enum.Enum):
    UNCHANGED = "unchanged"  # the input passed the checker: returned as it came
    PROJECTED = "projected"  # changed, and the output passes the checker
    INFEASIBLE = "infeasible"  # see ``failure`` and ``reason``


class ProjectionFailure(enum.Enum):
    """Why a projection is infeasible (one value per reason)."""

    COLLISION_REMAINS = "collision_remains"  # a local minimum: the fallback planner's case
    CLOSURE_IMPOSSIBLE = "closure_impossible"  # the hold's closure conflicts with limits or collisions
    QP_INFEASIBLE = "qp_infeasible"  # the linearised constraints have no solution
    BUDGET_EXHAUSTED = "budget_exhausted"  # the time budget (the plan's deadline) passed
    ITERATIONS_SPENT = "iterations_spent"  # max_iterations spent with a violation other than a collision
    CHECKER_REJECTS = "checker_rejects"  # constraints met at the samples, the checker still fails
    TOO_LARGE = "too_large"  # more steps need projecting at once than ``max_variables`` allows


@dataclass
class ProjectionResult:
    """What :meth:`Projector.project` returns.

    Attributes:
        status: :class:`ProjectionStatus`.
        traj: the output (the input itself when UNCHANGED; the last iterate when INFEASIBLE).
        max_ee_deviation: largest TCP position deviation from the objective targets [m]
            (the proposal's targets, else the input's own TCP path).
        max_ee_rotation: largest TCP rotation deviation [rad].
        where: step of ``max_ee_deviation`` (INFEASIBLE: the step of the worst violation).
        iterations: SQP iterations (QP solves).
        time_ms: total wall time [ms]; qp_ms: of which in proxsuite.
        reason: None or a sentence.
        failure: :class:`ProjectionFailure` when INFEASIBLE.
        report: the checker's report of the output (None without a checker).
        min_distance: smallest collision distance at the SQP samples of the output [m].
        closure_drift: largest closure position drift over the holds of the output [m].
    """

    status: ProjectionStatus
    traj: JointTrajectory
    max_ee_deviation: float = 0.0
    max_ee_rotation: float = 0.0
    where: int | None = None
    iterations: int = 0
    time_ms: float = 0.0
    qp_ms: float = 0.0
    qp_iterations: int = 0
    reason: str | None = None
    failure: ProjectionFailure | None = None
    report: Any = None
    min_distance: float = float("inf")
    closure_drift: float = 0.0
    history: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status is not ProjectionStatus.INFEASIBLE

    def summary(self) -> str:
        rows = [f"projection: {self.status.value}" + (f" ({self.failure.value})" if self.failure else ""),
                f"  max EE deviation   {1e3 * self.max_ee_deviation:9.3f} mm at step {self.where}",
                f"  max EE rotation    {np.degrees(self.max_ee_rotation):9.3f} deg",
                f"  min distance       {1e3 * self.min_distance:9.3f} mm",
                f"  closure drift      {1e3 * self.closure_drift:9.3f} mm",
                f"  SQP iterations     {self.iterations:9d} ({self.qp_iterations} QP iterations)",
                f"  time               {self.time_ms:9.2f} ms ({self.qp_ms:.2f} ms in proxsuite)"]
        if self.reason:
            rows.append(f"  reason: {self.reason}")
        return "\n".join(rows)
