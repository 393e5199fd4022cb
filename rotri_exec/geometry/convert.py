"""The one conversion of the project's shapes and placements into coal's."""

from __future__ import annotations

import coal
import numpy as np

from rotri_exec.types import Shape


def coal_shape(shape: Shape) -> coal.CollisionGeometry:
    """A scene shape (box: full sizes; cylinder: radius, length along z; sphere: radius) as coal geometry."""
    if shape.type == "box":
        return coal.Box(*(float(s) for s in shape.size))
    if shape.type == "cylinder":
        return coal.Cylinder(float(shape.size[0]), float(shape.size[1]))
    if shape.type == "sphere":
        return coal.Sphere(float(shape.size[0]))
    raise ValueError(f"no coal geometry for shape type {shape.type!r}")


def transform(T: np.ndarray) -> coal.Transform3s:
    """A placement [4, 4] or [3, 4] (rotation | translation) as a coal transform."""
    T = np.asarray(T, float)
    return coal.Transform3s(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))
