"""Batched world placements of every joint of the dual arm, in numpy.

Pinocchio's joint numbering: 0 = universe (world), 1..6 = left joint1..6, 7..12 = right
joint1..6. Geometry attached to joint ``j`` is placed at ``oMi[j] @ placement``. The same
FK as :mod:`rotri_exec.kinematics` (an implementation independent of Pinocchio, which
the tests compare with), batched over configurations.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.kinematics import ArmKinematics
from rotri_exec.model import DualArmModel

N_JOINTS = 13  # universe + 12
TCP_JOINT = {"left": 6, "right": 12}


class JointFK:
    """World placements of the 13 joints for a batch of configurations."""

    def __init__(self, model: DualArmModel):
        self.model = model
        self.kin = {arm: ArmKinematics(base=model.base_placements[arm]) for arm in ("left", "right")}
        tcp = model.model.frames[model.tcp_frame_ids[0]].placement.homogeneous
        self.tcp_in_joint6 = tcp.copy()  # [4, 4], the same for both arms
        self.bases = np.stack([model.base_placements[a][:3] for a in ("left", "right")])  # [2, 3, 4]
        self.origins = np.ascontiguousarray(self.kin["left"].origins[:, :3])  # [6, 3, 4]

    def joints(self, q: np.ndarray) -> np.ndarray:
        """q [B, 12] -> joint placements [B, 13, 3, 4] (rotation columns, then translation)."""
        q = np.asarray(q, float)
        B = q.shape[0]
        out = np.zeros((B, N_JOINTS, 3, 4))
        out[:, 0, :, :3] = np.eye(3)
        for a, arm in enumerate(("left", "right")):
            frames, _ = self.kin[arm].joint_frames_cols(q[:, 6 * a:6 * a + 6])
            for i, cols in enumerate(frames):
                for k in range(4):
                    out[:, 1 + 6 * a + i, :, k] = cols[k]
        return out

    def tcp(self, q: np.ndarray) -> np.ndarray:
        """q [B, 12] -> TCP placements [B, 2, 4, 4] (left, right)."""
        J = self.joints(q)
        return self.tcp_from_joints(J)

    def tcp_from_joints(self, J: np.ndarray) -> np.ndarray:
        B = J.shape[0]
        out = np.zeros((B, 2, 4, 4))
        out[..., 3, 3] = 1.0
        for a, j in enumerate((6, 12)):
            out[:, a, :3, :] = J[:, j] @ self.tcp_in_joint6
        return out


def homogeneous(J: np.ndarray) -> np.ndarray:
    """[..., 3, 4] -> [..., 4, 4]."""
    out = np.zeros(J.shape[:-2] + (4, 4))
    out[..., :3, :] = J
    out[..., 3, 3] = 1.0
    return out
