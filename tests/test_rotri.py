"""RoTri math: round trips, canonical quaternions, consistency of the redundant part."""

import numpy as np
import pytest

from rotri_exec.exceptions import QuaternionError, ShapeError
from rotri_exec.rotri import (
    normalize_rotri,
    poses_from_rotri,
    relative_pose,
    rotri_inconsistency,
    rotri_vector,
)
from rotri_exec.spatial import normalize_quat, pose_inv, pose_mul, quat_to_matrix


def random_poses(rng, n):
    q = rng.normal(size=(n, 4))
    return np.concatenate([rng.uniform(-1, 1, (n, 3)), normalize_quat(q)], axis=1)


def test_relative_pose_matches_matrices(rng):
    a, b = random_poses(rng, 20), random_poses(rng, 20)
    r = relative_pose(a, b)
    for i in range(20):
        Ta = np.eye(4); Ta[:3, :3] = quat_to_matrix(a[i, 3:]); Ta[:3, 3] = a[i, :3]
        Tb = np.eye(4); Tb[:3, :3] = quat_to_matrix(b[i, 3:]); Tb[:3, 3] = b[i, :3]
        Tr = np.linalg.inv(Ta) @ Tb
        np.testing.assert_allclose(r[i, :3], Tr[:3, 3], atol=1e-12)
        np.testing.assert_allclose(quat_to_matrix(r[i, 3:]), Tr[:3, :3], atol=1e-12)


def test_rotri_round_trip(rng):
    L, R, O = (random_poses(rng, 100) for _ in range(3))
    v = rotri_vector(L, R, O)
    assert v.shape == (100, 21)
    assert np.all(v[:, [6, 13, 20]] >= 0)  # canonical qw >= 0
    R2, O2 = poses_from_rotri(L, v)
    np.testing.assert_allclose(R2[:, :3], R[:, :3], atol=1e-9)
    np.testing.assert_allclose(O2[:, :3], O[:, :3], atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(R2[:, 3:]), quat_to_matrix(R[:, 3:]), atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(O2[:, 3:]), quat_to_matrix(O[:, 3:]), atol=1e-9)
    dp, dr = rotri_inconsistency(v)
    assert dp.max() < 1e-9 and dr.max() < 1e-6


def test_rotri_invariant_to_a_common_rigid_motion(rng):
    L, R, O = (random_poses(rng, 10) for _ in range(3))
    W = random_poses(rng, 1)[0]
    v1 = rotri_vector(L, R, O)
    v2 = rotri_vector(pose_mul(W, L), pose_mul(W, R), pose_mul(W, O))
    np.testing.assert_allclose(v1, v2, atol=1e-12)


def test_pose_inverse(rng):
    a = random_poses(rng, 10)
    ident = pose_mul(a, pose_inv(a))
    np.testing.assert_allclose(ident, np.tile([0, 0, 0, 0, 0, 0, 1.0], (10, 1)), atol=1e-12)


def test_normalize_and_canonicalize():
    q = normalize_quat(np.array([0.0, 0.0, 0.0, -2.0]))
    np.testing.assert_allclose(q, [0, 0, 0, 1])
    with pytest.raises(QuaternionError, match="zero quaternion"):
        normalize_quat(np.zeros(4))
    with pytest.raises(QuaternionError, match="norm"):
        normalize_quat(np.array([0, 0, 0, 1.5]), strict=True)
    r = normalize_rotri(np.tile([0, 0, 0, 0, 0, 0, -1.0], 3))
    assert np.all(r[[6, 13, 20]] == 1.0)
    with pytest.raises(ShapeError):
        normalize_rotri(np.zeros(20))
