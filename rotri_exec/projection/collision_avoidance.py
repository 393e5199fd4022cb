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
        object_names: scene objects; a pair with one of them keeps ``object_margin``
            instead (0 by default: fingers touch what they grasp, they must not enter it).
    """

    def __init__(self, margin: float, gain: float = 1.0, max_push: float = np.inf,
                 object_names=frozenset(), object_margin: float = 0.0):
        self.margin = margin
        self.gain = gain
        self.max_push = max_push
        self.object_names = frozenset(object_names)
        self.object_margin = object_margin

    def compute_qp_inequalities(self, state) -> LinearInequality:
        """One row per (waypoint or segment, pair): on a segment sampled densely only the
        sample where the pair is closest gives a row (the others are nearly parallel)."""
        n = state.n
        col = state.offsets()  # columns of the variable steps (-1: fixed)
        best: dict = {}  # (t0, t1, pair) -> (distance, sample, row index)
        for s in state.samples:
            if col[s.t0] < 0 and col[s.t1] < 0:
                continue  # only fixed steps: the row cannot change (and is satisfied)
            for k, (d, pair) in enumerate(zip(s.distance, s.pairs)):
                key = (s.t0, s.t1, pair)
                if key not in best or d < best[key][0]:
                    best[key] = (d, s, k)
        if not best:
            return LinearInequality(np.zeros((0, n)), np.zeros(0))
        G = np.zeros((len(best), n))
        d = np.empty(len(best))
        margin = np.full(len(best), self.margin)
        grads = state.pair_gradients([(s, k) for _, s, k in best.values()])  # only the rows' pairs
        for r, ((_, _, pair), (dist, s, k)) in enumerate(best.items()):
            if self.object_names and (pair[0] in self.object_names or pair[1] in self.object_names):
                margin[r] = self.object_margin
            grad = grads[r]
            if col[s.t0] >= 0:
                G[r, col[s.t0]:col[s.t0] + NQ] -= (1.0 - s.alpha) * grad
            if s.alpha > 0.0 and col[s.t1] >= 0:
                G[r, col[s.t1]:col[s.t1] + NQ] -= s.alpha * grad
            d[r] = dist
        gap = d - margin
        return LinearInequality(G, np.where(gap > 0.0, self.gain * gap, np.maximum(gap, -self.max_push)))
