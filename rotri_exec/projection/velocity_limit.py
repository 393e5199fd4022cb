"""Per-step joint velocity limits for the nominal time step, as two-sided rows."""

from __future__ import annotations

import numpy as np

from rotri_exec.projection.linear import LinearInequality
from rotri_exec.types import NQ

INNER = 1e-4  # relative margin inside the limit the rows aim at


class VelocityLimit:
    """``|q[t+1] - q[t]| <= v_max * dt`` for every joint and step.

    Args:
        v_max: [12] or scalar joint speed limit [rad/s].
        dt: nominal time step [s].
        q_before: optional [12] fixed configuration before step 0 (the measured state).
    """

    def __init__(self, v_max, dt: float, q_before: np.ndarray | None = None):
        # aimed a hair inside the limit: the QP meets its rows to its tolerance (~1e-6 rad/s over
        # the limit when the row is active), the checker's velocity check is strict
        self.step = np.broadcast_to(np.asarray(v_max, float) * dt * (1.0 - INNER), (NQ,)).copy()  # [12] rad
        self.q_before = None if q_before is None else np.asarray(q_before, float)

    def compute_qp_inequalities(self, state) -> LinearInequality:
        q = state.q  # [T, 12]
        T = len(q)
        n = state.n
        col = state.offsets()  # columns of the variable steps (-1: fixed)
        first = 0 if self.q_before is not None else 1
        # rows whose two steps are both fixed cannot change: skipped
        steps = [t for t in range(first, T) if col[t] >= 0 or (t > 0 and col[t - 1] >= 0)]
        m = len(steps) * NQ
        G = np.zeros((m, n))
        diff = np.empty((len(steps), NQ))
        r = np.arange(NQ)
        for k, t in enumerate(steps):
            rows = k * NQ + r
            if col[t] >= 0:
                G[rows, col[t] + r] = 1.0
            if t > 0:
                if col[t - 1] >= 0:
                    G[rows, col[t - 1] + r] = -1.0
                diff[k] = q[t] - q[t - 1]
            else:
                diff[k] = q[0] - self.q_before
        lim = np.tile(self.step, len(steps))
        d = diff.ravel()
        # the current violation may exceed the limit: the rows then demand it be removed
        return LinearInequality(G, lim - d, -lim - d)
