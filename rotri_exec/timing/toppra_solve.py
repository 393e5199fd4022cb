"""TOPPRA on one segment: constant path acceleration per stage, and a measured
correction of TOPPRA's overshoot between gridpoints.

The problem per stage is toppra's: joint accelerations |q'(s) u + q''(s) x| <= alim in
the interpolation scheme (at both ends of the stage), x = sdot^2 below the joint velocity
(and optional TCP speed) bounds at the gridpoints. It is solved either by toppra's TOPPRA
with the seidel solver wrapper (``solver="toppra"``) or by its compiled twin in
:mod:`rotri_exec.timing.reach` (``"compiled"``, the default; same answer to ~1e-8).

TOPPRA enforces the limits at its gridpoints only; between them the path derivatives
change and the sampled joint acceleration overshoots (measured here on a wiggly 12-DOF
path: +13% with 100 gridpoints and the interpolation scheme, +0.8% with 1000). Instead of
paying for 10x more gridpoints, :func:`solve_segment` measures the overshoot of every
stage on a sub-grid; a small overshoot is removed by a uniform slow-down, a larger one by
tightening the limits of the stages that overshoot by exactly the measured ratio and
solving again, then slowing down by what is left.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm as talgo
from toppra.constraint import DiscretizationType
from toppra.constraint.linear_constraint import LinearConstraint, canlinear_colloc_to_interpolate

from rotri_exec.timing import reach
from rotri_exec.timing.path import SegmentPath

log = logging.getLogger(__name__)
logging.getLogger("toppra").setLevel(logging.ERROR)  # its warnings are reported as statuses

SUBSAMPLES = 6  # points per TOPPRA stage at which the overshoot is measured
RETURN_OK = toppra.algorithm.ParameterizationReturnCode.Ok
X_MAX = 1e8  # bound on sdot^2 where no velocity limit binds (q'(s) = 0)


class _PrecomputedAcceleration(LinearConstraint):
    """|q'(s_i) u + q''(s_i) x| <= alim / scale_i, interpolation scheme, arrays given.

    toppra's ``JointAccelerationConstraint`` formats its limits into a string on every
    construction (about 1.5 ms here); this one takes arrays that are already computed.
    """

    def __init__(self, ps, pss, alim, scale, gridpoints):
        super().__init__()
        self.discretization_type = DiscretizationType.Interpolation
        self.identical = True
        d = ps.shape[1]
        F = np.vstack([np.eye(d), -np.eye(d)])
        g = np.concatenate([alim, alim])
        a, b = ps * scale[:, None], pss * scale[:, None]
        self._params = canlinear_colloc_to_interpolate(a, b, np.zeros_like(a), F, g, None, None,
                                                       gridpoints, identical=True)

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        return self._params


class _PathVelocityBound(LinearConstraint):
    """x = sdot^2 <= xmax_i (joint velocity and TCP speed limits, per gridpoint)."""

    def __init__(self, xmax):
        super().__init__()
        self.identical = True
        self._xbound = np.stack([np.zeros_like(xmax), xmax], axis=1)

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        return None, None, None, None, None, None, self._xbound


@dataclass
class Profile:
    """A time-optimal path parametrization with constant path acceleration per stage.

    Attributes:
        ss: [N+1] gridpoints (path parameter).
        sd: [N+1] path velocity at the gridpoints.
        us: [N] path acceleration in each stage.
        ts: [N+1] time at the gridpoints [s] (ts[0] = 0).
        code: TOPPRA's return code (``ParameterizationReturnCode``).
        vel_ratio, acc_ratio, tcp_ratio: worst sub-grid value / limit.
        solves: TOPPRA runs used.
    """

    ss: np.ndarray
    sd: np.ndarray
    us: np.ndarray
    ts: np.ndarray
    code: object
    vel_ratio: float = np.nan
    acc_ratio: float = np.nan
    tcp_ratio: float = np.nan
    solves: int = 0
    ts_unscaled: float = np.nan  # [s] duration before the uniform slow-down

    @property
    def ok(self) -> bool:
        return self.code == RETURN_OK

    @property
    def duration(self) -> float:
        return float(self.ts[-1])

    @classmethod
    def from_velocities(cls, ss, sd, code=RETURN_OK) -> Profile:
        """Constant-acceleration stages through the path velocities (ParametrizeConstAccel's math)."""
        ds = np.diff(ss)
        xs = sd * sd
        us = 0.5 * np.diff(xs) / ds
        denom = sd[:-1] + sd[1:]
        dts = np.where(denom > 0, 2.0 * ds / np.maximum(denom, 1e-300), np.inf)
        ts = np.concatenate([[0.0], np.cumsum(dts)])
        return cls(ss, sd, us, ts, code, ts_unscaled=float(ts[-1]))

    def scaled(self, k: float) -> Profile:
        """The same path k times slower (velocities / k, accelerations / k^2)."""
        return Profile(self.ss, self.sd / k, self.us / (k * k), self.ts * k, self.code,
                       self.vel_ratio / k, self.acc_ratio / (k * k), self.tcp_ratio / k, self.solves,
                       self.ts_unscaled)

    def eval(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path position, velocity and acceleration at times t [M] (clamped to the profile)."""
        t = np.clip(t, 0.0, self.ts[-1])
        i = np.clip(np.searchsorted(self.ts, t, side="right") - 1, 0, len(self.us) - 1)
        tau = t - self.ts[i]
        u = self.us[i]
        sd = self.sd[i] + u * tau
        s = self.ss[i] + self.sd[i] * tau + 0.5 * u * tau * tau
        return np.minimum(s, self.ss[-1]), np.maximum(sd, 0.0), u


class SegmentLimits:
    """Per-joint limits and the optional TCP speed limit of one segment."""

    def __init__(self, vel: np.ndarray, acc: np.ndarray, tcp_speed: float | None, tcp_rate=None):
        self.vel = vel  # [12] rad/s
        self.acc = acc  # [12] rad/s^2
        self.tcp_speed = tcp_speed  # m/s or None
        self.tcp_rate = tcp_rate  # callable s[M] -> [M, 2] TCP speed per unit path speed [m]


def _stage_ratios(path: SegmentPath, prof: Profile, lim: SegmentLimits):
    """Worst velocity / acceleration / TCP ratio in each stage, on a sub-grid [N] each."""
    N = len(prof.us)
    if lim.tcp_speed is None:  # the compiled kernel (same sub-grid, same formulas)
        rv, ra = reach.stage_ratios(path.coefficients, path.knots, path.stage_interval, prof.ss, prof.sd,
                                    prof.us, lim.vel, lim.acc, SUBSAMPLES)
        return rv, ra, np.zeros(N)
    theta = np.linspace(0.0, 1.0, SUBSAMPLES)
    ds = np.diff(prof.ss)
    s = (prof.ss[:-1, None] + ds[:, None] * theta[None]).ravel()  # [N * M]
    x = (prof.sd[:-1, None] ** 2 + 2.0 * prof.us[:, None] * ds[:, None] * theta[None]).ravel()
    x = np.maximum(x, 0.0)
    u = np.repeat(prof.us, SUBSAMPLES)
    qs, qss = path.d1(s), path.d2(s)
    vel = np.abs(qs) * np.sqrt(x)[:, None] / lim.vel
    acc = np.abs(qs * u[:, None] + qss * x[:, None]) / lim.acc
    rv = vel.max(axis=1).reshape(N, SUBSAMPLES).max(axis=1)
    ra = acc.max(axis=1).reshape(N, SUBSAMPLES).max(axis=1)
    if lim.tcp_speed is not None and lim.tcp_rate is not None:
        rt = (lim.tcp_rate(s).max(axis=1) * np.sqrt(x) / lim.tcp_speed).reshape(N, SUBSAMPLES).max(axis=1)
    else:
        rt = np.zeros(N)
    return rv, ra, rt


_CODES = {reach.OK: RETURN_OK, reach.FAIL_UNCONTROLLABLE: talgo.ParameterizationReturnCode.FailUncontrollable,
          reach.ERR_UNKNOWN: talgo.ParameterizationReturnCode.ErrUnknown}


def _solve_once(path: SegmentPath, gp, ps, pss, xmax, lim: SegmentLimits, acc_scale, sd_start, solver):
    if solver == "compiled":
        A, B = reach.interpolation_rows(ps, pss, gp, lim.acc, acc_scale)
        code, xs, _ = reach.reachability(A, B, xmax, np.diff(gp), float(sd_start) ** 2, 0.0)
        code = _CODES[code]
        if code != RETURN_OK:
            return Profile(gp, np.full(len(gp), np.nan), np.full(len(gp) - 1, np.nan),
                           np.full(len(gp), np.nan), code)
        sd = np.sqrt(np.maximum(xs, 0.0))
        sd[-1] = 0.0
        return Profile.from_velocities(gp, sd)
    cons = [_PathVelocityBound(xmax), _PrecomputedAcceleration(ps, pss, lim.acc, acc_scale, gp)]
    inst = talgo.TOPPRA(cons, path, gridpoints=gp, solver_wrapper="seidel",
                        parametrizer="ParametrizeConstAccel")
    _, sd, _ = inst.compute_parameterization(sd_start, 0.0)
    code = inst.problem_data.return_code
    if code != RETURN_OK or sd is None or not np.all(np.isfinite(sd)):
        return Profile(gp, np.full(len(gp), np.nan), np.full(len(gp) - 1, np.nan),
                       np.full(len(gp), np.nan), code if code != RETURN_OK else
                       talgo.ParameterizationReturnCode.ErrUnknown)
    sd = np.maximum(sd, 0.0)
    sd[-1] = 0.0
    return Profile.from_velocities(gp, sd)


def solve_segment(path: SegmentPath, lim: SegmentLimits, corrections: int, margin: float,
                  sd_start: float = 0.0, allow_slowdown: bool = True,
                  slowdown_threshold: float = 0.005, solver: str = "toppra") -> Profile:
    """Time-optimal parametrization of one segment path, from rest (or ``sd_start``) to rest.

    After each TOPPRA solve the velocity, acceleration and TCP ratios are measured on a
    sub-grid of every stage. A remaining overshoot is removed by a uniform slow-down when
    that costs at most ``slowdown_threshold`` of the duration (and ``allow_slowdown``);
    otherwise the stages that overshoot get their limits tightened by the measured ratio
    and TOPPRA runs again, up to ``corrections`` times; the uniform slow-down then removes
    whatever is left.

    Args:
        path: the segment's geometric path with its gridpoints.
        lim: joint and TCP limits.
        corrections: most re-solves with locally tightened limits.
        margin: aim at (1 - margin) of each limit.
        sd_start: path speed at the start (0 = at rest).
        allow_slowdown: False when the start speed must be kept (the slow-down scales it).
        slowdown_threshold: largest relative slow-down accepted without a re-solve.
        solver: ``"toppra"`` (toppra's TOPPRA with the seidel solver wrapper) or
            ``"compiled"`` (:mod:`rotri_exec.timing.reach`, the same problem compiled).
    Returns:
        A :class:`Profile` whose ``code`` is TOPPRA's return code.
    """
    gp = path.gridpoints
    ps, pss = path.d1(gp), path.d2(gp)
    target = 1.0 - margin
    with np.errstate(divide="ignore"):
        xmax = np.min((lim.vel / np.maximum(np.abs(ps), 1e-12)) ** 2, axis=1)
        if lim.tcp_speed is not None and lim.tcp_rate is not None:
            xmax = np.minimum(xmax, (lim.tcp_speed / np.maximum(lim.tcp_rate(gp).max(axis=1), 1e-12)) ** 2)
    xmax = np.minimum(xmax * target * target, X_MAX)
    acc_scale = np.full(len(gp), 1.0 / target)
    prof, k = None, 1.0
    for attempt in range(corrections + 1):
        prof = _solve_once(path, gp, ps, pss, xmax, lim, acc_scale, sd_start, solver)
        prof.solves = attempt + 1
        if not prof.ok:
            return prof
        rv, ra, rt = _stage_ratios(path, prof, lim)
        rvt = np.maximum(rv, rt)
        prof.vel_ratio, prof.acc_ratio, prof.tcp_ratio = float(rv.max()), float(ra.max()), float(rt.max())
        k = max(1.0, rvt.max() / target, np.sqrt(ra.max() / target))
        if k <= 1.0 + 1e-9 or (allow_slowdown and k <= 1.0 + slowdown_threshold) or attempt == corrections:
            break
        # tighten both gridpoints of every stage that overshoots, by its measured ratio
        fa = np.maximum(ra / target, 1.0)
        fv = np.maximum(rvt / target, 1.0)
        acc_scale = acc_scale * np.maximum(np.r_[fa, 1.0], np.r_[1.0, fa])
        xmax = xmax / np.maximum(np.r_[fv, 1.0], np.r_[1.0, fv]) ** 2
    if k > 1.0 + 1e-9 and allow_slowdown:
        log.debug("uniform slow-down %.4f after %d solves", k, prof.solves)
        prof = prof.scaled(k)
    return prof
