"""Result of the time-parameterization: a status enum, the timed trajectory, figures."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import ResultUnavailable
from rotri_exec.timing.segments import StopReason
from rotri_exec.types import TimedTrajectory


class TimingStatus(enum.Enum):
    """One value per reason a path cannot be timed."""

    OK = "ok"
    TOPPRA_FAILED = "toppra_failed"  # TOPPRA returned an error code (see toppra_code)
    START_VELOCITY_MISMATCH = "start_velocity_mismatch"  # not along the path's start tangent
    START_UNCONTROLLABLE = "start_uncontrollable"  # too fast to stop before the first stop
    PATH_DEVIATION = "path_deviation"  # the spline leaves the input path by > path_tolerance
    JOINT_LIMITS = "joint_limits"  # a sample lies outside the joint limits
    LIMITS_EXCEEDED = "limits_exceeded"  # a sample exceeds a velocity/acceleration/TCP limit
    GRIPPER_IN_MOTION = "gripper_in_motion"  # a gripper command falls on a moving sample
    BUDGET_EXCEEDED = "budget_exceeded"  # the deadline passed before every segment was timed

    @property
    def ok(self) -> bool:
        return self is TimingStatus.OK


@dataclass(frozen=True)
class SegmentInfo:
    """Figures of one segment between stops."""

    first: int  # waypoint index of the input path at its start
    last: int  # ... at its end
    waypoints: int  # after merging near-duplicates
    merged: int  # near-duplicates dropped
    stop: StopReason
    t_start: float  # [s]
    duration: float  # motion time [s], dwell excluded
    dwell: float  # rest at its end for a gripper event [s]
    gridpoints: int
    solves: int  # TOPPRA runs (1 + corrections used)
    slowdown: float  # uniform time scaling applied after the corrections (>= 1)
    toppra_code: str | None
    deviation: float  # [rad] largest deviation of this segment's spline from the input path


@dataclass(frozen=True)
class TimingResult:
    """Outcome of :meth:`TimeParameterizer.parameterize`.

    ``timed`` raises :class:`~rotri_exec.exceptions.ResultUnavailable` unless the status is
    OK: a failed timing never hands a trajectory (or a ``None``) on.

    Attributes:
        status: OK or the reason of the failure; ``reason`` says it in a sentence.
        toppra_code: TOPPRA's return code (name) of the failing (or last) segment.
        duration: [s] motion and dwell time (the last sample is at or just after it; nan
            on failure).
        time_ms: wall time of the parameterization.
        max_vel_ratio, max_acc_ratio, max_tcp_ratio: largest sampled value / limit
            (analytic derivatives and finite differences of the sampled positions).
        path_deviation: [rad] largest deviation of the timed path from the input path.
        segments: per-segment figures.
    """

    status: TimingStatus
    reason: str | None = None
    toppra_code: str | None = None
    duration: float = float("nan")
    time_ms: float = 0.0
    max_vel_ratio: float = float("nan")
    max_acc_ratio: float = float("nan")
    max_tcp_ratio: float = float("nan")
    path_deviation: float = float("nan")
    segments: tuple[SegmentInfo, ...] = ()
    _timed: TimedTrajectory | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status.ok

    @property
    def timed(self) -> TimedTrajectory:
        if self.status is not TimingStatus.OK or self._timed is None:
            raise ResultUnavailable(f"no timed trajectory: status {self.status.value} ({self.reason})")
        return self._timed

    @property
    def keypose_times(self) -> np.ndarray:
        """[E] times [s] at which a gripper event's dwell starts (the robot is at rest)."""
        return np.array([s.t_start + s.duration for s in self.segments if s.stop is StopReason.GRIPPER])

    def summary(self) -> str:
        lines = [f"timing: {self.status.value}" + (f" ({self.reason})" if self.reason else ""),
                 (f"  duration {self.duration:.3f} s in {self.time_ms:.2f} ms; sampled/limit: "
                  f"vel {self.max_vel_ratio:.4f}, acc {self.max_acc_ratio:.4f}, tcp {self.max_tcp_ratio:.4f}; "
                  f"path deviation {self.path_deviation:.2e} rad"),
                 (f"  {'#':>3} {'wp':>9} {'n':>4} {'stop':>8} {'t0 [s]':>8} {'T [s]':>7} {'dwell':>6} "
                  f"{'grid':>5} {'solves':>6} {'slow':>7} code")]
        for i, s in enumerate(self.segments):
            lines.append(f"  {i:>3} {s.first:>4}-{s.last:<4} {s.waypoints:>4} {s.stop.value:>8} "
                         f"{s.t_start:>8.3f} {s.duration:>7.3f} {s.dwell:>6.2f} {s.gridpoints:>5} "
                         f"{s.solves:>6} {s.slowdown:>7.4f} {s.toppra_code}")
        return "\n".join(lines)
