"""Single-pose arithmetic in plain Python floats (the world steps one pose at a time).

Same conventions as :mod:`rotri_exec.spatial` (``[x, y, z, qx, qy, qz, qw]``, Hamilton
product, canonical ``qw >= 0``), about 20x faster than the batched numpy functions on one
pose; the tests check both agree.
"""

from __future__ import annotations

import math

import numpy as np


def _qmul(ax, ay, az, aw, bx, by, bz, bw):
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _qrot(x, y, z, w, vx, vy, vz):
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def pmul(a, b) -> np.ndarray:
    """a * b for single poses [7]."""
    ax, ay, az, aqx, aqy, aqz, aqw = (float(v) for v in a)
    bx, by, bz, bqx, bqy, bqz, bqw = (float(v) for v in b)
    rx, ry, rz = _qrot(aqx, aqy, aqz, aqw, bx, by, bz)
    q = _qmul(aqx, aqy, aqz, aqw, bqx, bqy, bqz, bqw)
    s = -1.0 if q[3] < 0 else 1.0
    return np.array([ax + rx, ay + ry, az + rz, s * q[0], s * q[1], s * q[2], s * q[3]])


def pinv(a) -> np.ndarray:
    x, y, z, qx, qy, qz, qw = (float(v) for v in a)
    px, py, pz = _qrot(-qx, -qy, -qz, qw, x, y, z)
    s = -1.0 if qw < 0 else 1.0
    return np.array([-px, -py, -pz, -s * qx, -s * qy, -s * qz, s * qw])


def prel(a, b) -> np.ndarray:
    """a^-1 * b (b in the frame of a)."""
    return pmul(pinv(a), b)


def qrot(q, v) -> np.ndarray:
    return np.array(_qrot(float(q[0]), float(q[1]), float(q[2]), float(q[3]), float(v[0]), float(v[1]), float(v[2])))


def angle(qa, qb) -> float:
    """Rotation angle [rad] between unit quaternions."""
    d = abs(sum(float(x) * float(y) for x, y in zip(qa, qb)))
    return 2.0 * math.acos(min(1.0, d))


def tilt(q) -> float:
    """Angle [rad] between the rotated z axis and world z."""
    x, y = float(q[0]), float(q[1])
    zz = 1.0 - 2.0 * (x * x + y * y)
    return math.acos(max(-1.0, min(1.0, zz)))
