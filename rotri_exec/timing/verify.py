"""Re-check a sampled trajectory against the limits it was timed for.

Both the analytic derivatives of the samples and the finite differences of the sampled
positions (what a position-streaming controller actually receives) are checked. The
collision and RoTri re-check of the same samples is the checker's, wired by the
pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.kinematics import ArmKinematics
from rotri_exec.types import ARMS, TimedTrajectory

AT_REST = 1e-9  # [rad/s] a sample moving slower than this is at rest


@dataclass(frozen=True)
class LimitCheck:
    """Sampled value / limit; ``worst_*`` are sample indices."""

    vel_ratio: float
    acc_ratio: float
    tcp_ratio: float
    worst_vel: int
    worst_acc: int
    outside_joint_limits: int  # samples outside the joint limits
    gripper_in_motion: int  # gripper changes next to a moving sample


class TcpSpeed:
    """Linear TCP speed of both arms from joint positions and velocities (batched FK)."""

    def __init__(self, model):
        self.kin = [ArmKinematics(base=model.base_placements[arm]) for arm in ARMS]
        self.slices = [model.arm_slice(arm) for arm in ARMS]

    def speed(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """[M, 2] TCP speeds [m/s] (left, right) for q, qd [M, 12]."""
        out = np.empty((len(q), 2))
        for a, (kin, sl) in enumerate(zip(self.kin, self.slices)):
            _, _, J = kin.jacobian_fast(q[:, sl])
            out[:, a] = np.linalg.norm(np.einsum("bij,bj->bi", J[:, :3], qd[:, sl]), axis=1)
        return out


def check_limits(timed: TimedTrajectory, vel: np.ndarray, acc: np.ndarray, model,
                 tcp_speed: float | None = None, tcp: TcpSpeed | None = None) -> LimitCheck:
    """Worst ratios of the sampled velocities, accelerations and TCP speeds to the limits.

    Args:
        timed: the sampled trajectory.
        vel, acc: [12] joint limits [rad/s], [rad/s^2].
        model: DualArmModel (joint limits, TCP kinematics).
        tcp_speed: optional TCP speed limit [m/s].
    """
    dt = 1.0 / timed.rate_hz
    rv = np.abs(timed.qd) / vel
    ra = np.abs(timed.qdd) / acc
    vel_ratio, acc_ratio = rv.max(axis=1), ra.max(axis=1)
    if len(timed.q) >= 2:
        fd_v = (np.abs(np.diff(timed.q, axis=0)) / dt / vel).max(axis=1)
        vel_ratio = np.maximum(vel_ratio, np.r_[fd_v, 0.0])
    if len(timed.q) >= 3:
        fd_a = (np.abs(timed.q[2:] - 2 * timed.q[1:-1] + timed.q[:-2]) / dt ** 2 / acc).max(axis=1)
        acc_ratio = np.maximum(acc_ratio, np.r_[0.0, fd_a, 0.0])
    tcp_ratio = 0.0
    if tcp_speed is not None:
        tcp = tcp or TcpSpeed(model)
        tcp_ratio = float(tcp.speed(timed.q, timed.qd).max() / tcp_speed)
    outside = int(np.sum(~model.within_limits(timed.q, 1e-9)))
    change = np.nonzero(np.abs(np.diff(timed.gripper, axis=0)).max(axis=1) > 0)[0]
    moving = np.abs(timed.qd).max(axis=1) > AT_REST
    bad = int(np.sum(moving[change] | moving[change + 1]
                     | (np.abs(timed.q[change + 1] - timed.q[change]).max(axis=1) > 0))) if len(change) else 0
    return LimitCheck(float(vel_ratio.max()), float(acc_ratio.max()), tcp_ratio,
                      int(vel_ratio.argmax()), int(acc_ratio.argmax()), outside, bad)
