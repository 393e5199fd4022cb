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

    def compute_qp_inequalities(self, state, sparse: bool = False) -> LinearInequality:
        """``sparse``: G as a scipy CSR matrix (two nonzeros per row)."""
        import scipy.sparse as sp

        q = state.q  # [T, 12]
        T = len(q)
        n = state.n
        col = state.offsets()  # columns of the variable steps (-1: fixed)
        first = 0 if self.q_before is not None else 1
        # rows whose two steps are both fixed cannot change: skipped
        t = np.arange(first, T)
        prev_col = np.where(t > 0, col[np.maximum(t - 1, 0)], -1)
        t = t[(col[t] >= 0) | (prev_col >= 0)]
        prev_col = np.where(t > 0, col[np.maximum(t - 1, 0)], -1)
        K = len(t)
        r = np.arange(NQ)
        rows = (np.arange(K)[:, None] * NQ + r[None])  # [K, 12]
        ri, ci, vals = [], [], []
        own = col[t] >= 0
        ri.append(rows[own].ravel())
        ci.append((col[t[own]][:, None] + r[None]).ravel())
        vals.append(np.ones(int(own.sum()) * NQ))
        back = prev_col >= 0
        ri.append(rows[back].ravel())
        ci.append((prev_col[back][:, None] + r[None]).ravel())
        vals.append(-np.ones(int(back.sum()) * NQ))
        G = sp.csr_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))), shape=(K * NQ, n))
        diff = np.empty((K, NQ))
        later = t > 0
        diff[later] = q[t[later]] - q[t[later] - 1]
        if np.any(~later):
            diff[~later] = q[0] - self.q_before
        lim = np.tile(self.step, K)
        d = diff.ravel()
        # the current violation may exceed the limit: the rows then demand it be removed
        return LinearInequality(G if sparse else G.toarray(), lim - d, -lim - d)
