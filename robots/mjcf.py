"""The dual xArm6 as MJCF (MuJoCo), written from the same tables as the URDF.

``python -m robots.generate`` writes ``robots/dual_xarm6.xml`` with this module; a test
checks that MuJoCo's forward kinematics of that file equals Pinocchio's of the URDF.

What the file holds, and where each number comes from:

* Kinematics: the joint table of :mod:`robots.xarm6_description` (UFactory's public
  description), bases placed from the scene file, the flange (``<side>_link_eef``) and the
  TCP (``<side>_tcp``) as sites.
* Collision: the project's own primitives as geoms (the link capsules, the gripper body
  box, the finger boxes), the SRDF's disabled pairs as ``<exclude>``.
* Masses: UFactory's published link masses. The inertia tensors are *estimated*: each
  link's mass spread over its capsules as solid cylinders (the public description gives
  no tensors we can cite); the fingers' 50 g each is an estimate too.
* Joints: damping and armature (the reflected rotor inertia of the harmonic drives) are
  estimates; position actuators follow the latest target with the joint's effort as
  force limit, as the xArm controller does in servo mode; gravity is compensated through
  the actuators (the controller compensates it too).
* Gripper: two fingers on slide joints across the TCP's y axis, symmetric through an
  equality, driven by one force-limited position actuator whose control is each finger's
  travel from open [m] (0 .. 0.043: an 86 mm opening down to none; :func:`gripper_ctrl`
  maps the project's openness in [0, 1]); the pads have rubber-like friction.
"""

from __future__ import annotations

import math

import numpy as np

from robots import xarm6_description as D
from robots.geometry import capsules_in_link_frames, disabled_pairs_single, rot_rpy

# Estimated joint dynamics (per joint 1..6): armature [kg m^2], damping [N m s / rad],
# position gain [N m / rad] and velocity gain [N m s / rad] of the servo actuators.
ARMATURE = (0.12, 0.12, 0.08, 0.03, 0.03, 0.02)
DAMPING = (2.0, 2.0, 1.5, 0.5, 0.5, 0.3)
KP = (3000.0, 3000.0, 2000.0, 800.0, 800.0, 400.0)
KV = (120.0, 120.0, 80.0, 25.0, 25.0, 12.0)

FINGER_MASS = 0.05  # [kg] estimated
FINGER_STROKE = D.GRIPPER_MAX_OPENING / 2  # [m] per finger, from open to closed
GRIP_FORCE = 30.0  # [N] the actuator's force limit (estimated)
GRIP_KP = 3000.0  # [N/m]
GRIP_KV = 200.0  # [N s/m]: closes at most F / kv = 0.15 m/s, 43 mm in ~0.3 s
PAD_FRICTION = (1.0, 0.01, 0.0002)  # sliding, torsional, rolling
TIMESTEP = 0.002  # [s]


def fmt(v) -> str:
    return " ".join(f"{float(x):.17g}" if abs(float(x)) > 1e-15 else "0" for x in np.ravel(v))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z), w >= 0."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2
    y = math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2
    z = math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2
    x = math.copysign(x, R[2, 1] - R[1, 2])
    y = math.copysign(y, R[0, 2] - R[2, 0])
    z = math.copysign(z, R[1, 0] - R[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def link_inertia(link: str) -> tuple[np.ndarray, np.ndarray]:
    """(centre of mass [3], full inertia [ixx iyy izz ixy ixz iyz]) of ``link`` in its own frame:
    the link's mass spread over its capsules (by segment length) as solid cylinders."""
    caps = [(a, b, r) for lk, _, a, b, r in capsules_in_link_frames() if lk == link]
    mass = D.LINK_MASSES[link]
    lengths = np.array([np.linalg.norm(b - a) for a, b, _ in caps])
    masses = mass * lengths / lengths.sum()
    mids = np.array([(a + b) / 2 for a, b, _ in caps])
    com = (masses[:, None] * mids).sum(0) / mass
    inertia = np.zeros((3, 3))
    for (a, b, r), m, mid, length in zip(caps, masses, mids, lengths):
        axis = (b - a) / length
        along, across = m * r * r / 2, m * (3 * r * r + length * length) / 12
        own = across * np.eye(3) + (along - across) * np.outer(axis, axis)
        d = mid - com
        inertia += own + m * (d @ d * np.eye(3) - np.outer(d, d))
    full = np.array([inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]])
    return com, full


def _arm(prefix: str, base: np.ndarray, indent: str) -> list[str]:
    """The nested bodies of one arm, its base at the world placement ``base`` (4x4)."""
    p = prefix
    caps = capsules_in_link_frames()
    lines = [f'{indent}<body name="{p}link_base" pos="{fmt(base[:3, 3])}" quat="{fmt(quat_wxyz(base[:3, :3]))}">']
    depth = indent + "  "

    def geoms(link: str, ind: str) -> None:
        for lk, name, a, b, r in caps:
            if lk == link:
                lines.append(f'{ind}<geom name="{p}{name}" class="link" type="capsule" size="{r:g}" '
                             f'fromto="{fmt(np.concatenate([a, b]))}"/>')

    geoms("link_base", depth)
    closers = []
    for k, j in enumerate(D.JOINTS):
        R = rot_rpy(j.rpy)
        lines.append(f'{depth}<body name="{p}{j.child}" pos="{fmt(j.xyz)}" quat="{fmt(quat_wxyz(R))}" '
                     'gravcomp="1">')
        inner = depth + "  "
        com, full = link_inertia(j.child)
        lines.append(f'{inner}<inertial pos="{fmt(com)}" mass="{D.LINK_MASSES[j.child]:g}" '
                     f'fullinertia="{fmt(full)}"/>')
        lines.append(f'{inner}<joint name="{p}{j.name}" axis="0 0 1" range="{j.lower:.17g} {j.upper:.17g}" '
                     f'armature="{ARMATURE[k]:g}" damping="{DAMPING[k]:g}" actuatorfrcrange="{-j.effort:g} '
                     f'{j.effort:g}" actuatorgravcomp="true"/>')
        geoms(j.child, inner)
        closers.append(depth + "</body>")
        depth = inner
    # link6 == link_eef: the flange, the gripper and the TCP
    lines.append(f'{depth}<site name="{p}link_eef" size="0.005"/>')
    lines.append(f'{depth}<site name="{p}tcp" pos="0 0 {D.TCP_OFFSET:.17g}" size="0.005"/>')
    for name, c, s in D.GRIPPER_BOXES:
        half = np.asarray(s) / 2
        if name == "gripper_body":
            lines.append(f'{depth}<body name="{p}{name}" pos="{fmt(c)}" gravcomp="1">')
            lines.append(f'{depth}  <inertial pos="0 0 0" mass="0.8" diaginertia="0.0015 0.001 0.0015"/>')
            lines.append(f'{depth}  <geom name="{p}{name}_box" class="link" type="box" size="{fmt(half)}"/>')
            lines.append(f'{depth}</body>')
            continue
        inward = -1.0 if c[1] > 0 else 1.0  # each finger closes towards the TCP's y = 0
        lines.append(f'{depth}<body name="{p}{name}" pos="{fmt(c)}" gravcomp="1">')
        lines.append(f'{depth}  <inertial pos="0 0 0" mass="{FINGER_MASS:g}" '
                     'diaginertia="2e-5 2e-5 5e-6"/>')
        lines.append(f'{depth}  <joint name="{p}{name}_joint" type="slide" axis="0 {inward:g} 0" '
                     f'range="0 {FINGER_STROKE:.17g}" damping="5" armature="0.01"/>')
        lines.append(f'{depth}  <geom name="{p}{name}_box" class="pad" type="box" size="{fmt(half)}"/>')
        lines.append(f'{depth}</body>')
    lines += reversed(closers)
    lines.append(f"{indent}</body>")
    return lines


def _excludes(prefixes: tuple[str, ...]) -> list[str]:
    """The SRDF's disabled pairs as MuJoCo body exclusions (link_eef is link6's body)."""
    body = {"link_eef": "link6"}
    out = []
    for p in prefixes:
        seen = set()
        for a, b, _ in disabled_pairs_single():
            pair = tuple(sorted((body.get(a, a), body.get(b, b))))
            if pair[0] != pair[1] and pair not in seen:
                seen.add(pair)
                out.append(f'    <exclude body1="{p}{pair[0]}" body2="{p}{pair[1]}"/>')
    return out


def dual_mjcf(base_left: np.ndarray, base_right: np.ndarray) -> str:
    """The dual-arm MJCF with bases at the given world placements (4x4 each)."""
    sides = (("left", base_left), ("right", base_right))
    lines = [
        ("<!-- Generated by `python -m robots.generate` from robots/xarm6_description.py (robots/mjcf.py"
        " says where each number comes from). Do not edit. -->"),
        '<mujoco model="dual_xarm6">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{TIMESTEP:g}" integrator="implicitfast" cone="elliptic"/>',
        "  <default>",
        '    <default class="link">',
        '      <geom contype="1" conaffinity="1" condim="3" friction="0.6 0.005 0.0001" rgba="0.8 0.8 0.82 1"/>',
        "    </default>",
        '    <default class="pad">',
        (f'      <geom contype="1" conaffinity="1" condim="4" friction="{fmt(PAD_FRICTION)}" '
        'solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.2 0.2 0.2 1"/>'),
        "    </default>",
        "  </default>",
        "  <worldbody>",
    ]
    for side, T in sides:
        lines += _arm(f"{side}_", T, "    ")
    lines.append("  </worldbody>")
    lines.append("  <contact>")
    lines += _excludes(tuple(f"{s}_" for s, _ in sides))
    lines.append("  </contact>")
    lines.append("  <equality>")
    for side, _ in sides:
        lines.append(f'    <joint name="{side}_finger_mimic" joint1="{side}_finger2_joint" '
                     f'joint2="{side}_finger1_joint" polycoef="0 1 0 0 0" solref="0.004 1"/>')
    lines.append("  </equality>")
    lines.append("  <actuator>")
    for side, _ in sides:
        for k, j in enumerate(D.JOINTS):
            lines.append(f'    <position name="{side}_{j.name}" joint="{side}_{j.name}" kp="{KP[k]:g}" '
                         f'kv="{KV[k]:g}" ctrlrange="{j.lower:.17g} {j.upper:.17g}" '
                         f'forcerange="{-j.effort:g} {j.effort:g}"/>')
    for side, _ in sides:
        # control = per-finger travel from open [m]; see gripper_ctrl() for the opening <-> travel map
        lines.append(f'    <position name="{side}_gripper" joint="{side}_finger1_joint" kp="{GRIP_KP:g}" '
                     f'kv="{GRIP_KV:g}" ctrlrange="0 {FINGER_STROKE:.17g}" '
                     f'forcerange="{-GRIP_FORCE:g} {GRIP_FORCE:g}"/>')
    lines.append("  </actuator>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def gripper_ctrl(openness: float) -> float:
    """The gripper actuator's control for an openness in [0, 1] (1 open, 0 closed)."""
    return float(np.clip(1.0 - openness, 0.0, 1.0)) * FINGER_STROKE
