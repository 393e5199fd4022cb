"""The immutable dual-arm model: Pinocchio kinematics, Coal geometry, collision pairs.

``DualArmModel.load()`` builds it from ``robots/`` (URDF + SRDF + scene file). It never
changes after construction; per-use data lives in :class:`rotri_exec.state.RobotState`
(Pinocchio's split of model and data).
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

import robots
from robots import xarm6_description as xd
from rotri_exec.exceptions import FrameNotFound, NotFound, RotriError
from rotri_exec.spatial import matrix_to_pose, pose_to_matrix

log = logging.getLogger(__name__)

TABLE = "table"
GRIPPER_LINKS = ("gripper_body", "finger1", "finger2")
FINGER_LINKS = ("finger1", "finger2")


class ModelError(RotriError):
    """The robot description could not be turned into a consistent model."""


@dataclass(frozen=True)
class PairGroup:
    """A named set of collision pairs (indices into ``geom_model.collisionPairs``)."""

    name: str
    pairs: np.ndarray  # [P] int


def count_urdf_collisions(urdf: Path) -> int:
    """Number of ``<collision>`` elements in a URDF (to catch silently dropped shapes)."""
    return len(ET.parse(urdf).getroot().findall("./link/collision"))


def _disabled_link_pairs(srdf: Path) -> set[frozenset]:
    root = ET.parse(srdf).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.findall("disable_collisions")}


def _urdf_collision_names(urdf: Path) -> dict[str, list[str]]:
    root = ET.parse(urdf).getroot()
    return {link.get("name"): [c.get("name") for c in link.findall("collision")]
            for link in root.findall("link")}


def _name_and_capsules(geom_model: pin.GeometryModel, model: pin.Model, urdf: Path) -> int:
    """Give geometry objects their URDF collision names; cylinders become coal.Capsule.

    Pinocchio names collision objects ``<link>_<k>``; the URDF names them (``*_capsule<k>``
    for capsules, ``*_box`` for boxes). Every cylinder of the project's URDF is a capsule
    of the same radius and segment length (see robots/xarm6_description.py).
    """
    names = _urdf_collision_names(urdf)
    n = 0
    for g in geom_model.geometryObjects:
        link = model.frames[g.parentFrame].name
        k = int(g.name.rsplit("_", 1)[1])
        g.name = names[link][k] or g.name
        if isinstance(g.geometry, coal.Cylinder):
            if "_capsule" not in g.name:
                raise ModelError(f"collision {g.name!r} is a cylinder but not named as a capsule")
            cyl = g.geometry
            g.geometry = coal.Capsule(cyl.radius, 2.0 * cyl.halfLength)
            n += 1
    return n


class DualArmModel:
    """Pinocchio model + Coal geometry model + collision pairs of the dual xArm6.

    Attributes:
        model: ``pin.Model`` with 12 joints (left joint1..6, right joint1..6).
        geom_model: ``pin.GeometryModel`` with capsules, gripper boxes and the table.
        lower, upper: [12] joint limits [rad]; velocity: [12] hardware limits [rad/s].
        groups: collision pair groups ``self_left``, ``self_right``, ``inter_arm``, ``table``.
    """

    def __init__(self, description: robots.RobotDescription):
        if description.name != "dual_xarm6":
            raise ModelError(f"DualArmModel needs the dual_xarm6 description, got {description.name!r}")
        self.description = description
        self.scene_data = description.scene or {}
        self.model = pin.buildModelFromUrdf(str(description.urdf_path))
        names = tuple(self.model.names[1:])
        if names != description.joint_names:
            raise ModelError(f"joint order {names} differs from {description.joint_names}")
        self.geom_model = pin.buildGeomFromUrdf(self.model, str(description.urdf_path), pin.COLLISION)
        expected = count_urdf_collisions(description.urdf_path)
        if len(self.geom_model.geometryObjects) != expected:
            raise ModelError(f"the URDF lists {expected} collision elements but pinocchio loaded "
                             f"{len(self.geom_model.geometryObjects)}: a shape type was dropped")
        self.n_capsules = _name_and_capsules(self.geom_model, self.model, description.urdf_path)
        self.n_robot_geoms = len(self.geom_model.geometryObjects)
        self._add_table()
        self._add_pairs(_disabled_link_pairs(description.srdf_path))
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        self.velocity = np.array(self.model.velocityLimit)
        self.frame_names = tuple(f.name for f in self.model.frames)
        self.tcp_frame_ids = (self.frame_id("left_tcp"), self.frame_id("right_tcp"))
        home = self.scene_data.get("home", {})
        self.home = np.concatenate([home.get("left", [0.0] * 6), home.get("right", [0.0] * 6)]).astype(float)
        self.base_placements = {arm: self.model.frames[self.frame_id(f"{arm}_link_base")].placement.homogeneous
                                for arm in ("left", "right")}

    @classmethod
    def load(cls, scene=None) -> "DualArmModel":
        """Load the default dual xArm6 (or one whose bases a scene file places)."""
        return cls(robots.load("dual_xarm6", scene=scene))

    # ---- geometry -------------------------------------------------------------
    def _add_table(self) -> None:
        t = self.scene_data.get("table")
        if not t:
            return
        T = pose_to_matrix(np.asarray(t["pose"], float))
        box = coal.Box(*[float(s) for s in t["size"]])
        obj = pin.GeometryObject(TABLE, 0, pin.SE3(T[:3, :3], T[:3, 3]), box)
        obj.parentFrame = 0
        self.geom_model.addGeometryObject(obj)

    def link_of(self, geom_index: int) -> str:
        """URDF link name of a geometry object (``table`` for the table)."""
        g = self.geom_model.geometryObjects[geom_index]
        if g.name == TABLE:
            return TABLE
        return self.model.frames[g.parentFrame].name

    @staticmethod
    def arm_of(link: str) -> str | None:
        for arm in ("left", "right"):
            if link.startswith(arm + "_"):
                return arm
        return None

    def _add_pairs(self, disabled: set[frozenset]) -> None:
        groups: dict[str, list[int]] = {"self_left": [], "self_right": [], "inter_arm": [], "table": []}
        n = len(self.geom_model.geometryObjects)
        links = [self.link_of(i) for i in range(n)]
        k = 0
        for i in range(n):
            for j in range(i + 1, n):
                a, b = links[i], links[j]
                if a == b or frozenset((a, b)) in disabled:
                    continue
                arm_a, arm_b = self.arm_of(a), self.arm_of(b)
                if TABLE in (a, b):
                    link = b if a == TABLE else a
                    # the bases stand on the table and link1 sits on the base
                    if link.endswith(("link_base", "link1")):
                        continue
                    group = "table"
                elif arm_a == arm_b:
                    group = f"self_{arm_a}"
                else:
                    group = "inter_arm"
                self.geom_model.addCollisionPair(pin.CollisionPair(i, j))
                groups[group].append(k)
                k += 1
        self.groups = {name: PairGroup(name, np.array(v, dtype=int)) for name, v in groups.items()}
        log.debug("collision pairs: %s", {g: len(p.pairs) for g, p in self.groups.items()})

    @property
    def n_pairs(self) -> int:
        return len(self.geom_model.collisionPairs)

    def pair_links(self, k: int) -> tuple[str, str]:
        cp = self.geom_model.collisionPairs[int(k)]
        return self.link_of(cp.first), self.link_of(cp.second)

    def pair_names(self, k: int) -> tuple[str, str]:
        cp = self.geom_model.collisionPairs[int(k)]
        g = self.geom_model.geometryObjects
        return g[cp.first].name, g[cp.second].name

    # ---- frames ---------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise FrameNotFound(name, [f.name for f in self.model.frames])
        return self.model.getFrameId(name)

    def arm_slice(self, arm: str) -> slice:
        if arm == "left":
            return slice(0, 6)
        if arm == "right":
            return slice(6, 12)
        raise NotFound("arm", arm, ("left", "right"))

    @cached_property
    def table_top_z(self) -> float:
        t = self.scene_data.get("table")
        return float(t["pose"][2] + 0.5 * t["size"][2]) if t else -np.inf

    def tcp_poses(self, q: np.ndarray) -> np.ndarray:
        """[2, 7] world TCP poses for one configuration (convenience; use RobotState in loops)."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, float))
        return np.stack([matrix_to_pose(data.oMf[f].homogeneous) for f in self.tcp_frame_ids])

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> np.ndarray:
        q = np.asarray(q, float)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)


GRIPPER_MAX_OPENING = xd.GRIPPER_MAX_OPENING
