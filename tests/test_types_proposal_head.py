"""``Proposal.head``: the first n dense steps with the keyposes among them, their pointflow rows
and the RoTri rows of those steps; ``with_grippers`` replaces the dense gripper commands."""

import numpy as np
import pytest

from rotri_exec.exceptions import InvalidInput, ShapeError
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn


def _proposal(T=10, index=(8, 2, 5)):
    rng = np.random.default_rng(0)
    pose = np.tile([0.4, 0.0, 0.4, 0, 0, 0, 1.0], (T, 1))
    pose[:, 0] += np.linspace(0, 0.1, T)
    g = np.linspace(1.0, 0.0, T)
    K = len(index)
    kp = Keyposes(ArmTrajectory(pose[list(index)], g[list(index)]), ArmTrajectory(pose[list(index)], 1 - g[list(index)]),
                  np.array(index))
    return Proposal(RobotStateIn.create(np.zeros(12)), ArmTrajectory(pose, g), ArmTrajectory(pose.copy(), 1 - g),
                    0.05, kp, rotri=rng.normal(size=(T, 21)), pointflow=np.arange(K)[:, None, None] * np.ones((K, 4, 3)))


def test_head_keeps_the_keyposes_before_n_with_their_own_pointflow_rows():
    p = _proposal()
    h = p.head(6)
    assert h.T == 6 and h.keyposes.index.tolist() == [2, 5]
    np.testing.assert_array_equal(h.left.pose, p.left.pose[:6])
    np.testing.assert_array_equal(h.right.gripper, p.right.gripper[:6])
    np.testing.assert_array_equal(h.rotri, p.rotri[:6])
    # keypose 2 is the proposal's second (row 1 of pointflow), keypose 5 its third (row 2): not rows 0, 1
    assert h.pointflow[:, 0, 0].tolist() == [1.0, 2.0]
    np.testing.assert_array_equal(h.keyposes.left.pose, p.left.pose[[2, 5]])
    assert p.head(2).keyposes is None and p.head(2).pointflow is None  # no keypose before step 2
    whole = p.head(p.T)
    assert whole.keyposes.index.tolist() == [8, 2, 5] and whole.pointflow[:, 0, 0].tolist() == [0.0, 1.0, 2.0]


@pytest.mark.parametrize("n", [0, 11, 2.5])
def test_head_refuses_a_length_outside_the_proposal(n):
    with pytest.raises(InvalidInput, match="n"):
        _proposal().head(n)


def test_with_grippers_replaces_the_commands_and_checks_their_shape():
    p = _proposal()
    g = np.zeros((p.T, 2))
    g[:, 1] = 1.0
    q = p.with_grippers(g)
    np.testing.assert_array_equal(q.grippers(), g)
    np.testing.assert_array_equal(q.left.pose, p.left.pose)
    with pytest.raises(ShapeError):
        p.with_grippers(np.zeros((p.T, 3)))
