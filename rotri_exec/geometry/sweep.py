"""Swept checking: subdivide joint segments so that no point moves more than a resolution.

For a segment q -> q + dq, a point beyond joint j moves at most ``sum_j |dq_j| * lever_j``
along the straight joint-space path, where ``lever_j`` bounds the distance of every point
beyond joint j (robot geometry and held objects) from its axis. Subdividing into
``n = ceil(bound / resolution)`` equal parts keeps each part's motion below the resolution.
Along a part where every point moves at most ``b_arm`` per arm, any signed distance
changes at most ``delta = 2 max(b_left, b_right)`` (1-Lipschitz in each body's motion),
so ``(d_k + d_{k+1} - delta) / 2`` is a certified lower bound of the distance in between.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.exceptions import InvalidInput


def arm_motion_bounds(dq: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """dq [S, 12], lever [12] -> [S, 2] bound of any point's motion per arm [m]."""
    m = np.abs(dq) * lever
    return np.stack([m[:, :6].sum(1), m[:, 6:].sum(1)], axis=1)


def substep_counts(q: np.ndarray, lever: np.ndarray, resolution: float, max_substeps: int) -> np.ndarray:
    """[T-1] number of equal parts of each segment of q [T, 12] (>= 1).

    ``lever`` is [12] or [T-1, 12] (when held objects change the lever arms per segment).
    """
    dq = np.diff(q, axis=0)
    lever = np.broadcast_to(lever, dq.shape)
    bound = (np.abs(dq) * lever)
    b = np.maximum(bound[:, :6].sum(1), bound[:, 6:].sum(1))
    n = np.maximum(1, np.ceil(b / resolution - 1e-12)).astype(np.int64)
    if len(n) and n.max() > max_substeps:
        t = int(np.argmax(n))
        raise InvalidInput("trajectory.q", f"segment {t} -> {t + 1} moves a point up to {b[t]:.3f} m, "
                           f"{n[t]} sub-steps at resolution {resolution} m (limit {max_substeps}): "
                           "a jump, not a trajectory")
    return n


def subdivide(q: np.ndarray, counts: np.ndarray):
    """Checked configurations of q [T, 12] with counts [T-1] parts per segment.

    Returns Q [N, 12], step [N], substep [N]: segment t contributes q_t + (s / n_t) dq_t for
    s = 0..n_t-1; the last waypoint comes last (substep 0).
    """
    T = len(q)
    if T == 1:
        return q.copy(), np.zeros(1, np.int64), np.zeros(1, np.int64)
    step = np.repeat(np.arange(T - 1), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    sub = np.arange(len(step)) - np.repeat(starts, counts)
    frac = sub / np.repeat(counts, counts)
    Q = q[step] + frac[:, None] * (q[step + 1] - q[step])
    Q = np.vstack([Q, q[-1:]])
    step = np.concatenate([step, [T - 1]])
    sub = np.concatenate([sub, [0]])
    return Q, step, sub
