"""Which segments between waypoints need collision samples, and where.

A conservative certificate: along the straight joint segment q[t] -> q[t+1] no two
points of the robot approach each other by more than ``M`` (from the proximity
source's ``segment_motion``, else ``lever * sum_j |dq_j|`` with ``lever`` bounding the
distance of every robot point from every joint axis), so every configuration of the
segment is within ``M / 2`` of an end point and keeps a distance of at least
``min(d_t, d_t+1) - M / 2``. Segments without that certificate get samples every
``resolution`` of point motion.
"""

from __future__ import annotations

import numpy as np

LEVER = 1.0  # [m] > reach of the xArm6 with its gripper (0.7 m + 0.18 m) plus the capsule radii


def lever_motion(q: np.ndarray, lever: float = LEVER) -> np.ndarray:
    """[T-1] ``lever * sum_j |dq_j|`` per segment (both arms) [m]."""
    return lever * np.abs(np.diff(q, axis=0)).sum(axis=1)


def segment_samples(q: np.ndarray, d_way: np.ndarray, resolution: float, threshold: float,
                    motion: np.ndarray | None = None, max_per_segment: int = 200) -> list[tuple[int, float]]:
    """(t, alpha) samples on the segments whose certificate does not clear ``threshold``.

    Args:
        q: [T, 12] joint trajectory [rad].
        d_way: [T] smallest pair distance at each waypoint [m] (a lower bound is fine).
        resolution: point motion between samples [m].
        threshold: distance a certified segment must keep [m].
        motion: [T-1] relative-motion bound per segment [m] (default :func:`lever_motion`).

    A segment with a colliding end point is already known to be bad: it gets at most 8
    samples (enough to linearise it) instead of the full resolution.
    """
    out = []
    if len(q) < 2:
        return out
    M = lever_motion(q) if motion is None else np.asarray(motion, float)  # [T-1]
    cert = np.minimum(d_way[:-1], d_way[1:]) - 0.5 * M
    for t in np.flatnonzero(cert <= threshold):
        cap = max_per_segment if min(d_way[t], d_way[t + 1]) >= 0.0 else min(max_per_segment, 8)
        n = int(min(cap, np.ceil(M[t] / resolution)))
        out.extend((int(t), k / n) for k in range(1, n))
    return out
