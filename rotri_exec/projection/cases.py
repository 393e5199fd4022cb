"""Hand-built projection and planning cases with known answers (tests and benchmarks).

Every case is built from TCP targets through the trajectory IK, so that it is a real
configuration of the dual xArm6 in the default scene (bases at y = +-0.3 m, facing +x).

* :func:`graze_case`: both grippers point down and approach each other symmetrically
  about the plane y = 0 until their bodies are ``penetration`` into each other at the
  middle step. The boxes are parallel and the contact normal is y, so the least total
  TCP motion that restores a separation ``margin`` is ``penetration + margin``, shared
  equally by symmetry: each TCP must move ``(penetration + margin) / 2`` along y.
* :func:`hold_case`: both TCPs hold a bar between them and move along x; the right
  target drifts ``drift`` along x relative to the left over the hold.
* :func:`go_around_case`: the right gripper stands still in the path of the left one,
  which must move from one side of it to the other (a local minimum for the QP).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.types import (
    ArmTrajectory,
    JointTrajectory,
    Proposal,
    RobotStateIn,
    Scene,
    SceneObject,
    Shape,
)

DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # TCP z pointing down, x along world x
GRIPPER_HALF_WIDTH = 0.065  # [m] half of the gripper body along the TCP y axis (0.13 m)


@dataclass(frozen=True)
class Case:
    traj: JointTrajectory
    proposal: Proposal
    scene: Scene | None = None
    info: dict | None = None


def _ik(model: DualArmModel, targets: np.ndarray, q_start=None) -> np.ndarray:
    res = TrajectoryIK(model).solve(targets, model.home if q_start is None else q_start)
    if not res.ok:
        raise RuntimeError(f"case IK failed: {res.summary()}")
    return res.q


def _proposal(targets: np.ndarray, q0: np.ndarray, dt: float, gripper=None, scene=None) -> Proposal:
    T = len(targets)
    g = np.ones((T, 2)) if gripper is None else gripper
    return Proposal(RobotStateIn.create(q0, g[0]), ArmTrajectory.create(targets[:, 0], g[:, 0], "left"),
                    ArmTrajectory.create(targets[:, 1], g[:, 1], "right"), dt, scene=scene)


def graze_case(model: DualArmModel, T: int = 9, penetration: float = 0.005, far: float = 0.1,
               x: float = 0.45, z: float = 0.2, dt: float = 0.05) -> Case:
    """Symmetric graze of the two gripper bodies (see the module docstring)."""
    y_min = GRIPPER_HALF_WIDTH - 0.5 * penetration
    s = np.abs(np.linspace(-1.0, 1.0, T))
    y = y_min + (far - y_min) * s
    tg = np.zeros((T, 2, 7))
    tg[:, :, 0], tg[:, :, 2], tg[:, :, 3:] = x, z, DOWN
    tg[:, 0, 1], tg[:, 1, 1] = y, -y
    q = _ik(model, tg)
    prop = _proposal(tg, q[0], dt)
    return Case(JointTrajectory.create(q, dt=dt), prop, None,
                {"penetration": penetration, "contact_step": int(np.argmin(y))})


def hold_case(model: DualArmModel, T: int = 11, drift: float = 0.005, half_gap: float = 0.1,
              travel: float = 0.05, dt: float = 0.05) -> Case:
    """A bimanual hold of a bar; the right target drifts ``drift`` along x over the hold."""
    s = np.linspace(0.0, 1.0, T)
    tg = np.zeros((T, 2, 7))
    tg[:, :, 0] = 0.42 + travel * s[:, None]
    tg[:, :, 2] = 0.25
    tg[:, :, 3:] = DOWN
    tg[:, 0, 1], tg[:, 1, 1] = half_gap, -half_gap
    tg[:, 1, 0] += drift * s
    q = _ik(model, tg)
    grip = np.zeros((T, 2))
    tcp0 = tcp_poses(model, q[:1])[0]
    bar_z = float(tcp0[0, 2]) + 0.032  # the finger-pad centre, 32 mm above the TCP
    bar = SceneObject("bar", Shape("box", (0.02, 2 * half_gap + 0.04, 0.02)),
                      np.array([0.42, 0.0, bar_z, 0.0, 0.0, 0.0, 1.0]))
    scene = Scene((bar,), {"left": "bar", "right": "bar"})
    prop = _proposal(tg, q[0], dt, grip, scene)
    return Case(JointTrajectory.create(q, grip, dt), prop, scene, {"drift": drift})


def go_around_case(model: DualArmModel, T: int = 11, dt: float = 0.2) -> Case:
    """The left TCP crosses the right gripper's position at the same height; the right
    arm stands still. Both ends are free (about 5 cm), the straight line between them
    overlaps the two grippers by 7 cm: the left arm must go around the right one."""
    s = np.linspace(0.0, 1.0, T)
    tg = np.zeros((T, 2, 7))
    tg[:, :, 3:] = DOWN
    tg[:, 0, 0] = 0.18 + 0.44 * s
    tg[:, 0, 1] = 0.03
    tg[:, 0, 2] = 0.10
    tg[:, 1] = [0.40, -0.03, 0.10, *DOWN]
    q = _ik(model, tg)
    return Case(JointTrajectory.create(q, dt=dt), _proposal(tg, q[0], dt), None, {})
