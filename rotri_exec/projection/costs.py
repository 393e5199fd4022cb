"""Quadratic objective terms of the projection, each ``compute_qp_objective(state) -> QuadraticCost``.

Variables are the step ``delta`` [T * 12] from the linearisation point ``state.q``.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.projection.linear import QuadraticCost
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import NQ


def tcp_error(T_target: np.ndarray, T_current: np.ndarray) -> np.ndarray:
    """[6] world-frame error [dp, dw] moving ``T_current`` onto ``T_target`` (4x4 each)."""
    from rotri_exec.spatial import matrix_to_quat, quat_log

    dp = T_target[:3, 3] - T_current[:3, 3]
    dw = quat_log(matrix_to_quat(T_target[:3, :3] @ T_current[:3, :3].T))
    return np.concatenate([dp, dw])


class EETracking:
    """``sum_t,arm w_p |p_target - p(q)|^2 + w_r |log(R_target R(q)^T)|^2``, linearised.

    Args:
        targets: [T, 2, 7] world TCP targets (left, right).
        w_position: [1/m^2]; w_rotation: [1/rad^2].
        steps: optional subset of steps to track (default all).
    """

    def __init__(self, targets: np.ndarray, w_position: float, w_rotation: float):
        self.targets = pose_to_matrix(np.asarray(targets, float))  # [T, 2, 4, 4]
        self.W = np.array([w_position] * 3 + [w_rotation] * 3)

    def residuals(self, state) -> np.ndarray:
        """[T, 2, 6] current errors."""
        T = state.T
        return np.array([[tcp_error(self.targets[t, a], state.tcp[t, a]) for a in range(2)]
                         for t in range(T)])

    def compute_qp_objective(self, state) -> QuadraticCost:
        n = state.n
        H = np.zeros((n, n))
        g = np.zeros(n)
        e = self.residuals(state)
        for t in range(state.T):
            sl = slice(t * NQ, (t + 1) * NQ)
            Hb = np.zeros((NQ, NQ))
            gb = np.zeros(NQ)
            for a in range(2):
                J = state.tcp_jacobian[t, a]  # [6, 12]
                WJ = self.W[:, None] * J
                Hb += J.T @ WJ
                gb -= WJ.T @ e[t, a]
            H[sl, sl] += 2.0 * Hb
            g[sl] += 2.0 * gb
        return QuadraticCost(H, g)


def second_difference(T: int) -> np.ndarray:
    """[(T - 2) * 12, T * 12] second-difference operator on a flattened trajectory."""
    D = np.zeros((max(T - 2, 0), T))
    for t in range(T - 2):
        D[t, t:t + 3] = (1.0, -2.0, 1.0)
    return np.kron(D, np.eye(NQ))


class CorrectionSmoothness:
    """``w |D2 (q + delta - q_ref)|^2``: second differences of the correction from q_ref.

    Penalising the correction rather than the path keeps the policy's own motion where
    nothing needs fixing (a feasible stretch stays exactly where it was) and spreads a
    local fix smoothly over the neighbouring steps.

    Args:
        q_ref: [T, 12] reference (the IK solution) [rad].
        weight: [1/rad^2].
    """

    def __init__(self, q_ref: np.ndarray, weight: float):
        self.q_ref = np.asarray(q_ref, float)
        self.weight = weight
        D = second_difference(len(self.q_ref))
        self._DtD = D.T @ D

    def compute_qp_objective(self, state) -> QuadraticCost:
        c = (state.q - self.q_ref).ravel()
        H = 2.0 * self.weight * self._DtD
        return QuadraticCost(H, H @ c)


class IKProximity:
    """``w |q + delta - q_ref|^2``: stay close to the IK solution (and keep H positive definite).

    Args:
        q_ref: [T, 12] the IK solution [rad]; weight: [1/rad^2].
    """

    def __init__(self, q_ref: np.ndarray, weight: float):
        self.q_ref = np.asarray(q_ref, float)
        self.weight = weight

    def compute_qp_objective(self, state) -> QuadraticCost:
        n = state.n
        c = (state.q - self.q_ref).ravel()
        return QuadraticCost(2.0 * self.weight * np.eye(n), 2.0 * self.weight * c)
