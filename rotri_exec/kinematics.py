"""Batched forward kinematics and Jacobians of one xArm6 in numpy.

An independent implementation from the joint table (robots/xarm6_description.py),
vectorised over a batch of configurations: the trajectory IK solves all waypoints of
both arms at once with it, and the tests compare it with Pinocchio.
"""

from __future__ import annotations

import numpy as np

from robots import xarm6_description as xd
from robots.geometry import rot_rpy as _rot_rpy


def _origin(j: xd.JointSpec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rot_rpy(j.rpy)
    T[:3, 3] = j.xyz
    return T


class ArmKinematics:
    """FK and world-aligned TCP Jacobian of one xArm6, batched over configurations.

    Args:
        base: 4x4 placement of ``link_base`` in the world (default identity).
        tcp_offset: distance of the TCP from the flange along its z axis [m].
    """

    def __init__(self, base: np.ndarray | None = None, tcp_offset: float = xd.TCP_OFFSET):
        self.base = np.eye(4) if base is None else np.asarray(base, float)
        self.origins = np.stack([_origin(j) for j in xd.JOINTS])  # [6, 4, 4]
        self.tool = np.eye(4)
        self.tool[2, 3] = tcp_offset
        self.lower = np.array([j.lower for j in xd.JOINTS])
        self.upper = np.array([j.upper for j in xd.JOINTS])
        self._plans = self._plan()

    def _plan(self):
        """Per joint: how the rotated frame's columns and origin combine (zeros skipped)."""
        plans = []
        for M in self.origins:
            cols = [[(j, M[j, k]) for j in range(3) if abs(M[j, k]) > 1e-15] for k in range(3)]
            off = [(j, M[j, 3]) for j in range(3) if abs(M[j, 3]) > 1e-15]
            plans.append((cols, off))
        return plans

    @staticmethod
    def _comb(cols, terms):
        out = None
        for j, a in terms:
            t = cols[j] if a == 1.0 else (-cols[j] if a == -1.0 else cols[j] * a)
            out = t if out is None else out + t
        return out

    def joint_frames_cols(self, q: np.ndarray):
        """Like :meth:`joint_frames`, as columns: lists of [B, 3] arrays per joint.

        Returns (x, y, z, p) for each joint frame and (x, y, z, p) of the TCP.
        """
        q = np.asarray(q, float)
        B = q.shape[0]
        c, s = np.cos(q), np.sin(q)
        x = np.broadcast_to(self.base[:3, 0], (B, 3))
        y = np.broadcast_to(self.base[:3, 1], (B, 3))
        z = np.broadcast_to(self.base[:3, 2], (B, 3))
        p = np.broadcast_to(self.base[:3, 3], (B, 3))
        out = []
        for i, (cols, off) in enumerate(self._plans):
            old = (x, y, z)
            if off:
                p = p + self._comb(old, off)
            mx, my, z = (self._comb(old, cols[k]) for k in range(3))
            ci, si = c[:, i, None], s[:, i, None]
            x = mx * ci + my * si
            y = my * ci - mx * si
            out.append((x, y, z, p))
        ptcp = p + z * self.tool[2, 3]
        return out, (x, y, z, ptcp)

    def joint_frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint frames after rotation and the TCP frame.

        Args:
            q: [B, 6] joint angles [rad].
        Returns:
            frames [B, 6, 4, 4] (frame of joint i, i.e. child link i+1) and tcp [B, 4, 4].
        """
        q = np.asarray(q, float)
        B = q.shape[0]
        out, tcp_cols = self.joint_frames_cols(q)
        frames = np.zeros((B, 6, 4, 4))
        for i, cols in enumerate(out):
            for k in range(4):
                frames[:, i, :3, k] = cols[k]
        frames[:, :, 3, 3] = 1.0
        tcp = np.zeros((B, 4, 4))
        for k in range(4):
            tcp[:, :3, k] = tcp_cols[k]
        tcp[:, 3, 3] = 1.0
        return frames, tcp

    def fk(self, q: np.ndarray) -> np.ndarray:
        """[B, 6] -> [B, 4, 4] TCP placements in the world."""
        return self.joint_frames(q)[1]

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP placement [B, 4, 4] and world-aligned Jacobian [B, 6, 6] (rows v, w)."""
        R, p, J = self.jacobian_fast(q)
        tcp = np.zeros((len(p), 4, 4))
        tcp[:, :3, :3] = R
        tcp[:, :3, 3] = p
        tcp[:, 3, 3] = 1.0
        return tcp, J

    def jacobian_fast(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """TCP rotation [B, 3, 3], position [B, 3] and Jacobian [B, 6, 6] (rows v, w)."""
        out, (x, y, z, p) = self.joint_frames_cols(q)
        zs = np.stack([f[2] for f in out], axis=2)  # [B, 3, 6] joint axes as columns
        ps = np.stack([f[3] for f in out], axis=2)  # [B, 3, 6]
        J = np.empty((len(p), 6, 6))
        J[:, 3:, :] = zs
        d = p[:, :, None] - ps
        J[:, 0, :] = zs[:, 1] * d[:, 2] - zs[:, 2] * d[:, 1]
        J[:, 1, :] = zs[:, 2] * d[:, 0] - zs[:, 0] * d[:, 2]
        J[:, 2, :] = zs[:, 0] * d[:, 1] - zs[:, 1] * d[:, 0]
        return np.stack([x, y, z], axis=2), p, J
