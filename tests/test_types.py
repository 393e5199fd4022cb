"""Boundary types: shape, NaN, quaternion and range validation name the field."""

import numpy as np
import pytest

from rotri_exec.exceptions import (
    InvalidInput,
    NonFiniteError,
    ObjectNotFound,
    QuaternionError,
    ShapeError,
)
from rotri_exec.types import ArmTrajectory, JointTrajectory, Proposal, RobotStateIn, Scene

POSE = [0.4, 0.3, 0.2, 1.0, 0.0, 0.0, 0.0]


def test_arm_trajectory_validation():
    a = ArmTrajectory.create([POSE] * 3, [1.0] * 3, "dense.left")
    assert a.pose.shape == (3, 7)
    with pytest.raises(ShapeError, match=r"dense.left.pose: expected shape \[N, 7\]"):
        ArmTrajectory.create([[0.0] * 6] * 3, [1.0] * 3, "dense.left")
    bad = [POSE, POSE[:3] + [float("nan")] + POSE[4:]]
    with pytest.raises(NonFiniteError, match=r"dense.left.pose.*index \(1, 3\)"):
        ArmTrajectory.create(bad, [1.0] * 2, "dense.left")
    with pytest.raises(QuaternionError, match="dense.right.pose.quaternion"):
        ArmTrajectory.create([POSE[:3] + [0, 0, 0, 0]], [1.0], "dense.right")
    with pytest.raises(InvalidInput, match=r"dense.left.gripper\[1\]"):
        ArmTrajectory.create([POSE] * 2, [1.0, 1.5], "dense.left")
    with pytest.raises(InvalidInput, match="empty"):
        ArmTrajectory.create(np.zeros((0, 7)), [], "dense.left")


def test_near_unit_quaternion_is_normalised():
    a = ArmTrajectory.create([POSE[:3] + [0, 0, 0, 1.0004]], [1.0])
    assert np.linalg.norm(a.pose[0, 3:]) == pytest.approx(1.0)


def test_proposal_checks_lengths_and_objects():
    s = RobotStateIn.create(np.zeros(12), {"left": 1.0, "right": 0.5})
    left = ArmTrajectory.create([POSE] * 4, [1.0] * 4)
    right = ArmTrajectory.create([POSE] * 3, [1.0] * 3)
    with pytest.raises(InvalidInput, match="same length"):
        Proposal(s, left, right)
    scene = Scene.from_dict({"objects": [{"name": "tray", "shape": {"type": "box", "size": [0.3, 0.2, 0.03]},
                                          "pose": POSE}], "held": {"left": "tray"}})
    with pytest.raises(ObjectNotFound, match="unknown object 'cup'; valid: tray"):
        Proposal(s, left, left, scene=scene, object="cup")
    with pytest.raises(ObjectNotFound):
        Scene.from_dict({"objects": [], "held": {"left": "tray"}})
    with pytest.raises(ShapeError, match="state.q"):
        RobotStateIn.create(np.zeros(11))
    with pytest.raises(InvalidInput, match="scene.objects\\[0\\].shape.type"):
        Scene.from_dict({"objects": [{"name": "x", "shape": {"type": "torus"}, "pose": POSE}]})


def test_joint_trajectory():
    j = JointTrajectory.create(np.zeros((5, 12)))
    assert j.gripper.shape == (5, 2)
    with pytest.raises(ShapeError):
        JointTrajectory.create(np.zeros((5, 13)))


@pytest.mark.parametrize("shape, missing", [({"type": "cylinder", "size": [0.05, 0.1]}, "radius"),
                                            ({"type": "cylinder", "radius": 0.05}, "length"),
                                            ({"type": "sphere"}, "radius"), ({"type": "box"}, "size")])
def test_a_shape_without_its_dimensions_names_what_is_missing(shape, missing):
    from rotri_exec.types import Shape

    with pytest.raises(InvalidInput, match=rf"shape\.{missing}.*missing \[.{missing}.") as e:
        Shape.from_dict(shape)
    assert not isinstance(e.value, NonFiniteError)  # not "contains NaN": the field is absent
