"""Re-check of a joint path at the swept resolution, independent of how it was planned.

Every waypoint is checked exactly (Coal distances of the pairs that the broadphase
cannot rule out) and every segment that the motion certificate of
:mod:`rotri_exec.projection.swept` cannot clear is sampled so that no point moves more
than ``resolution`` between checked configurations.
"""

from __future__ import annotations

import itertools

import numpy as np

from rotri_exec.projection.swept import lever_motion, segment_samples

_EXACT_BELOW = 0.03  # [m] pairs closer than this get exact distances (others: a lower bound)


def interpolate(path: np.ndarray, max_step: float) -> np.ndarray:
    """[N, 12] -> [M, 12]: straight segments subdivided so that no joint moves more than max_step."""
    path = np.asarray(path, float)
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, int(np.ceil(np.abs(b - a).max() / max_step - 1e-9)))
        s = np.arange(1, n + 1)[:, None] / n
        out.append(a + s * (b - a))
    return np.vstack(out)


def swept_min_distance(proximity, path: np.ndarray, resolution: float, held=None) -> tuple[float, int, float]:
    """Smallest distance along a path: (distance [m], segment index, alpha on it).

    ``proximity`` has ``min_distances_batch(Q, held, threshold)`` (and optionally
    ``segment_motion``); distances above ``_EXACT_BELOW`` count as ``_EXACT_BELOW``.
    """
    path = np.atleast_2d(np.asarray(path, float))
    hl = None if held is None else [held] * len(path)
    d_way = proximity.min_distances_batch(path, hl, _EXACT_BELOW)
    k = int(np.argmin(d_way))
    best = (float(d_way[k]), max(k - 1, 0) if k == len(path) - 1 and k > 0 else k, 0.0 if k < len(path) - 1 else 1.0)
    if len(path) < 2:
        return best
    motion = proximity.segment_motion(path) if hasattr(proximity, "segment_motion") else lever_motion(path)
    samples = segment_samples(path, d_way, resolution, threshold=0.0, motion=motion, max_per_segment=10_000)
    if samples:
        t = np.array([s[0] for s in samples])
        a = np.array([s[1] for s in samples])[:, None]
        Q = (1.0 - a) * path[t] + a * path[t + 1]
        d_sub = proximity.min_distances_batch(Q, None if held is None else [held] * len(Q), _EXACT_BELOW)
        j = int(np.argmin(d_sub))
        if d_sub[j] < best[0]:
            best = (float(d_sub[j]), int(t[j]), float(a[j, 0]))
    return best
