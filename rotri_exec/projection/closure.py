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
        """[S, 6] closure errors at the hold steps (batched :func:`closure_error`)."""
        return closure_errors(state.tcp[self.steps, 0], state.tcp[self.steps, 1], self.T_lr0).reshape(-1, 6)

    def compute_qp_equalities(self, state, sparse: bool = False) -> LinearEquality:
        """Rows of the hold steps that are QP variables (a fixed step's row cannot change);
        ``sparse``: A as a scipy CSR matrix."""
        import scipy.sparse as sp

        col = state.offsets()
        steps = self.steps[col[self.steps] >= 0]
        S = len(steps)
        if S == 0:
            A = sp.csr_matrix((0, state.n))
            return LinearEquality(A if sparse else A.toarray(), np.zeros(0))
        Tl, Tr = state.tcp[steps, 0], state.tcp[steps, 1]
        Jl, Jr = state.tcp_jacobian[steps, 0], state.tcp_jacobian[steps, 1]
        blocks = closure_jacobians(Tl, Tr, Jl, Jr)  # [S, 6, 12]
        rows = np.broadcast_to(np.arange(6 * S).reshape(S, 6)[:, :, None], blocks.shape)
        cols = np.broadcast_to((col[steps][:, None] + np.arange(NQ)[None])[:, None, :], blocks.shape)
        A = sp.csr_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(6 * S, state.n))
        b = -closure_errors(Tl, Tr, self.T_lr0).reshape(-1)
        return LinearEquality(A if sparse else A.toarray(), b)


def closure_errors(T_left: np.ndarray, T_right: np.ndarray, T_lr0: np.ndarray) -> np.ndarray:
    """[S, 6] :func:`closure_error` of S pairs of TCP placements [S, 4, 4]."""
    RL = T_left[:, :3, :3]
    RLt = np.swapaxes(RL, -1, -2)
    p_rel = np.einsum("sij,sj->si", RLt, T_right[:, :3, 3] - T_left[:, :3, 3])
    R_rel = RLt @ T_right[:, :3, :3]
    return np.concatenate([p_rel - T_lr0[:3, 3], quat_log(matrix_to_quat(R_rel @ T_lr0[:3, :3].T))], axis=-1)


def closure_jacobians(T_left, T_right, J_left, J_right) -> np.ndarray:
    """[S, 6, 12] :func:`closure_jacobian` of S steps."""
    RLt = np.swapaxes(T_left[:, :3, :3], -1, -2)
    r = T_right[:, :3, 3] - T_left[:, :3, 3]
    sk = np.zeros((len(r), 3, 3))
    sk[:, 0, 1], sk[:, 0, 2], sk[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    sk[:, 1, 0], sk[:, 2, 0], sk[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    Jp = RLt @ (J_right[:, :3] - J_left[:, :3] + sk @ J_left[:, 3:])
    Jr = RLt @ (J_right[:, 3:] - J_left[:, 3:])
    return np.concatenate([Jp, Jr], axis=1)
