"""Joint position and velocity limits along a joint trajectory."""

from __future__ import annotations

import time

import numpy as np

from rotri_exec.model import DualArmModel

from .config import CheckConfig
from .context import CheckContext
from .report import CheckReport


def _joint_where(model: DualArmModel, step: int, j: int) -> dict:
    return {"step": int(step), "arm": "left" if j < 6 else "right", "joint": model.model.names[1 + int(j)]}


class JointLimitCheck:
    """Margin to the nearest joint limit at every waypoint [rad], positive = inside."""

    name = "joint_limits"

    def __init__(self, config: CheckConfig):
        self.cfg = config

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.traj`` and ``ctx.model``."""
        t0 = time.perf_counter()
        q, model = ctx.traj.q, ctx.model
        m = np.minimum(q - model.lower, model.upper - q)  # [T, 12]
        per_step = m.min(axis=1)
        t, j = np.unravel_index(int(np.argmin(m)), m.shape)
        worst = float(m[t, j])
        return CheckReport(self.name, worst >= -self.cfg.limit_tol, worst, "rad", _joint_where(model, t, j),
                           0.0, per_step, {"violations": int(np.sum(per_step < -self.cfg.limit_tol))},
                           time_ms=1e3 * (time.perf_counter() - t0))


class JointVelocityCheck:
    """Velocity headroom ``limit - |q[t] - q[t-1]| / dt`` [rad/s] for the nominal dt.

    Step t's value is the headroom of the segment arriving at t (NaN at step 0). Without a
    dt (a path, not a trajectory) the check does not apply: passed, worst None.
    """

    name = "joint_velocity"

    def __init__(self, config: CheckConfig):
        self.cfg = config
        self.limits = config.velocity_limits

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.traj`` and ``ctx.model``."""
        t0 = time.perf_counter()
        traj = ctx.traj
        T = len(traj.q)
        if traj.dt is None or T < 2:
            why = "no nominal dt" if traj.dt is None else "a single waypoint"
            return CheckReport(self.name, True, None, "rad/s", {}, 0.0, None, {"skipped": why},
                               time_ms=1e3 * (time.perf_counter() - t0))
        v = np.abs(np.diff(traj.q, axis=0)) / traj.dt  # [T-1, 12]
        h = self.limits - v
        per_step = np.concatenate([[np.nan], h.min(axis=1)])
        t, j = np.unravel_index(int(np.argmin(h)), h.shape)
        worst = float(h[t, j])
        return CheckReport(self.name, worst >= 0.0, worst, "rad/s", _joint_where(ctx.model, t + 1, j), 0.0,
                           per_step, {"max_velocity": float(v.max()), "dt": float(traj.dt),
                                      "violations": int(np.sum(h.min(axis=1) < 0))},
                           time_ms=1e3 * (time.perf_counter() - t0))
