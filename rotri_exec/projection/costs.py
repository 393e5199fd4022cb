"""Quadratic objective terms of the projection, each ``compute_qp_objective(state) -> QuadraticCost``.

Variables are the step ``delta`` from the linearisation point ``state.q`` of the variable
steps only (``state.steps``, 12 columns each): every matrix is [n, n] with ``n = state.n``,
never [12 T, 12 T]; ``sparse=True`` gives it as a scipy CSR matrix (what the assembler uses:
each step couples only with its neighbours).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from rotri_exec.projection.linear import QuadraticCost
from rotri_exec.spatial import matrix_to_quat, pose_to_matrix, quat_log
from rotri_exec.types import NQ


def tcp_error(T_target: np.ndarray, T_current: np.ndarray) -> np.ndarray:
    """[6] world-frame error [dp, dw] moving ``T_current`` onto ``T_target`` (4x4 each)."""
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
        """[T, 2, 6] current errors (batched :func:`tcp_error`)."""
        dp = self.targets[..., :3, 3] - state.tcp[..., :3, 3]
        dR = self.targets[..., :3, :3] @ np.swapaxes(state.tcp[..., :3, :3], -1, -2)
        return np.concatenate([dp, quat_log(matrix_to_quat(dR))], axis=-1)

    def compute_qp_objective(self, state, sparse: bool = False) -> QuadraticCost:
        """``sparse``: H as a scipy CSR matrix (block diagonal: one 12 x 12 block per step)."""
        steps, n = state.steps, state.n
        e = self.residuals(state)[steps]  # [k, 2, 6]
        J = state.tcp_jacobian[steps]  # [k, 2, 6, 12]
        WJ = self.W[None, None, :, None] * J
        Hb = 2.0 * np.einsum("taki,takj->tij", J, WJ)  # [k, 12, 12]
        gb = -2.0 * np.einsum("taki,tak->ti", WJ, e)  # [k, 12]
        H = sp.block_diag(list(Hb), format="csr") if len(Hb) else sp.csr_matrix((n, n))
        return QuadraticCost(H if sparse else H.toarray(), gb.ravel())


@lru_cache(maxsize=8)
def _dtd(T: int) -> sp.csr_matrix:
    """[T, T] D^T D of the second-difference operator (pentadiagonal, sparse)."""
    D = sp.csr_matrix(second_difference(T)) if T <= 2 else sp.diags(
        [np.ones(T - 2), -2.0 * np.ones(T - 2), np.ones(T - 2)], [0, 1, 2], shape=(T - 2, T), format="csr")
    return (D.T @ D).tocsr()


def second_difference(T: int) -> np.ndarray:
    """[T - 2, T] second-difference operator over steps (apply per joint)."""
    D = np.zeros((max(T - 2, 0), T))
    for t in range(T - 2):
        D[t, t:t + 3] = (1.0, -2.0, 1.0)
    return D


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
        self._DtD = _dtd(len(self.q_ref))

    def compute_qp_objective(self, state, sparse: bool = False) -> QuadraticCost:
        """``sparse``: H as a scipy CSR matrix (banded: each step couples with two on each side)."""
        # the full Hessian is 2 w (D^T D kron I_12); its rows and columns of the variable steps
        steps = state.steps
        c = state.q - self.q_ref  # [T, 12]
        w2 = 2.0 * self.weight
        sub = self._DtD[steps][:, steps]
        H = sp.kron(w2 * sub, sp.identity(NQ), format="csr")
        g = w2 * np.asarray(self._DtD @ c)[steps].ravel()
        return QuadraticCost(H if sparse else H.toarray(), g)


class IKProximity:
    """``w |q + delta - q_ref|^2``: stay close to the IK solution (and keep H positive definite).

    Args:
        q_ref: [T, 12] the IK solution [rad]; weight: [1/rad^2].
    """

    def __init__(self, q_ref: np.ndarray, weight: float):
        self.q_ref = np.asarray(q_ref, float)
        self.weight = weight

    def compute_qp_objective(self, state, sparse: bool = False) -> QuadraticCost:
        c = (state.q - self.q_ref)[state.steps].ravel()
        H = 2.0 * self.weight * (sp.identity(state.n, format="csr") if sparse else np.eye(state.n))
        return QuadraticCost(H, 2.0 * self.weight * c)
