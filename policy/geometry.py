"""Rotation and pose conversions in torch (batched over leading axes).

Actions carry rotations as the continuous 6D representation: the first two columns of
the rotation matrix, ``[r00, r10, r20, r01, r11, r21]``; back to a matrix by
Gram-Schmidt. Quaternions are xyzw, as on the wire.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """[..., 4] xyzw (any norm > 0) -> [..., 3, 3]."""
    q = F.normalize(q, dim=-1)
    x, y, z, w = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], -1).reshape(q.shape[:-1] + (3, 3))


def matrix_to_6d(R: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] -> [..., 6] (first column, then second column)."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], -1)


def sixd_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """[..., 6] -> [..., 3, 3] by Gram-Schmidt (Zhou et al. 2019)."""
    a, b = d6[..., :3], d6[..., 3:]
    c0 = F.normalize(a, dim=-1)
    c1 = F.normalize(b - (c0 * b).sum(-1, keepdim=True) * c0, dim=-1)
    c2 = torch.cross(c0, c1, dim=-1)
    return torch.stack([c0, c1, c2], -1)


def matrix_to_quat(R: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] -> [..., 4] xyzw with qw >= 0 (robust branch selection)."""
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = torch.stack([
        torch.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1], 1 + tr], -1),
        torch.stack([1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], m[..., 0, 1] + m[..., 1, 0],
                     m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] - m[..., 1, 2]], -1),
        torch.stack([m[..., 0, 1] + m[..., 1, 0], 1 + m[..., 1, 1] - m[..., 0, 0] - m[..., 2, 2],
                     m[..., 1, 2] + m[..., 2, 1], m[..., 0, 2] - m[..., 2, 0]], -1),
        torch.stack([m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                     1 + m[..., 2, 2] - m[..., 0, 0] - m[..., 1, 1], m[..., 1, 0] - m[..., 0, 1]], -1),
    ], -2)  # [..., 4 candidates, 4]
    diag = torch.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    best = diag.argmax(-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = F.normalize(q, dim=-1)
    return torch.where(q[..., 3:4] < 0, -q, q)


def pose7_to_pose9(p: torch.Tensor) -> torch.Tensor:
    """[..., 7] xyz + quaternion -> [..., 9] xyz + 6D."""
    return torch.cat([p[..., :3], matrix_to_6d(quat_to_matrix(p[..., 3:]))], -1)


def pose9_to_pose7(p: torch.Tensor) -> torch.Tensor:
    """[..., 9] xyz + 6D -> [..., 7] xyz + unit quaternion (qw >= 0)."""
    return torch.cat([p[..., :3], matrix_to_quat(sixd_to_matrix(p[..., 3:]))], -1)
