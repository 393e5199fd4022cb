"""Anchoring a proposal at the measured state.

A policy's dense chunk holds the *next* actions (a diffusion policy predicts steps t+1 ..
t+h from the observation at t), so its first sample is a step away from where the robot is:
5-16 mm per arm in the closed loop of RoTri-Diff at 20 Hz. Planned as it comes, the
trajectory would start at the IK of that first target: the move from the measured state to
it would be neither checked (a grasp approach grazing the object), nor timed, and the xArm
backends refuse a plan that starts more than 0.01 rad from the measured joints. A gripper
that is open now and closed at the first sample would also close outside the checked path,
so the checks would not see the grasp the world makes.

:func:`anchor_at_state` prepends the measured state (the current TCP poses and gripper
openness) as sample 0 whenever the first sample differs from it; everything downstream
(IK, checks, projection, fallback planning, timing) then covers the whole motion, and the
plan starts exactly at the measured joints. Keypose indices shift by one; a predicted RoTri
segment gets its first sample repeated at the new step 0 (the prediction check is advisory).

A first sample far from the state (a policy that restarts a motion it believes unfinished,
after a missed grasp) would be one giant step: at the proposal's nominal rate it breaks the
velocity limit and the projection, whose first sample is pinned to the state, cannot make it
feasible. ``bridge_step`` / ``bridge_rot`` insert interpolated samples (positions linear,
rotations along the geodesic, grippers as measured) so that no TCP moves farther than that
per step on the way to the first target: the move is then checked at the same density,
projected if needed and timed like the rest.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rotri_exec.spatial import interpolate_pose, rotation_angle
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn

POS_TOL = 1e-4  # [m] a first sample this close to the current TCP (and ROT_TOL) is the state itself
ROT_TOL = 1e-3  # [rad]


@dataclasses.dataclass(frozen=True)
class StartGap:
    """How far a proposal's first sample is from the measured state.

    Attributes:
        pos: [2] TCP position distance per arm [m].
        rot: [2] TCP rotation angle per arm [rad].
        gripper_changes: [2] the gripper's open / closed state differs (per arm).
    """

    pos: np.ndarray
    rot: np.ndarray
    gripper_changes: np.ndarray

    @property
    def at_state(self) -> bool:
        return bool(np.all(self.pos <= POS_TOL) and np.all(self.rot <= ROT_TOL) and not self.gripper_changes.any())

    def to_dict(self) -> dict:
        return {"pos_mm": (1e3 * self.pos).round(3).tolist(), "rot_deg": np.degrees(self.rot).round(3).tolist(),
                "gripper_changes": self.gripper_changes.tolist()}


def start_gap(proposal: Proposal, state: RobotStateIn, tcp_now: np.ndarray, grasp_threshold: float) -> StartGap:
    """The gap between ``proposal``'s first dense sample and the state (TCPs ``tcp_now`` [2, 7])."""
    first = np.stack([proposal.left.pose[0], proposal.right.pose[0]])
    pos = np.linalg.norm(first[:, :3] - tcp_now[:, :3], axis=1)
    rot = np.asarray(rotation_angle(first[:, 3:], tcp_now[:, 3:]), float).reshape(2)
    g_first = proposal.grippers()[0]
    changes = (np.asarray(state.gripper) < grasp_threshold) != (g_first < grasp_threshold)
    return StartGap(pos, rot, changes)


def bridge_poses(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """[n, 7] poses strictly between poses a and b [7] at equal spacing (linear positions,
    geodesic rotations)."""
    return interpolate_pose(a, b, np.arange(1, n + 1) / (n + 1))


def bridge_count(gap: StartGap, bridge_step: float | None, bridge_rot: float | None) -> int:
    """Samples to insert between the state and the first target so that no TCP moves farther
    than ``bridge_step`` [m] or turns more than ``bridge_rot`` [rad] per step (None: no limit)."""
    n = 1
    if bridge_step:
        n = max(n, int(np.ceil(float(gap.pos.max()) / bridge_step - 1e-9)))
    if bridge_rot:
        n = max(n, int(np.ceil(float(gap.rot.max()) / bridge_rot - 1e-9)))
    return n - 1


def anchor_at_state(proposal: Proposal, state: RobotStateIn, tcp_now: np.ndarray,
                    grasp_threshold: float = 0.5, bridge_step: float | None = None,
                    bridge_rot: float | None = None) -> tuple[Proposal, StartGap]:
    """``(proposal with the measured state as sample 0, gap)``; the proposal is returned as it
    is (with ``state``) when its first sample already is the state (:attr:`StartGap.at_state`).

    Args:
        proposal: the policy's proposal.
        state: the measured joints and gripper openness.
        tcp_now: [2, 7] TCP poses of ``state.q`` (left, right).
        grasp_threshold: openness below which a gripper is closed (the checker's).
        bridge_step, bridge_rot: the farthest [m] / largest turn [rad] of a TCP from the state
            to the first target in one step; a larger gap gets interpolated samples between
            them (module docstring). None: no bridge.
    """
    gap = start_gap(proposal, state, tcp_now, grasp_threshold)
    if gap.at_state:
        return (proposal if proposal.state is state else dataclasses.replace(proposal, state=state)), gap
    g0 = np.asarray(state.gripper, float)
    n = bridge_count(gap, bridge_step, bridge_rot)

    def prepend(traj: ArmTrajectory, a: int) -> ArmTrajectory:
        head = np.vstack([tcp_now[a][None], bridge_poses(np.asarray(tcp_now[a], float), traj.pose[0], n)])
        return ArmTrajectory.create(np.vstack([head, traj.pose]), np.concatenate([np.full(1 + n, g0[a]), traj.gripper]),
                                    f"dense.{('left', 'right')[a]}")

    kp = proposal.keyposes
    if kp is not None:
        kp = Keyposes(kp.left, kp.right, np.asarray(kp.index) + 1 + n)
    rotri = None if proposal.rotri is None else np.vstack([np.repeat(proposal.rotri[:1], 1 + n, 0), proposal.rotri])
    return dataclasses.replace(proposal, state=state, left=prepend(proposal.left, 0),
                               right=prepend(proposal.right, 1), keyposes=kp, rotri=rotri), gap
