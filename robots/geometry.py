"""Geometry of the xArm6 tables shared by the URDF / SRDF and MJCF writers.

Link frames at q = 0, the collision capsules in each link's own frame and the pairs of
links that are never checked (with the reason), all from :mod:`robots.xarm6_description`.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from robots import xarm6_description as D


def rot_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def link_frames_at_zero() -> dict[str, np.ndarray]:
    """4x4 placement of every arm link in the base frame at q = 0."""
    frames = {"link_base": np.eye(4)}
    for j in D.JOINTS:
        T = np.eye(4)
        T[:3, :3] = rot_rpy(j.rpy)
        T[:3, 3] = j.xyz
        frames[j.child] = frames[j.parent] @ T
    frames["link_eef"] = frames["link6"]
    return frames


def capsules_in_link_frames() -> list[tuple[str, str, np.ndarray, np.ndarray, float]]:
    """(link, collision name, a, b, radius) with a, b in the link's own frame."""
    frames = link_frames_at_zero()
    out = []
    counters: dict[str, int] = {}
    for link, a, b, r in D.CAPSULES_AT_ZERO:
        Tinv = np.linalg.inv(frames[link])
        pa = (Tinv @ np.array([*a, 1.0]))[:3]
        pb = (Tinv @ np.array([*b, 1.0]))[:3]
        k = counters.get(link, 0)
        counters[link] = k + 1
        out.append((link, f"{link}_capsule{k}", pa, pb, r))
    return out


def disabled_pairs_single() -> list[tuple[str, str, str]]:
    """Link pairs of one arm that are never checked, with the reason.

    Adjacent links touch at their joints by construction. The gripper parts and
    link6 move rigidly together. Pairs two joints apart whose capsules overlap around
    the shared joint for every joint value (link_base-link2 around the shoulder,
    link2-link4 and link3-link5 at the forearm ends, link4-link6 around the wrist) are
    disabled too; the remaining pairs are the ones that can really collide.
    """
    rigid_tool = ["link6", "gripper_body", "finger1", "finger2"]
    pairs = [
        ("link_base", "link1", "adjacent"),
        ("link1", "link2", "adjacent"),
        ("link2", "link3", "adjacent"),
        ("link3", "link4", "adjacent"),
        ("link4", "link5", "adjacent"),
        ("link5", "link6", "adjacent"),
        ("link_base", "link2", "overlap at the shoulder for every joint2"),
        ("link1", "link3", "overlap at the shoulder-elbow column"),
        ("link2", "link4", "joined through link3"),
        ("link3", "link5", "overlap at the forearm end for every joint4"),
        ("link4", "link6", "overlap at the wrist for every joint5"),
    ]
    for a, b in itertools.combinations(rigid_tool, 2):
        pairs.append((a, b, "rigid tool"))
    for t in ["gripper_body", "finger1", "finger2"]:
        pairs.append(("link5", t, "adjacent through the flange"))
    pairs.append(("link4", "gripper_body", "adjacent through the wrist"))
    return pairs
