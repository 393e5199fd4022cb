"""A scene (the robot's table and the executor's objects) as one MuJoCo model.

The robot comes from :func:`robots.mjcf.dual_mjcf` at the model's own base placements; the
table is a static box; every scene object is a free body of its shape with a mass from its
volume and a density, and a friction coefficient. One name per body, as in the executor's
scene, so the physics state reads back as the executor's objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.mjcf import dual_mjcf, fmt
from rotri_exec.model import DualArmModel
from rotri_exec.types import Scene, Shape
from rotri_exec.validation import require

TABLE = "table"


@dataclass(frozen=True)
class ObjectPhysics:
    """Physical parameters given to every scene object.

    Attributes:
        density: [kg/m^3] (the mass is the shape's volume times this; 400: light wood).
        friction: sliding friction coefficient against the pads and the table.
    """

    density: float = 400.0
    friction: float = 0.8

    def __post_init__(self):
        require(self, positive=("density", "friction"))


def volume(shape: Shape) -> float:
    if shape.type == "box":
        return float(np.prod(shape.size))
    if shape.type == "cylinder":
        return float(np.pi * shape.size[0] ** 2 * shape.size[1])
    return float(4.0 / 3.0 * np.pi * shape.size[0] ** 3)


def geom_attrs(shape: Shape) -> str:
    """MJCF ``type`` and ``size`` of a shape (half extents, radius and half length)."""
    if shape.type == "box":
        return f'type="box" size="{fmt(np.asarray(shape.size) / 2)}"'
    if shape.type == "cylinder":
        return f'type="cylinder" size="{shape.size[0]:.17g} {shape.size[1] / 2:.17g}"'
    return f'type="sphere" size="{shape.size[0]:.17g}"'


def wxyz(xyzw) -> np.ndarray:
    """The project's quaternion order (x, y, z, w) -> MuJoCo's (w, x, y, z)."""
    x, y, z, w = np.asarray(xyzw, float)
    return np.array([w, x, y, z])


def table_geom(model: DualArmModel, physics: ObjectPhysics) -> list[str]:
    """The robot's table (from its scene file) as a static box geom; none without a table."""
    table = model.scene_data.get("table")
    if not table:
        return []
    pose = np.asarray(table["pose"], float)
    return [(f'    <geom name="{TABLE}" type="box" size="{fmt(np.asarray(table["size"], float) / 2)}" '
            f'pos="{fmt(pose[:3])}" quat="{fmt(wxyz(pose[3:]))}" '
            f'friction="{physics.friction:g} 0.005 0.0001" rgba="0.55 0.45 0.35 1"/>')]


def scene_mjcf(model: DualArmModel, scene: Scene, physics: ObjectPhysics | None = None) -> str:
    """The robot, its table and the scene's objects (free bodies) as one MJCF document."""
    physics = physics or ObjectPhysics()
    xml = dual_mjcf(model.base_placements["left"], model.base_placements["right"])
    parts = table_geom(model, physics)
    for o in scene.objects:
        mass = physics.density * volume(o.shape)
        parts.append(f'    <body name="{o.name}" pos="{fmt(o.pose[:3])}" quat="{fmt(wxyz(o.pose[3:]))}">')
        parts.append("      <freejoint/>")
        parts.append(f'      <geom name="{o.name}" {geom_attrs(o.shape)} mass="{mass:.6g}" condim="4" '
                     f'friction="{physics.friction:g} 0.01 0.0002" rgba="0.3 0.5 0.8 1"/>')
        parts.append("    </body>")
    return xml.replace("  </worldbody>", "\n".join(parts) + "\n  </worldbody>", 1)
