"""6D rotation representation and quaternion conversions against rotri_exec.spatial."""

import numpy as np
import torch

from policy.geometry import (
    matrix_to_6d,
    matrix_to_quat,
    pose7_to_pose9,
    pose9_to_pose7,
    quat_to_matrix,
    sixd_to_matrix,
)
from rotri_exec.spatial import quat_to_matrix as np_quat_to_matrix


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quat_to_matrix_matches_spatial(rng):
    q = _random_quats(rng, 100)
    assert np.allclose(quat_to_matrix(torch.as_tensor(q)).numpy(), np_quat_to_matrix(q), atol=1e-12)


def test_6d_round_trip_and_sign_invariance(rng):
    q = _random_quats(rng, 200)
    q[:10, 3] = 0.0  # 180 degree rotations (qw = 0): the hard branch of the conversion
    q[:10] /= np.linalg.norm(q[:10], axis=1, keepdims=True)
    qt = torch.as_tensor(q)
    d6 = matrix_to_6d(quat_to_matrix(qt))
    assert torch.allclose(d6, matrix_to_6d(quat_to_matrix(-qt)))  # q and -q: one rotation, one 6D
    back = matrix_to_quat(sixd_to_matrix(d6))
    assert torch.all(back[:, 3] >= 0)
    assert torch.allclose(torch.abs((back * qt).sum(-1)), torch.ones(200, dtype=qt.dtype), atol=1e-9)


def test_gram_schmidt_projects_noisy_6d_onto_rotations(rng):
    d6 = torch.as_tensor(rng.normal(size=(50, 6)))
    R = sixd_to_matrix(d6)
    eye = torch.eye(3, dtype=R.dtype).expand(50, 3, 3)
    assert torch.allclose(R.transpose(-1, -2) @ R, eye, atol=1e-9)
    assert torch.allclose(torch.linalg.det(R), torch.ones(50, dtype=R.dtype), atol=1e-9)


def test_pose_round_trip(rng):
    p = np.concatenate([rng.normal(size=(20, 3)), _random_quats(rng, 20)], 1)
    p[:, 3:] *= np.sign(p[:, 6:7])
    back = pose9_to_pose7(pose7_to_pose9(torch.as_tensor(p)))
    assert torch.allclose(back, torch.as_tensor(p), atol=1e-9)
