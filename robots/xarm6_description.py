"""The xArm6 description as data: joint table, limits, gripper and collision primitives.

Everything here comes from ../shared/xarm6.md (UFactory's public description and SDK).
The URDF files in this folder are generated from these tables by
``python -m robots.generate`` and checked against them by the tests, so this module is
the single source of truth.

Collision geometry (the public description ships only visual meshes) is the project's
own set of primitives, fitted so that they cover the real links:

* Links are capsules: a segment (two end points in the link frame) and a radius.
  The radii follow the outer diameters of the xArm6 housings: base 130 mm, shoulder
  and upper arm 110-120 mm, forearm and wrist 90 mm, flange 80 mm; segments run
  through the joint centres from one housing to the next, so that each capsule ends
  inside the next link's capsule (no gaps at the joints).
* The gripper is three boxes fixed to the flange: a body of 0.07 x 0.13 x 0.10 m over
  the first 0.10 m (the xArm Gripper's footprint, 0.09 x 0.13 with the cable bracket),
  and two fingers of 0.02 x 0.015 x 0.08 m reaching to 0.18 m, placed at the fully
  open width (86 mm between the pads): conservative, since the fingers only move
  inwards. The TCP is 0.172 m along the flange z axis, between the finger pads; the
  fingers close along the TCP's y axis.

In the URDF, a capsule is written as a ``<cylinder>`` whose collision element is named
``<link>_capsule<k>``: urdfdom (pinocchio's parser) does not know ``<capsule>`` and
silently drops it. ``rotri_exec.model`` turns those cylinders back into
``coal.Capsule`` (same radius, same segment length, hemispherical caps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PI = math.pi


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint of the xArm6 (axis z of the child frame)."""

    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    lower: float  # [rad]
    upper: float  # [rad]
    effort: float  # [N m]
    velocity: float = PI  # [rad/s], hardware limit 180 deg/s


JOINTS: tuple[JointSpec, ...] = (
    JointSpec("joint1", "link_base", "link1", (0.0, 0.0, 0.267), (0.0, 0.0, 0.0), -2 * PI, 2 * PI, 50.0),
    JointSpec("joint2", "link1", "link2", (0.0, 0.0, 0.0), (-PI / 2, 0.0, 0.0), -2.059, 2.0944, 50.0),
    JointSpec("joint3", "link2", "link3", (0.0535, -0.2845, 0.0), (0.0, 0.0, 0.0), -3.927, 0.19198, 32.0),
    JointSpec("joint4", "link3", "link4", (0.0775, 0.3425, 0.0), (-PI / 2, 0.0, 0.0), -2 * PI, 2 * PI, 32.0),
    JointSpec("joint5", "link4", "link5", (0.0, 0.0, 0.0), (PI / 2, 0.0, 0.0), -1.69297, PI, 32.0),
    JointSpec("joint6", "link5", "link6", (0.076, 0.097, 0.0), (-PI / 2, 0.0, 0.0), -2 * PI, 2 * PI, 20.0),
)

LINKS: tuple[str, ...] = ("link_base", "link1", "link2", "link3", "link4", "link5", "link6")
LINK_MASSES = {"link_base": 2.7, "link1": 2.16, "link2": 1.71, "link3": 1.384, "link4": 1.115,
               "link5": 1.275, "link6": 0.1096}

TCP_OFFSET = 0.172  # [m] along the flange z axis
GRIPPER_MAX_OPENING = 0.086  # [m] between the finger pads
GRIPPER_PULSES_OPEN = 850  # controller position for "open"

# Velocity / acceleration defaults for planned motions (vendor's planning config) and
# the SDK's hard caps.
PLAN_VELOCITY = 2.14  # [rad/s]
PLAN_ACCELERATION = 10.0  # [rad/s^2]
SDK_MAX_VELOCITY = 4.0  # [rad/s]
SDK_MAX_ACCELERATION = 20.0  # [rad/s^2]
HW_MAX_VELOCITY = PI  # [rad/s]

# Capsules given in the *world frame of the arm's base at q = 0* (easier to check
# against the drawing: at q = 0 the shoulder is at z = 0.267, the elbow at
# (0.0535, 0, 0.5515), the wrist centre at (0.131, 0, 0.209) and the flange at
# (0.207, 0, 0.112) pointing down). ``generate`` maps them into each link's frame.
# (link, point a, point b, radius)
CAPSULES_AT_ZERO: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float], float], ...] = (
    ("link_base", (0.0, 0.0, 0.06), (0.0, 0.0, 0.15), 0.065),
    ("link1", (0.0, 0.0, 0.17), (0.0, 0.0, 0.267), 0.06),
    ("link1", (0.0, -0.06, 0.267), (0.0, 0.06, 0.267), 0.06),
    ("link2", (0.0, 0.0, 0.267), (0.0535, 0.0, 0.5515), 0.055),
    ("link3", (0.0535, 0.0, 0.5515), (0.131, 0.0, 0.5515), 0.05),
    ("link3", (0.131, 0.0, 0.5515), (0.131, 0.0, 0.33), 0.045),
    ("link4", (0.131, 0.0, 0.33), (0.131, 0.0, 0.209), 0.045),
    ("link5", (0.131, -0.04, 0.209), (0.131, 0.04, 0.209), 0.045),
    ("link5", (0.131, 0.0, 0.209), (0.207, 0.0, 0.209), 0.045),
    ("link5", (0.207, 0.0, 0.209), (0.207, 0.0, 0.14), 0.04),
    ("link6", (0.207, 0.0, 0.13), (0.207, 0.0, 0.112), 0.04),
)

# Gripper boxes in the flange frame (link_eef == link6 orientation, z along the tool).
# (name, centre xyz, size xyz)
GRIPPER_BOXES: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = (
    ("gripper_body", (0.0, 0.0, 0.05), (0.07, 0.13, 0.10)),
    ("finger1", (0.0, 0.0505, 0.14), (0.02, 0.015, 0.08)),
    ("finger2", (0.0, -0.0505, 0.14), (0.02, 0.015, 0.08)),
)
