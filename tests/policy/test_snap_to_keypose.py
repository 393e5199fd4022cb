"""``snap_to_keypose``: a motion cut at a keypose ends at the keypose head's TCP poses, the last
dense targets blended onto them; nothing changes for a chunk that does not end at a keypose."""

import numpy as np

from policy.evaluation.loop import EvalConfig, snap_to_keypose
from rotri_exec.spatial import rotation_angle
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn

T = 10
TARGET = np.array([0.55, 0.02, 0.38, 0.0, 0.0, np.sin(0.2), np.cos(0.2)])  # 0.4 rad about z


def _proposal(index=T - 1):
    pose = np.tile([0.4, 0.0, 0.4, 0, 0, 0, 1.0], (T, 1))
    pose[:, 0] += np.linspace(0, 0.1, T)
    kp = Keyposes(ArmTrajectory(TARGET[None], np.array([0.0])), ArmTrajectory(TARGET[None], np.array([1.0])),
                  np.array([index]))
    return Proposal(RobotStateIn.create(np.zeros(12)), ArmTrajectory(pose, np.ones(T)),
                    ArmTrajectory(pose.copy(), np.zeros(T)), 0.05, kp)


def test_the_motion_ends_on_the_keypose_blended_over_the_last_steps():
    p = _proposal()
    q = snap_to_keypose(p)
    for a, b in ((p.left, q.left), (p.right, q.right)):
        np.testing.assert_allclose(b.pose[-1], TARGET, atol=1e-12)
        np.testing.assert_array_equal(b.pose[: T - 4], a.pose[: T - 4])  # before the blend: as proposed
        np.testing.assert_array_equal(b.gripper, a.gripper)
        # positions step onto the target at equal weights; the rotation turns monotonically onto it
        gap = np.linalg.norm(b.pose[T - 5:, :3] - TARGET[:3], axis=1)
        assert np.all(np.diff(gap) < 0)
        ang = [float(rotation_angle(x[3:], TARGET[3:])) for x in b.pose[T - 5:]]
        assert np.all(np.diff(ang) < 0) and ang[-1] < 1e-9
        np.testing.assert_allclose(np.linalg.norm(b.pose[:, 3:], axis=1), 1.0, atol=1e-12)


def test_a_chunk_that_does_not_end_at_a_keypose_is_left_alone():
    p = _proposal(index=5)
    assert snap_to_keypose(p) is p
    assert not EvalConfig().snap_to_keypose  # opt-in
