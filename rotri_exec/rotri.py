"""RoTri: the robot-object triadic relation of the RoTri-Diff paper.

For the left TCP pose L, the right TCP pose R and the object pose O (world frame, 7-D
each), the 21-D RoTri vector is ``[L^-1 R, L^-1 O, R^-1 O]``: the right TCP in the
left TCP frame, the object in the left TCP frame, the object in the right TCP frame.
Quaternions are canonicalised (qw >= 0). Everything is batched over leading axes.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.exceptions import InvalidInput, ShapeError
from rotri_exec.spatial import (
    normalize_quat,
    pose_inv,
    pose_mul,
    quat_conj,
    quat_mul,
    rotation_angle,
)

ROTRI_DIM = 21


def relative_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of frame b expressed in frame a: a^-1 * b. Shapes [..., 7]."""
    return pose_mul(pose_inv(a), b)


def rotri_vector(left: np.ndarray, right: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """The 21-D RoTri vector(s) of left TCP, right TCP and object poses [..., 7]."""
    left, right, obj = (np.asarray(x, float) for x in (left, right, obj))
    for name, x in (("left", left), ("right", right), ("obj", obj)):
        if x.shape[-1:] != (7,):
            raise ShapeError(name, "[..., 7]", x.shape)
    return np.concatenate(
        [relative_pose(left, right), relative_pose(left, obj), relative_pose(right, obj)], axis=-1)


def split_rotri(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = np.asarray(r, float)
    if r.shape[-1:] != (ROTRI_DIM,):
        raise ShapeError("rotri", "[..., 21]", r.shape)
    return r[..., 0:7], r[..., 7:14], r[..., 14:21]


def poses_from_rotri(left: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Recover (right TCP, object) world poses from the left TCP pose and a RoTri vector.

    Uses the first two relative poses; the third is redundant and
    :func:`rotri_inconsistency` measures how far it disagrees with them.
    """
    lr, lo, _ = split_rotri(r)
    return pose_mul(left, lr), pose_mul(left, lo)


def normalize_rotri(r: np.ndarray, field: str = "rotri") -> np.ndarray:
    """Normalise and canonicalise the three quaternions of RoTri vector(s)."""
    r = np.array(r, float, copy=True)
    if r.shape[-1:] != (ROTRI_DIM,):
        raise ShapeError(field, "[..., 21]", r.shape)
    if not np.all(np.isfinite(r)):
        raise InvalidInput(field, "contains NaN or infinite values")
    for k in range(3):
        r[..., 7 * k + 3:7 * k + 7] = normalize_quat(r[..., 7 * k + 3:7 * k + 7], f"{field}[{k}].quat")
    return r


def rotri_inconsistency(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far the redundant third pose disagrees with the first two.

    Returns (position error [m], rotation error [rad]) of ``(L^-1 R)^-1 (L^-1 O)``
    against ``R^-1 O``.
    """
    lr, lo, ro = split_rotri(r)
    implied = relative_pose(lr, lo)
    return np.linalg.norm(implied[..., :3] - ro[..., :3], axis=-1), rotation_angle(implied[..., 3:], ro[..., 3:])


def rotri_distance(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per relative pose disagreement of two RoTri vectors: ([..., 3] m, [..., 3] rad)."""
    pa, pb = split_rotri(a), split_rotri(b)
    dpos = np.stack([np.linalg.norm(x[..., :3] - y[..., :3], axis=-1) for x, y in zip(pa, pb)], -1)
    drot = np.stack([rotation_angle(x[..., 3:], y[..., 3:]) for x, y in zip(pa, pb)], -1)
    return dpos, drot


__all__ = ["ROTRI_DIM", "relative_pose", "rotri_vector", "split_rotri", "poses_from_rotri",
           "normalize_rotri", "rotri_inconsistency", "rotri_distance", "quat_mul", "quat_conj"]
