"""Kinematics: numpy FK against pinocchio, Jacobians against finite differences."""

import numpy as np

from robots import xarm6_description as xd
from rotri_exec.ik import tcp_poses
from rotri_exec.kinematics import ArmKinematics
from rotri_exec.spatial import matrix_to_quat, quat_to_matrix
from rotri_exec.state import RobotState


def _fk_from_table(q):
    """Independent FK: multiply the joint table's transforms one by one (pure math)."""
    def rpy(r, p, y):
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
                @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))
    T = np.eye(4)
    for j, qi in zip(xd.JOINTS, q):
        O = np.eye(4)
        O[:3, :3] = rpy(*j.rpy)
        O[:3, 3] = j.xyz
        Rz = np.eye(4)
        Rz[:2, :2] = [[np.cos(qi), -np.sin(qi)], [np.sin(qi), np.cos(qi)]]
        T = T @ O @ Rz
    tool = np.eye(4)
    tool[2, 3] = xd.TCP_OFFSET
    return T @ tool


def test_pinocchio_fk_agrees_with_joint_table(dual_model, rng):
    state = RobotState(dual_model)
    for _ in range(50):
        q = rng.uniform(dual_model.lower, dual_model.upper)
        state.update(q)
        for arm, sl in (("left", slice(0, 6)), ("right", slice(6, 12))):
            want = dual_model.base_placements[arm] @ _fk_from_table(q[sl])
            np.testing.assert_allclose(state.frame_placement(f"{arm}_tcp"), want, atol=1e-12)


def test_numpy_batched_fk_agrees_with_pinocchio(dual_model, rng):
    Q = rng.uniform(dual_model.lower, dual_model.upper, size=(100, 12))
    poses = tcp_poses(dual_model, Q)
    state = RobotState(dual_model)
    for q, p in zip(Q, poses):
        state.update(q)
        want = state.tcp_poses()
        np.testing.assert_allclose(p[:, :3], want[:, :3], atol=1e-12)
        np.testing.assert_allclose(quat_to_matrix(p[:, 3:]), quat_to_matrix(want[:, 3:]), atol=1e-12)


def _fd_jacobian(fk, q, eps=1e-7):
    """Central differences of the world-aligned TCP twist (linear, angular)."""
    J = np.zeros((6, len(q)))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = eps
        Tp, Tm = fk(q + dq), fk(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * eps)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * eps) @ fk(q)[:3, :3].T
        J[3:, i] = [dR[2, 1], dR[0, 2], dR[1, 0]]
    return J


def test_jacobians_match_finite_differences(dual_model, rng):
    state = RobotState(dual_model)
    kin = ArmKinematics()
    for _ in range(10):
        q = rng.uniform(-2.0, 2.0, size=12)
        state.update(q)
        Jpin = state.tcp_jacobians()
        for a, arm in enumerate(("left", "right")):
            def fk(qq, arm=arm):
                s = RobotState(dual_model, qq)
                return s.frame_placement(f"{arm}_tcp")
            Jfd = _fd_jacobian(fk, q)
            np.testing.assert_allclose(Jpin[a], Jfd, atol=1e-6)
        _, Jnp = kin.jacobian(q[None, :6])
        Jfd1 = _fd_jacobian(lambda qq: kin.fk(qq[None])[0], q[:6])
        np.testing.assert_allclose(Jnp[0], Jfd1, atol=1e-6)


def test_matrix_quaternion_round_trip(rng):
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-12)
