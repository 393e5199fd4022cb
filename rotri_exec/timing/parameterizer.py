"""TimeParameterizer: joint path -> TimedTrajectory at the controller rate (TOPPRA).

Stages: split at gripper events and sharp corners (robot at rest there), merge
near-duplicate waypoints, fit a chord-length cubic spline per segment (densified where it
leaves the input path by more than the tolerance), time each segment with TOPPRA (seidel,
constant path acceleration per stage, measured overshoot corrected), add the gripper
dwells, sample at the controller rate and re-check the samples against every limit.
A deadline is checked before each segment and each densification round: past it the
result is ``BUDGET_EXCEEDED``.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from toppra.algorithm import ParameterizationReturnCode

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.exceptions import BudgetExceeded, InvalidInput
from rotri_exec.model import DualArmModel
from rotri_exec.timing.config import TimingConfig
from rotri_exec.timing.path import SegmentPath, densify
from rotri_exec.timing.result import SegmentInfo, TimingResult, TimingStatus
from rotri_exec.timing.sampling import Piece, sample
from rotri_exec.timing.segments import Segment, split_segments
from rotri_exec.timing.toppra_solve import SegmentLimits, solve_segment
from rotri_exec.timing.verify import TcpSpeed, check_limits
from rotri_exec.types import NQ, JointTrajectory, as_array

log = logging.getLogger(__name__)

DENSIFY_ROUNDS = 4
START_CORRECTIONS = 3  # a start velocity forbids the uniform slow-down: correct by re-solving


class _Failure(Exception):
    def __init__(self, status: TimingStatus, reason: str, code=None):
        super().__init__(reason)
        self.status, self.reason, self.code = status, reason, code


class TimeParameterizer:
    """Time-optimal timing of joint paths within joint (and TCP) limits.

    Args:
        model: the dual-arm model (joint limits and TCP kinematics).
        config: limits and numerics; default :class:`TimingConfig()`.
    """

    def __init__(self, model: DualArmModel, config: TimingConfig | None = None):
        self.model = model
        self.config = config or TimingConfig()
        self._tcp = TcpSpeed(model)

    # ---- public ------------------------------------------------------------------
    def parameterize(self, path: JointTrajectory, start_velocity: np.ndarray | None = None,
                     deadline: Deadline | None = None) -> TimingResult:
        """Time a joint path.

        Args:
            path: q [T, 12] and gripper [T, 2]; its ``dt`` is ignored.
            start_velocity: optional [12] joint velocity at the first waypoint [rad/s]
                (continuing a motion); it must point along the path's start tangent.
            deadline: a :class:`~rotri_exec.budget.Deadline` checked before each segment and
                each densification round (``BUDGET_EXCEEDED`` once it has passed).
        Returns:
            A :class:`TimingResult`; expected failures are statuses.
        Raises:
            InvalidInput: a malformed path or start velocity.
        """
        t0 = time.perf_counter()
        if not isinstance(path, JointTrajectory):
            raise InvalidInput("path", f"expected a JointTrajectory, got {type(path).__name__}")
        q = as_array(path.q, "path.q", (None, NQ))
        grip = as_array(path.gripper, "path.gripper", (len(q), 2))
        if len(q) == 0:
            raise InvalidInput("path.q", "empty trajectory")
        v0 = None
        if start_velocity is not None:
            v0 = as_array(start_velocity, "start_velocity", (NQ,))
            if np.abs(v0).max() <= 1e-12:
                v0 = None
            elif np.any(np.abs(v0) > self.config.vel * (1 + self.config.limit_tolerance)):
                return self._fail(t0, TimingStatus.START_UNCONTROLLABLE,
                                  "the start velocity exceeds the joint velocity limits")
        try:
            pieces, infos, deviation = self._time_segments(q, grip, v0, deadline or NEVER)
        except _Failure as f:
            return self._fail(t0, f.status, f.reason, f.code)
        except BudgetExceeded as exc:
            return self._fail(t0, TimingStatus.BUDGET_EXCEEDED, str(exc))
        timed = sample(pieces, self.config.rate_hz)
        cfg = self.config
        chk = check_limits(timed, cfg.vel, cfg.acc, self.model, cfg.tcp_speed, self._tcp)
        status, reason = TimingStatus.OK, None
        tol = 1.0 + cfg.limit_tolerance
        if chk.outside_joint_limits:
            status, reason = TimingStatus.JOINT_LIMITS, f"{chk.outside_joint_limits} samples outside the joint limits"
        elif max(chk.vel_ratio, chk.acc_ratio, chk.tcp_ratio) > tol:
            status = TimingStatus.LIMITS_EXCEEDED
            reason = (f"sampled/limit: vel {chk.vel_ratio:.4f} (sample {chk.worst_vel}), acc "
                      f"{chk.acc_ratio:.4f} (sample {chk.worst_acc}), tcp {chk.tcp_ratio:.4f} > {tol:.3f}")
        elif chk.gripper_in_motion:
            status, reason = TimingStatus.GRIPPER_IN_MOTION, f"{chk.gripper_in_motion} gripper changes while moving"
        codes = [s.toppra_code for s in infos if s.toppra_code]
        end = pieces[-1].t0 + pieces[-1].duration
        res = TimingResult(status, reason, codes[-1] if codes else None, end,
                           1e3 * (time.perf_counter() - t0), chk.vel_ratio, chk.acc_ratio,
                           chk.tcp_ratio, deviation, tuple(infos), timed if status.ok else None)
        if not status.ok:
            log.info("timing failed: %s", reason)
        return res

    # ---- stages ------------------------------------------------------------------
    def _time_segments(self, q, grip, v0, deadline: Deadline = NEVER):
        cfg = self.config
        segments = split_segments(q, grip, cfg)
        pieces: list[Piece] = []
        infos: list[SegmentInfo] = []
        t = 0.0
        deviation = 0.0
        min_dwell = 2.0 / cfg.rate_hz  # a gripper change needs two samples at rest
        for k, seg in enumerate(segments):
            deadline.check("timing")
            motion, n_wp, n_grid, solves, slowdown, code, dev = 0.0, len(seg.q), 0, 0, 1.0, None, 0.0
            if seg.moves:
                path, dev = self._fit(seg, deadline)
                sd0 = self._start_speed(path, v0) if (k == 0 and v0 is not None) else 0.0
                prof = self._solve(path, sd0)
                pieces.append(Piece(t, prof.duration, seg.gripper, path=path, profile=prof))
                motion, n_wp, n_grid, solves = prof.duration, len(path.q), len(path.gridpoints), prof.solves
                slowdown, code = float(prof.ts[-1] / prof.ts_unscaled), prof.code.name
                deviation = max(deviation, dev)
            elif k == 0 and v0 is not None:
                raise _Failure(TimingStatus.START_UNCONTROLLABLE,
                               "the path stops at its first waypoint but starts moving")
            dwell = max(seg.dwell, min_dwell) if seg.dwell > 0 else 0.0
            infos.append(SegmentInfo(seg.first, seg.last, n_wp, seg.merged, seg.stop, t, motion, dwell,
                                     n_grid, solves, slowdown, code, dev))
            t += motion
            if dwell > 0:
                pieces.append(Piece(t, dwell, seg.gripper, q=seg.q[-1], gripper_after=seg.gripper_after))
                t += dwell
        if not pieces:  # a single waypoint and no event: one sample at rest
            pieces.append(Piece(0.0, 0.0, segments[0].gripper, q=segments[0].q[-1]))
        return pieces, infos, deviation

    def _fit(self, seg: Segment, deadline: Deadline = NEVER) -> tuple[SegmentPath, float]:
        cfg = self.config
        wp = seg.q
        for _ in range(DENSIFY_ROUNDS + 1):
            deadline.check("timing")
            path = SegmentPath(wp, cfg.gridpoints_per_interval, cfg.min_gridpoints)
            dev = path.deviation()
            if dev.max() <= cfg.path_tolerance:
                return path, float(dev.max())
            wp = densify(wp, dev > cfg.path_tolerance)
        raise _Failure(TimingStatus.PATH_DEVIATION,
                       f"segment {seg.first}-{seg.last}: the spline leaves the input path by "
                       f"{dev.max():.4f} rad > {cfg.path_tolerance} after {DENSIFY_ROUNDS} densifications")

    def _start_speed(self, path: SegmentPath, v0: np.ndarray) -> float:
        tangent = path.d1(np.array([0.0]))[0]
        sd0 = float(v0 @ tangent / (tangent @ tangent))
        off = np.abs(v0 - sd0 * tangent).max()
        if sd0 <= 0 or off > self.config.start_velocity_tolerance:
            raise _Failure(TimingStatus.START_VELOCITY_MISMATCH,
                           f"the start velocity is not along the path's start tangent (component "
                           f"{off:.4g} rad/s across it, {sd0:.4g} along it)")
        return sd0

    def _solve(self, path: SegmentPath, sd0: float):
        cfg = self.config
        rate = None
        if cfg.tcp_speed is not None:
            rate = lambda s: self._tcp.speed(path(s), path.d1(s))
        lim = SegmentLimits(cfg.vel, cfg.acc, cfg.tcp_speed, rate)
        corrections = max(cfg.corrections, START_CORRECTIONS) if sd0 > 0 else cfg.corrections
        prof = solve_segment(path, lim, corrections, cfg.limit_headroom, sd0,
                             allow_slowdown=sd0 == 0.0, slowdown_threshold=cfg.slowdown_threshold,
                             solver=cfg.solver)
        if not prof.ok:
            if sd0 > 0 and prof.code == ParameterizationReturnCode.FailUncontrollable:
                raise _Failure(TimingStatus.START_UNCONTROLLABLE,
                               f"cannot stop from the start velocity (path speed {sd0:.3g}) within the "
                               f"limits before the first stop", prof.code.name)
            raise _Failure(TimingStatus.TOPPRA_FAILED, f"TOPPRA failed: {prof.code.value}", prof.code.name)
        return prof

    def _fail(self, t0, status, reason, code=None) -> TimingResult:
        log.info("timing failed: %s", reason)
        return TimingResult(status, reason, code, time_ms=1e3 * (time.perf_counter() - t0))
