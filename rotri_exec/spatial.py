"""Poses and quaternions in numpy, batched over leading dimensions.

Conventions: a pose is ``[x, y, z, qx, qy, qz, qw]`` (quaternion xyzw, scalar last, as
in RLBench and the RoTri-Diff paper); quaternions are canonicalised to ``qw >= 0``.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.exceptions import QuaternionError

# Quaternions whose norm is within this of 1 are normalised silently; others are
# rejected by ``normalize_quat(..., strict=True)``.
UNIT_TOLERANCE = 1e-3


def canonicalize_quat(q: np.ndarray) -> np.ndarray:
    """Flip the sign so that qw >= 0 (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=float)
    sign = np.where(q[..., 3:4] < 0.0, -1.0, 1.0)
    return q * sign


def normalize_quat(q: np.ndarray, field: str = "quaternion", strict: bool = False) -> np.ndarray:
    """Normalise to unit norm and canonicalise.

    Args:
        q: [..., 4] quaternions (xyzw).
        field: name used in the error message.
        strict: if True, reject quaternions whose norm differs from 1 by more than
            ``UNIT_TOLERANCE`` (a policy output that is far from unit is a bug, not noise).

    Raises:
        QuaternionError: a zero quaternion, or a non-unit one when ``strict``.
    """
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        idx = tuple(int(i) for i in np.argwhere(n[..., 0] < 1e-9)[0])
        raise QuaternionError(field, f"zero quaternion at index {idx}")
    if strict and np.any(np.abs(n - 1.0) > UNIT_TOLERANCE):
        idx = tuple(int(i) for i in np.argwhere(np.abs(n[..., 0] - 1.0) > UNIT_TOLERANCE)[0])
        raise QuaternionError(
            field, f"quaternion norm {float(n[idx]):.6g} at index {idx} is not within "
            f"{UNIT_TOLERANCE} of 1")
    return canonicalize_quat(q / n)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (xyzw)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v [..., 3] by unit quaternions q [..., 4]."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    x, y, z, w = np.moveaxis(q, -1, 0)
    R = np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], axis=-1)
    return R.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] -> canonical unit quaternions [..., 4] (xyzw)."""
    R = np.asarray(R, float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Shepperd's method, all four branches computed and the best-conditioned chosen.
    cand = np.stack([
        np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1], 1 + tr], -1),
        np.stack([1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 2, 1] - R[..., 1, 2]], -1),
        np.stack([R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1], R[..., 0, 2] - R[..., 2, 0]], -1),
        np.stack([R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22, R[..., 1, 0] - R[..., 0, 1]], -1),
    ], axis=-2)  # [..., 4, 4]
    diag = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, k[..., None, None], axis=-2)[..., 0, :]
    return canonicalize_quat(q / np.linalg.norm(q, axis=-1, keepdims=True))


def pose_to_matrix(pose: np.ndarray) -> np.ndarray:
    """[..., 7] poses -> [..., 4, 4] homogeneous matrices."""
    pose = np.asarray(pose, float)
    T = np.zeros(pose.shape[:-1] + (4, 4))
    T[..., :3, :3] = quat_to_matrix(pose[..., 3:])
    T[..., :3, 3] = pose[..., :3]
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, float)
    return np.concatenate([T[..., :3, 3], matrix_to_quat(T[..., :3, :3])], axis=-1)


def pose_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Compose poses: a * b (b expressed in a)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    p = a[..., :3] + quat_rotate(a[..., 3:], b[..., :3])
    q = canonicalize_quat(quat_mul(a[..., 3:], b[..., 3:]))
    return np.concatenate([p, q], axis=-1)


def pose_inv(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    qi = quat_conj(a[..., 3:])
    return np.concatenate([-quat_rotate(qi, a[..., :3]), canonicalize_quat(qi)], axis=-1)


def rotation_angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between unit quaternions qa and qb."""
    d = np.abs(np.sum(np.asarray(qa, float) * np.asarray(qb, float), axis=-1))
    return 2.0 * np.arccos(np.clip(d, -1.0, 1.0))


def quat_log(q: np.ndarray) -> np.ndarray:
    """Unit quaternion -> rotation vector [..., 3] (angle * axis), angle in [0, pi]."""
    q = canonicalize_quat(q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0)
    return v * scale


def quat_exp(w: np.ndarray) -> np.ndarray:
    """Rotation vector [..., 3] -> unit quaternion [..., 4]."""
    w = np.asarray(w, float)
    th = np.linalg.norm(w, axis=-1, keepdims=True)
    half = 0.5 * th
    k = np.where(th > 1e-12, np.sin(half) / np.maximum(th, 1e-300), 0.5)
    return canonicalize_quat(np.concatenate([w * k, np.cos(half)], axis=-1))


def interpolate_pose(a: np.ndarray, b: np.ndarray, s) -> np.ndarray:
    """Poses [..., 7] the fraction ``s`` [...] of the way from ``a`` to ``b`` (broadcast): linear
    positions, rotations along the geodesic (``a``'s rotation times the exp of ``s`` times the log
    of the relative rotation)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = np.asarray(s, float)[..., None]
    w = quat_log(quat_mul(quat_conj(a[..., 3:]), b[..., 3:]))
    rot = quat_mul(a[..., 3:], quat_exp(s * w))
    pos = a[..., :3] + s * (b[..., :3] - a[..., :3])
    lead = np.broadcast_shapes(pos.shape[:-1], rot.shape[:-1])
    return np.concatenate([np.broadcast_to(pos, lead + (3,)), np.broadcast_to(rot, lead + (4,))], axis=-1)


def pose_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame 6-D error [dp, dw] that moves ``current`` onto ``target``."""
    dp = target[..., :3] - current[..., :3]
    dq = quat_mul(target[..., 3:], quat_conj(current[..., 3:]))
    return np.concatenate([dp, quat_log(dq)], axis=-1)
