"""The executor's result: a :class:`Plan` with a status, the timed trajectory and reports.

Serialised as ``rotri-plan/1`` (design.md): ``format``, ``status`` (unchanged, projected,
replanned, infeasible), ``reason``, ``rate_hz``, ``t``, ``q``, ``qd``, ``qdd``,
``gripper``, ``report_before``, ``report_after``, ``timings_ms``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotri_exec.types import TimedTrajectory

PLAN_FORMAT = "rotri-plan/1"


class PlanStatus(str, enum.Enum):
    UNCHANGED = "unchanged"  # the proposal was feasible as it came
    PROJECTED = "projected"  # changed by the QP projection
    REPLANNED = "replanned"  # a segment was replaced by the OMPL fallback
    INFEASIBLE = "infeasible"  # see reason


class InfeasibleReason(str, enum.Enum):
    """Why a plan is infeasible: one value per refusing stage and outcome, each produced by the
    table of :mod:`rotri_exec.reasons`. A start in collision is not among them: like a start
    outside the limits it is a broken contract, :class:`~rotri_exec.exceptions.InvalidInput`
    naming ``state.q``."""

    UNREACHABLE = "unreachable"  # an EE target has no IK solution
    CLOSURE_IMPOSSIBLE = "closure_impossible"
    PLANNER_TIMEOUT = "planner_timeout"
    PROJECTION_FAILED = "projection_failed"
    TIMING_FAILED = "timing_failed"
    FINAL_CHECK_FAILED = "final_check_failed"
    BUDGET_EXCEEDED = "budget_exceeded"
    UNSUPPORTED_RELEASE = "unsupported_release"  # a gripper lets go of an object in mid-air


@dataclass
class Plan:
    """What :meth:`rotri_exec.pipeline.Executor.plan` returns.

    Attributes:
        status: :class:`PlanStatus`.
        reason: None, or a sentence saying why the plan is infeasible (or what changed).
        reason_code: :class:`InfeasibleReason` when infeasible.
        timed: the timed trajectory at the controller rate (None when infeasible).
        path: the joint path [T, 12] before timing (None when IK failed).
        report_before, report_after: ``FeasibilityReport`` of the IK path of the proposal as
            given (before a deferred release's cut: what it would have done) and of the sampled,
            timed trajectory.
        timings_ms: wall time per stage [ms].
        max_ee_deviation: largest TCP deviation from the proposal [m] and where.
        details: ``start_anchored``, ``retimed``, ``deferred_release`` (the plan ends early, at a
            release into the other gripper's unmeasured grasp; its status then still says what
            happened to the poses: ``unchanged``, ``projected``, ``replanned``), on infeasible
            plans too.
    """

    status: PlanStatus
    reason: str | None = None
    reason_code: InfeasibleReason | None = None
    timed: TimedTrajectory | None = None
    path: np.ndarray | None = None
    gripper_path: np.ndarray | None = None
    report_before: Any = None
    report_after: Any = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    max_ee_deviation: float = 0.0
    deviation_step: int | None = None
    planner: str | None = None
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return self.status != PlanStatus.INFEASIBLE

    @property
    def duration(self) -> float:
        return self.timed.duration if self.timed is not None else 0.0

    def to_dict(self) -> dict:
        tt = self.timed
        empty: list = []
        return {
            "format": PLAN_FORMAT,
            "status": self.status.value,
            "reason": self.reason,
            "reason_code": self.reason_code.value if self.reason_code else None,
            "rate_hz": tt.rate_hz if tt is not None else None,
            "t": tt.t.tolist() if tt is not None else empty,
            "q": tt.q.tolist() if tt is not None else empty,
            "qd": tt.qd.tolist() if tt is not None else empty,
            "qdd": tt.qdd.tolist() if tt is not None else empty,
            "gripper": tt.gripper.tolist() if tt is not None else empty,
            "path": self.path.tolist() if self.path is not None else None,
            "report_before": self.report_before.to_dict() if self.report_before is not None else None,
            "report_after": self.report_after.to_dict() if self.report_after is not None else None,
            "timings_ms": {k: round(float(v), 4) for k, v in self.timings_ms.items()},
            "max_ee_deviation": float(self.max_ee_deviation),
            "deviation_step": self.deviation_step,
            "planner": self.planner,
            "start_anchored": self.details.get("start_anchored"),
            "retimed": self.details.get("retimed"),
            "deferred_release": self.details.get("deferred_release"),
        }

    def summary(self) -> str:
        lines = [f"plan: {self.status.value}" + (f" ({self.reason})" if self.reason else "")]
        if self.timed is not None:
            lines.append(f"  duration {self.duration:.3f} s at {self.timed.rate_hz:g} Hz, "
                         f"{len(self.timed.t)} samples")
        if self.status in (PlanStatus.PROJECTED, PlanStatus.REPLANNED):
            lines.append(f"  max TCP deviation from the proposal {1e3 * self.max_ee_deviation:.1f} mm"
                         + (f" at step {self.deviation_step}" if self.deviation_step is not None else ""))
        if self.planner:
            lines.append(f"  fallback planner: {self.planner}")
        total = sum(self.timings_ms.values())
        lines.append("  timings: " + ", ".join(f"{k} {v:.1f} ms" for k, v in self.timings_ms.items())
                     + f" (total {total:.1f} ms)")
        return "\n".join(lines)
