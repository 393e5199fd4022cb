"""Write the URDF / SRDF / MJCF files of ``robots/`` from the tables in ``xarm6_description``.

Run ``python -m robots.generate`` after changing a table; a test checks that the
committed files equal what this module writes.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from robots import xarm6_description as D

HERE = Path(__file__).resolve().parent


def _rot_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    sp = -R[2, 0]
    sp = max(-1.0, min(1.0, sp))
    p = math.asin(sp)
    if abs(sp) < 1 - 1e-9:
        r = math.atan2(R[2, 1], R[2, 2])
        y = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        r = 0.0
        y = math.atan2(-R[0, 1], R[1, 1])
    return r, p, y


def link_frames_at_zero() -> dict[str, np.ndarray]:
    """4x4 placement of every arm link in the base frame at q = 0."""
    frames = {"link_base": np.eye(4)}
    for j in D.JOINTS:
        T = np.eye(4)
        T[:3, :3] = _rot_rpy(j.rpy)
        T[:3, 3] = j.xyz
        frames[j.child] = frames[j.parent] @ T
    frames["link_eef"] = frames["link6"]
    return frames


def _fmt(v) -> str:
    return " ".join(f"{float(x):.17g}" if abs(float(x)) > 1e-12 else "0" for x in v)


def _capsule_origin(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float], float]:
    """Cylinder origin (midpoint), rpy that maps z onto a->b, and the segment length."""
    d = b - a
    length = float(np.linalg.norm(d))
    z = d / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])
    return (a + b) / 2, _rpy_of(R), length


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


def arm_urdf_body(prefix: str = "") -> list[str]:
    """Links and joints of one arm with its gripper; names carry ``prefix``."""
    p = prefix
    lines: list[str] = []
    caps = capsules_in_link_frames()
    for link in D.LINKS:
        lines.append(f'  <link name="{p}{link}">')
        lines.append("    <inertial>")
        lines.append(f'      <mass value="{D.LINK_MASSES[link]}"/>')
        lines.append('      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>')
        lines.append("    </inertial>")
        for lk, name, a, b, r in caps:
            if lk != link:
                continue
            o, rpy, length = _capsule_origin(a, b)
            lines.append(f'    <collision name="{p}{name}">')
            lines.append(f'      <origin xyz="{_fmt(o)}" rpy="{_fmt(rpy)}"/>')
            lines.append(f'      <geometry><cylinder radius="{r:g}" length="{length:.17g}"/></geometry>')
            lines.append("    </collision>")
        lines.append("  </link>")
    for j in D.JOINTS:
        lines.append(f'  <joint name="{p}{j.name}" type="revolute">')
        lines.append(f'    <parent link="{p}{j.parent}"/>')
        lines.append(f'    <child link="{p}{j.child}"/>')
        lines.append(f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>')
        lines.append('    <axis xyz="0 0 1"/>')
        lines.append(
            f'    <limit lower="{j.lower:.17g}" upper="{j.upper:.17g}" effort="{j.effort:g}" velocity="{j.velocity:.17g}"/>'
        )
        lines.append("  </joint>")
    # flange, gripper and TCP (fixed)
    lines.append(f'  <link name="{p}link_eef"/>')
    lines.append(f'  <joint name="{p}joint_eef" type="fixed">')
    lines.append(f'    <parent link="{p}link6"/><child link="{p}link_eef"/>')
    lines.append('    <origin xyz="0 0 0" rpy="0 0 0"/>')
    lines.append("  </joint>")
    for name, c, s in D.GRIPPER_BOXES:
        lines.append(f'  <link name="{p}{name}">')
        lines.append(f'    <collision name="{p}{name}_box">')
        lines.append('      <origin xyz="0 0 0" rpy="0 0 0"/>')
        lines.append(f'      <geometry><box size="{_fmt(s)}"/></geometry>')
        lines.append("    </collision>")
        lines.append("  </link>")
        lines.append(f'  <joint name="{p}{name}_joint" type="fixed">')
        lines.append(f'    <parent link="{p}link_eef"/><child link="{p}{name}"/>')
        lines.append(f'    <origin xyz="{_fmt(c)}" rpy="0 0 0"/>')
        lines.append("  </joint>")
    lines.append(f'  <link name="{p}tcp"/>')
    lines.append(f'  <joint name="{p}tcp_joint" type="fixed">')
    lines.append(f'    <parent link="{p}link_eef"/><child link="{p}tcp"/>')
    lines.append(f'    <origin xyz="0 0 {D.TCP_OFFSET:g}" rpy="0 0 0"/>')
    lines.append("  </joint>")
    return lines


HEADER = (
    "<?xml version=\"1.0\"?>\n"
    "<!-- Generated by `python -m robots.generate` from robots/xarm6_description.py. Do not edit.\n"
    "     Collision cylinders named *_capsule<k> are capsules (same radius and segment length,\n"
    "     hemispherical caps): rotri_exec.model loads them as coal.Capsule. -->\n"
)


def single_urdf() -> str:
    lines = [HEADER + '<robot name="xarm6">']
    lines += arm_urdf_body("")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def dual_urdf(base_left: np.ndarray, base_right: np.ndarray) -> str:
    """The dual-arm URDF with bases at the given world placements (4x4 each)."""
    lines = [HEADER + '<robot name="dual_xarm6">', '  <link name="world"/>']
    for side, T in (("left", base_left), ("right", base_right)):
        lines += arm_urdf_body(side + "_")
        lines.append(f'  <joint name="{side}_base_joint" type="fixed">')
        lines.append(f'    <parent link="world"/><child link="{side}_link_base"/>')
        lines.append(f'    <origin xyz="{_fmt(T[:3, 3])}" rpy="{_fmt(_rpy_of(T[:3, :3]))}"/>')
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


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


def srdf(prefixes: tuple[str, ...]) -> str:
    name = "dual_xarm6" if len(prefixes) > 1 else "xarm6"
    lines = ['<?xml version="1.0"?>',
             "<!-- Generated by `python -m robots.generate`. Do not edit. -->",
             f'<robot name="{name}">']
    for p in prefixes:
        for a, b, why in disabled_pairs_single():
            lines.append(f'  <disable_collisions link1="{p}{a}" link2="{p}{b}" reason={quoteattr(why)}/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def default_files() -> dict[str, str]:
    from robots.mjcf import dual_mjcf
    from robots.scene import load_scene_yaml, pose_to_matrix

    scene = load_scene_yaml(HERE / "scenes" / "dual_default.yaml")
    return {
        "xarm6.urdf": single_urdf(),
        "xarm6.srdf": srdf(("",)),
        "dual_xarm6.urdf": dual_urdf(pose_to_matrix(scene["bases"]["left"]),
                                     pose_to_matrix(scene["bases"]["right"])),
        "dual_xarm6.srdf": srdf(("left_", "right_")),
        "dual_xarm6.xml": dual_mjcf(pose_to_matrix(scene["bases"]["left"]),
                                    pose_to_matrix(scene["bases"]["right"])),
    }


def main() -> None:
    for name, text in default_files().items():
        (HERE / name).write_text(text)
        print(f"wrote robots/{name}")


if __name__ == "__main__":
    main()
