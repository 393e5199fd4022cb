"""Robot descriptions written by the project: the xArm6 and the dual xArm6 setup.

``robots.load("dual_xarm6")`` returns a :class:`RobotDescription` with the URDF/SRDF
paths, the joint names and the parsed limits. Custom base placements generate a URDF
for that scene (``robots.load("dual_xarm6", scene=path_or_dict)``).
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robots import xarm6_description as xarm6
from robots.generate import dual_urdf
from robots.scene import SceneFileError, load_scene_yaml, pose_to_matrix, validate_scene

HERE = Path(__file__).resolve().parent
DEFAULT_SCENE = HERE / "scenes" / "dual_default.yaml"
ROBOTS = ("xarm6", "dual_xarm6")


class UnknownRobot(KeyError):
    def __init__(self, name: str):
        super().__init__(f"unknown robot {name!r}; known robots: {', '.join(ROBOTS)}")
        self.name = name


@dataclass(frozen=True)
class RobotDescription:
    """Paths and parsed limits of a robot description."""

    name: str
    urdf_path: Path
    srdf_path: Path
    joint_names: tuple[str, ...]
    lower: np.ndarray  # [n] rad
    upper: np.ndarray  # [n] rad
    velocity: np.ndarray  # [n] rad/s (hardware)
    effort: np.ndarray  # [n] N m
    arms: tuple[str, ...]
    scene: dict[str, Any] | None = field(default=None, compare=False)

    @property
    def nq(self) -> int:
        return len(self.joint_names)

    def tcp_frame(self, arm: str = "") -> str:
        return f"{arm}_tcp" if arm else "tcp"


def _limits(prefixes: tuple[str, ...]):
    names, lo, up, vel, eff = [], [], [], [], []
    for p in prefixes:
        for j in xarm6.JOINTS:
            names.append(p + j.name)
            lo.append(j.lower)
            up.append(j.upper)
            vel.append(j.velocity)
            eff.append(j.effort)
    return tuple(names), np.array(lo), np.array(up), np.array(vel), np.array(eff)


def load(name: str = "dual_xarm6", scene: str | Path | dict | None = None) -> RobotDescription:
    """Load a robot description.

    Args:
        name: ``"xarm6"`` (single arm) or ``"dual_xarm6"``.
        scene: dual only: a scene YAML path or dict (``rotri-scene/1``) whose ``bases``
            place the two arms; default: ``robots/scenes/dual_default.yaml``.
    """
    if name == "xarm6":
        names, lo, up, vel, eff = _limits(("",))
        return RobotDescription(name, HERE / "xarm6.urdf", HERE / "xarm6.srdf", names, lo, up, vel,
                                eff, arms=("",), scene=None)
    if name != "dual_xarm6":
        raise UnknownRobot(name)
    names, lo, up, vel, eff = _limits(("left_", "right_"))
    if scene is None:
        data = load_scene_yaml(DEFAULT_SCENE)
        urdf = HERE / "dual_xarm6.urdf"
    else:
        data = validate_scene(scene, "scene") if isinstance(scene, dict) else load_scene_yaml(scene)
        text = dual_urdf(pose_to_matrix(data["bases"]["left"]), pose_to_matrix(data["bases"]["right"]))
        digest = hashlib.sha1(text.encode()).hexdigest()[:12]
        urdf = Path(tempfile.gettempdir()) / f"rotri_dual_xarm6_{digest}.urdf"
        if not urdf.exists():
            urdf.write_text(text)
    return RobotDescription(name, urdf, HERE / "dual_xarm6.srdf", names, lo, up, vel, eff,
                            arms=("left", "right"), scene=data)


__all__ = ["DEFAULT_SCENE", "RobotDescription", "SceneFileError", "UnknownRobot", "load", "xarm6"]
