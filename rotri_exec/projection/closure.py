"""The RoTri closure of a bimanual hold as linearised equalities.

While both grippers hold the same object, the pose of the right TCP in the left TCP
frame must stay at its grasp-time value ``T_lr0``. The 6-D error at step t is
``e = [p_rel - p_rel0, log(R_rel R_rel0^T)]`` (in the left TCP frame) with
``p_rel = R_L^T (p_R - p_L)`` and ``R_rel = R_L^T R_R``; its Jacobian from the
world-aligned TCP Jacobians is

    d p_rel = R_L^T (Jv_R - Jv_L + [p_R - p_L]_x Jw_L) dq
    d e_rot = R_L^T (Jw_R - Jw_L) dq

and the equality ``J_e delta = -e`` removes the drift in one linearised step.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.projection.linear import LinearEquality, skew
from rotri_exec.spatial import matrix_to_quat, quat_log
from rotri_exec.types import NQ


def closure_error(T_left: np.ndarray, T_right: np.ndarray, T_lr0: np.ndarray) -> np.ndarray:
    """[6] closure error (position [m], rotation vector [rad]) in the left TCP frame."""
    RL = T_left[:3, :3]
    p_rel = RL.T @ (T_right[:3, 3] - T_left[:3, 3])
    R_rel = RL.T @ T_right[:3, :3]
    return np.concatenate([p_rel - T_lr0[:3, 3], quat_log(matrix_to_quat(R_rel @ T_lr0[:3, :3].T))])


def closure_jacobian(T_left: np.ndarray, T_right: np.ndarray, J_left: np.ndarray, J_right: np.ndarray) -> np.ndarray:
    """[6, 12] Jacobian of :func:`closure_error` (small-error approximation of the log)."""
    RL = T_left[:3, :3]
    r = T_right[:3, 3] - T_left[:3, 3]
    Jp = RL.T @ (J_right[:3] - J_left[:3] + skew(r) @ J_left[3:])
    Jr = RL.T @ (J_right[3:] - J_left[3:])
    return np.vstack([Jp, Jr])


class ClosureEquality:
    """Keeps the left->right TCP pose at ``T_lr0`` on the given steps.

    Args:
        steps: indices of the steps of the hold.
        T_lr0: [4, 4] right TCP in the left TCP frame at grasp time.
    """

    def __init__(self, steps, T_lr0: np.ndarray):
        self.steps = np.asarray(list(steps), int)
        self.T_lr0 = np.asarray(T_lr0, float)

    def errors(self, state) -> np.ndarray:
        """[S, 6] closure errors at the hold steps."""
        return np.array([closure_error(state.tcp[t, 0], state.tcp[t, 1], self.T_lr0)
                         for t in self.steps]).reshape(-1, 6)

    def compute_qp_equalities(self, state) -> LinearEquality:
        """Rows of the hold steps that are QP variables (a fixed step's row cannot change)."""
        col = state.offsets()
        steps = [int(t) for t in self.steps if col[t] >= 0]
        S = len(steps)
        A = np.zeros((6 * S, state.n))
        b = np.zeros(6 * S)
        for k, t in enumerate(steps):
            Tl, Tr = state.tcp[t]
            Jl, Jr = state.tcp_jacobian[t]
            A[6 * k:6 * k + 6, col[t]:col[t] + NQ] = closure_jacobian(Tl, Tr, Jl, Jr)
            b[6 * k:6 * k + 6] = -closure_error(Tl, Tr, self.T_lr0)
        return LinearEquality(A, b)
