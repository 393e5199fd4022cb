"""Linearised collision avoidance: velocity-damper rows for pairs under the trigger."""

from __future__ import annotations

import numpy as np

from rotri_exec.projection.linear import LinearInequality
from rotri_exec.types import NQ


class CollisionAvoidance:
    """``d + grad_d . delta_s >= margin`` at every close pair of every collision sample.

    The row is mink/pink's velocity damper in the trajectory's position form:
    ``-grad_d . delta_s <= gain * (d - margin)`` while the pair is farther than the margin
    (it may close at most ``gain`` of its gap per step), and the full correction
    ``-grad_d . delta_s <= d - margin`` once it is inside (penetrations are pushed out
    to the margin in one linearised step, at most ``max_push`` deeper per step). ``delta_s = (1 - alpha) delta[t0] + alpha
    delta[t1]`` for a sample between two steps.

    Args:
        margin: distance every pair must keep [m].
        gain: damper gain in (0, 1].
        max_push: largest distance increase demanded in one step [m].
    """

    def __init__(self, margin: float, gain: float = 1.0, max_push: float = np.inf):
        self.margin = margin
        self.gain = gain
        self.max_push = max_push

    def compute_qp_inequalities(self, state) -> LinearInequality:
        n = state.n
        rows_G, rows_h = [], []
        for s in state.samples:
            k = len(s.distance)
            if k == 0:
                continue
            G = np.zeros((k, n))
            G[:, s.t0 * NQ:(s.t0 + 1) * NQ] -= (1.0 - s.alpha) * s.gradient
            if s.alpha > 0.0:
                G[:, s.t1 * NQ:(s.t1 + 1) * NQ] -= s.alpha * s.gradient
            gap = s.distance - self.margin
            rows_G.append(G)
            rows_h.append(np.where(gap > 0.0, self.gain * gap, np.maximum(gap, -self.max_push)))
        if not rows_G:
            return LinearInequality(np.zeros((0, n)), np.zeros(0))
        return LinearInequality(np.vstack(rows_G), np.concatenate(rows_h))
