"""The dual xArm6 in meshcat: its collision primitives (or a kinematic skeleton) at any q.

Scene tree (stable names, those of ``model.geom_model.geometryObjects``):

- ``/robot/<geometry name>``: one node per robot collision primitive, e.g.
  ``/robot/left_link3_capsule1``, ``/robot/right_gripper_body_box`` (``collision=True``);
- ``/robot/skeleton/<arm>/<k>``: rods through the joint origins to the TCP
  (``collision=False``: the description has no visual meshes, so this is the "visual").

Each node's transform is its world placement (``geom_data.oMg``); drawing and animation
share :func:`robot_placements`.
"""

from __future__ import annotations

import meshcat
import numpy as np

from rotri_exec.model import DualArmModel
from rotri_exec.state import RobotState
from rotri_exec.types import ARMS
from rotri_exec.viz.placements import Placements, apply_placements
from rotri_exec.viz.shapes import COLORS, coal_geometry, material, segment_matrix, unit_rod
from rotri_exec.viz.viewer import at

ROBOT = "robot"
SKELETON_RADIUS = 0.02  # [m]


def _skeleton_frames(arm: str) -> list[str]:
    return [f"{arm}_link_base"] + [f"{arm}_link{k}" for k in range(1, 7)] + [f"{arm}_tcp"]


def robot_geometry_indices(model: DualArmModel) -> range:
    """Indices of the robot's own collision objects (the table and scene objects excluded)."""
    return range(model.n_robot_geoms)


def robot_geometry_color(model: DualArmModel, index: int) -> int:
    name = model.geom_model.geometryObjects[index].name
    if any(f"_{g}" in name for g in ("gripper_body", "finger")):
        return COLORS["gripper"]
    return COLORS[model.arm_of(model.link_of(index)) or "left"]


def robot_placements(model: DualArmModel, state: RobotState, collision: bool = True,
                     prefix: str = ROBOT) -> Placements:
    """World placements of the robot nodes at ``state`` (path -> 4x4, or (4x4, scale[3]))."""
    out: Placements = {}
    if collision:
        geoms = model.geom_model.geometryObjects
        for i in robot_geometry_indices(model):
            out[f"{prefix}/{geoms[i].name}"] = state.geom_data.oMg[i].homogeneous
    else:
        for arm in ARMS:
            names = _skeleton_frames(arm)
            pts = [state.frame_placement(n)[:3, 3] for n in names]
            for k in range(len(pts) - 1):
                out[f"{prefix}/skeleton/{arm}/{k}"] = segment_matrix(pts[k], pts[k + 1])
    return out


def show_robot(vis: meshcat.Visualizer, model: DualArmModel, q: np.ndarray, collision: bool = True,
               prefix: str = ROBOT, opacity: float = 1.0) -> RobotState:
    """Draw the dual xArm6 at configuration ``q`` [12] (left joints first) [rad].

    Args:
        vis: the viewer handle.
        model: the dual-arm model.
        q: [12] joint configuration.
        collision: draw the collision primitives (capsules, gripper boxes); False draws a
            skeleton through the joint origins instead.
        prefix: tree path of the robot (``robot``; e.g. ``ghost`` for a second copy).
        opacity: 0..1.

    Returns:
        The :class:`RobotState` at ``q`` (its geometry placements were drawn).
    """
    state = RobotState(model, q)
    at(vis, prefix).delete()
    if collision:
        geoms = model.geom_model.geometryObjects
        for i in robot_geometry_indices(model):
            geom, offset = coal_geometry(geoms[i].geometry)
            node = at(vis, f"{prefix}/{geoms[i].name}")
            if np.allclose(offset, np.eye(4)):
                node.set_object(geom, material(robot_geometry_color(model, i), opacity))
            else:
                node["shape"].set_object(geom, material(robot_geometry_color(model, i), opacity))
                node["shape"].set_transform(offset)
    else:
        for arm in ARMS:
            for k in range(len(_skeleton_frames(arm)) - 1):
                at(vis, f"{prefix}/skeleton/{arm}/{k}").set_object(
                    unit_rod(SKELETON_RADIUS), material(COLORS[arm], opacity))
    apply_placements(vis, robot_placements(model, state, collision, prefix))
    return state
