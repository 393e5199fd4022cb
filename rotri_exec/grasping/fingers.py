"""Geometry of the simulated grasp: what lies between the fingers, and resting poses.

The xArm gripper's fingers close along the TCP's y axis, symmetric about the TCP, up to
86 mm apart. An object is between the fingers when the line through the TCP along y
crosses it and the crossing lies within the open fingers; the fingers then stop on it
when they close to less than the crossing's length (the object's width there).
"""

from __future__ import annotations

import numpy as np

from rotri_exec.types import Shape

_INF = np.inf


def line_interval(shape: Shape, T_obj: np.ndarray, p: np.ndarray, d: np.ndarray) -> tuple[float, float] | None:
    """Interval [t0, t1] of the line p + t d (|d| = 1, world) inside the shape, or None.

    Args:
        shape: box (size), cylinder (radius, length along its z) or sphere.
        T_obj: 4x4 world placement of the object.
        p, d: [3] point and unit direction in the world.
    """
    R, c = T_obj[:3, :3], T_obj[:3, 3]
    pl, dl = R.T @ (p - c), R.T @ d
    if shape.type == "sphere":
        return _sphere(pl, dl, shape.size[0])
    if shape.type == "box":
        return _slabs(pl, dl, 0.5 * np.asarray(shape.size), (0, 1, 2))
    r, length = shape.size
    axial = _slabs(pl, dl, np.array([_INF, _INF, 0.5 * length]), (2,))
    radial = _disc(pl[:2], dl[:2], r)
    if axial is None or radial is None:
        return None
    t0, t1 = max(axial[0], radial[0]), min(axial[1], radial[1])
    return (t0, t1) if t0 <= t1 else None


def _slabs(p, d, half, axes) -> tuple[float, float] | None:
    t0, t1 = -_INF, _INF
    for i in axes:
        if abs(d[i]) < 1e-12:
            if abs(p[i]) > half[i]:
                return None
            continue
        a, b = (-half[i] - p[i]) / d[i], (half[i] - p[i]) / d[i]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1:
            return None
    return t0, t1


def _sphere(p, d, r) -> tuple[float, float] | None:
    b = p @ d
    disc = b * b - (p @ p - r * r)
    if disc < 0:
        return None
    s = np.sqrt(disc)
    return -b - s, -b + s


def _disc(p2, d2, r) -> tuple[float, float] | None:
    a = d2 @ d2
    if a < 1e-24:  # the line runs along the cylinder's axis
        return (-_INF, _INF) if p2 @ p2 <= r * r else None
    b = p2 @ d2
    disc = b * b - a * (p2 @ p2 - r * r)
    if disc < 0:
        return None
    s = np.sqrt(disc)
    return (-b - s) / a, (-b + s) / a


def between_fingers(shape: Shape, T_obj: np.ndarray, T_tcp: np.ndarray, opening: float,
                    slack: float) -> float | None:
    """Width [m] of the object between the fingers of a gripper open by ``opening`` [m],
    or None when the object is not between them.

    Between the fingers: the line through the TCP along its y axis crosses the object
    and the whole crossing lies within +-(opening / 2 + slack) of the TCP.
    """
    iv = line_interval(shape, T_obj, T_tcp[:3, 3], T_tcp[:3, 1])
    if iv is None:
        return None
    t0, t1 = iv
    half = 0.5 * opening + slack
    if t0 < -half or t1 > half:
        return None
    return float(t1 - t0)


def half_height(shape: Shape, R: np.ndarray) -> float:
    """Half extent [m] of the shape along the world z axis, in orientation R."""
    if shape.type == "sphere":
        return shape.size[0]
    if shape.type == "box":
        return float(0.5 * np.abs(R[2, :]) @ np.asarray(shape.size))
    r, length = shape.size
    az = abs(R[2, 2])
    return float(r * np.sqrt(max(0.0, 1.0 - az * az)) + 0.5 * length * az)
