"""Linearised collision avoidance: velocity-damper rows for pairs under the trigger."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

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

    def compute_qp_inequalities(self, state, sparse: bool = False) -> LinearInequality:
        """One row per (waypoint or segment, pair): on a segment sampled densely only the
        sample where the pair is closest gives a row (the others are nearly parallel).
        ``sparse``: G as a scipy CSR matrix (12 or 24 nonzeros per row)."""
        n = state.n
        col = state.offsets()  # columns of the variable steps (-1: fixed)
        # only fixed steps: the row cannot change (and is satisfied)
        samples = [s for s in state.samples if len(s.distance) and (col[s.t0] >= 0 or col[s.t1] >= 0)]
        if not samples:
            G = sp.csr_matrix((0, n))
            return LinearInequality(G if sparse else G.toarray(), np.zeros(0))
        if all(hasattr(s.proximities, "keys") for s in samples):
            chosen = self._closest_batched(samples)
        else:
            chosen = self._closest(samples)
        m = len(chosen)
        s_of = [samples[i] for i, _ in chosen]
        grads = state.pair_gradients([(s, k) for s, (_, k) in zip(s_of, chosen)])  # only the rows' pairs
        d = np.array([s.distance[k] for s, (_, k) in zip(s_of, chosen)])
        margin = np.full(m, self.margin)
        if self.object_names:
            obj = [s.pairs[k][0] in self.object_names or s.pairs[k][1] in self.object_names
                   for s, (_, k) in zip(s_of, chosen)]
            margin[np.asarray(obj, bool)] = self.object_margin
        t0 = np.array([s.t0 for s in s_of])
        t1 = np.array([s.t1 for s in s_of])
        alpha = np.array([s.alpha for s in s_of])
        r = np.arange(m)[:, None]
        j = np.arange(NQ)[None]
        a = col[t0] >= 0
        b = (alpha > 0.0) & (col[t1] >= 0)
        ri = np.concatenate([np.broadcast_to(r[a], (int(a.sum()), NQ)).ravel(),
                             np.broadcast_to(r[b], (int(b.sum()), NQ)).ravel()])
        ci = np.concatenate([(col[t0[a]][:, None] + j).ravel(), (col[t1[b]][:, None] + j).ravel()])
        vals = np.concatenate([(-(1.0 - alpha[a])[:, None] * grads[a]).ravel(), (-alpha[b][:, None] * grads[b]).ravel()])
        G = sp.csr_matrix((vals, (ri, ci)), shape=(m, n))  # duplicates (t0 == t1) are summed
        gap = d - margin
        return LinearInequality(G if sparse else G.toarray(),
                                np.where(gap > 0.0, self.gain * gap, np.maximum(gap, -self.max_push)))

    @staticmethod
    def _closest(samples) -> list[tuple[int, int]]:
        """(sample index, pair index) of the closest sample of each (t0, t1, pair), in order of
        first appearance."""
        best: dict = {}  # (t0, t1, pair) -> (distance, sample, pair index)
        for i, s in enumerate(samples):
            for k, (d, pair) in enumerate(zip(s.distance, s.pairs)):
                key = (s.t0, s.t1, pair)
                if key not in best or d < best[key][0]:
                    best[key] = (d, i, k)
        return [(i, k) for _, i, k in best.values()]

    @staticmethod
    def _closest_batched(samples) -> list[tuple[int, int]]:
        """:meth:`_closest` over the samples' integer pair keys, in numpy."""
        lens = np.array([len(s.distance) for s in samples])
        si = np.repeat(np.arange(len(samples)), lens)
        k = np.arange(lens.sum()) - np.repeat(np.cumsum(lens) - lens, lens)
        t0 = np.repeat([s.t0 for s in samples], lens)
        t1 = np.repeat([s.t1 for s in samples], lens)
        key = np.concatenate([s.proximities.keys for s in samples])
        d = np.concatenate([s.distance for s in samples])
        order = np.lexsort((d, key, t1, t0))  # stable: of equal distances the first sample wins
        g = np.stack([t0, t1, key], 1)[order]
        head = np.ones(len(order), bool)
        head[1:] = np.any(g[1:] != g[:-1], axis=1)
        group = np.cumsum(head) - 1
        first = np.full(int(group[-1]) + 1, len(order))
        np.minimum.at(first, group, order)  # each group's first appearance
        pick = order[head][np.argsort(first, kind="stable")]
        return list(zip(si[pick].tolist(), k[pick].tolist()))
