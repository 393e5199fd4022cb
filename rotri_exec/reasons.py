"""One table from a stage's typed outcome to the plan's :class:`~rotri_exec.plan.InfeasibleReason`.

Every stage returns a result with an enum status (IK: :class:`~rotri_exec.ik.IKStatus`, the
projection: :class:`~rotri_exec.projection.result.ProjectionFailure`, the replan splice:
:class:`~rotri_exec.planning.splice.SpliceStatus` and, where its planner failed,
:class:`~rotri_exec.planning.result.PlanningStatus`, timing:
:class:`~rotri_exec.timing.result.TimingStatus`); the checker's reports have no status of their
own, so :class:`CheckVerdict` names what the pipeline refuses on them. The pipeline looks the
pair (stage, outcome) up in :data:`REASONS`: a ``reason_code`` never depends on a message's words.
"""

from __future__ import annotations

import enum

from rotri_exec.ik import IKStatus
from rotri_exec.plan import InfeasibleReason
from rotri_exec.planning.result import PlanningStatus
from rotri_exec.planning.splice import SpliceStatus
from rotri_exec.projection.result import ProjectionFailure, ProjectionStatus
from rotri_exec.timing.result import TimingStatus


class Stage(str, enum.Enum):
    """The stages that can refuse a plan (their values are the ``timings_ms`` keys)."""

    IK = "ik"
    CHECKS = "checks"
    PROJECTION = "projection"
    PLANNING = "planning"
    TIMING = "timing"
    FINAL_CHECK = "final_check"


class CheckVerdict(enum.Enum):
    """What the pipeline refuses on a checker's report."""

    RELEASE_UNSUPPORTED = "release_unsupported"  # release_support fails (not advisory): a gripper command
    FAILED = "failed"  # some check fails

    @classmethod
    def of(cls, report) -> CheckVerdict | None:
        """The verdict on ``report`` (None: it passes)."""
        drop = report.check("release_support")
        if drop is not None and not (drop.passed or drop.advisory):
            return cls.RELEASE_UNSUPPORTED
        return None if report.feasible else cls.FAILED


_P, _PL, _T = ProjectionFailure, PlanningStatus, TimingStatus
R = InfeasibleReason

REASONS: dict[tuple[Stage, enum.Enum], InfeasibleReason] = {
    (Stage.IK, IKStatus.UNREACHABLE): R.UNREACHABLE,
    (Stage.CHECKS, CheckVerdict.RELEASE_UNSUPPORTED): R.UNSUPPORTED_RELEASE,
    (Stage.PROJECTION, _P.CLOSURE_IMPOSSIBLE): R.CLOSURE_IMPOSSIBLE,
    (Stage.PROJECTION, _P.COLLISION_REMAINS): R.PROJECTION_FAILED,  # with the planner off, or more than a collision
    (Stage.PROJECTION, _P.CHECKER_REJECTS): R.PROJECTION_FAILED,
    (Stage.PROJECTION, _P.QP_INFEASIBLE): R.PROJECTION_FAILED,
    (Stage.PROJECTION, _P.ITERATIONS_SPENT): R.PROJECTION_FAILED,
    (Stage.PROJECTION, _P.TOO_LARGE): R.PROJECTION_FAILED,
    (Stage.PROJECTION, _P.BUDGET_EXHAUSTED): R.BUDGET_EXCEEDED,
    # the checks fail, the projection's own do not: nothing it changes is what fails
    (Stage.PROJECTION, ProjectionStatus.UNCHANGED): R.PROJECTION_FAILED,
    (Stage.PLANNING, SpliceStatus.NO_COLLISION): R.PROJECTION_FAILED,
    (Stage.PLANNING, SpliceStatus.NO_SEGMENT): R.PROJECTION_FAILED,
    (Stage.PLANNING, SpliceStatus.RECHECK_FAILED): R.PROJECTION_FAILED,
    (Stage.PLANNING, SpliceStatus.BUDGET_EXCEEDED): R.BUDGET_EXCEEDED,
    (Stage.PLANNING, _PL.TIMEOUT): R.PLANNER_TIMEOUT,
    (Stage.PLANNING, _PL.START_INVALID): R.PROJECTION_FAILED,
    (Stage.PLANNING, _PL.GOAL_INVALID): R.PROJECTION_FAILED,
    (Stage.PLANNING, _PL.CLOSURE_IMPOSSIBLE): R.CLOSURE_IMPOSSIBLE,
    **{(Stage.TIMING, s): R.TIMING_FAILED for s in TimingStatus if s not in (_T.OK, _T.BUDGET_EXCEEDED)},
    (Stage.TIMING, _T.BUDGET_EXCEEDED): R.BUDGET_EXCEEDED,
    (Stage.FINAL_CHECK, CheckVerdict.FAILED): R.FINAL_CHECK_FAILED,
    (Stage.FINAL_CHECK, CheckVerdict.RELEASE_UNSUPPORTED): R.FINAL_CHECK_FAILED,
}


def reason_code(stage: Stage, outcome: enum.Enum) -> InfeasibleReason:
    """The plan's reason code for a stage that failed with ``outcome`` (every failure value of
    every stage's enum has its row: a test walks them)."""
    return REASONS[(stage, outcome)]
