"""Overlays: TCP paths, keypose frames with their index, and the RoTri triangle.

Scene tree:

- ``/paths/proposed/{left,right}`` (blue): a bead at each proposed TCP target on a thin
  tube, and ``/paths/executed/{left,right}`` (green): a tube through the executed TCP
  positions (three.js lines are one pixel wide, too thin for a screenshot);
- ``/keyposes/<k>/{left,right}``: a small frame (x pink, y green, z blue; red is kept for
  collisions) at keypose k's TCP pose, and ``/keyposes/<k>/labels/{left,right}``: its
  index, above each frame, facing +x (the robots' front);
- ``/rotri/triangle``: the face spanned by left TCP, right TCP and object at one step,
  ``/rotri/edges/{left_right,left_object,right_object}`` and
  ``/rotri/vertices/{left,right,object}``.

The triangle is a unit triangle under two nodes: ``/rotri/triangle`` carries
``U diag(s)`` (and the left TCP position) and ``/rotri/triangle/face`` carries ``V^T``,
the SVD of the linear map that takes the unit triangle onto the RoTri one. Each node is
a rotation and a scale, which three.js represents exactly, so the triangle can be
animated with meshcat's position / quaternion / scale tracks.
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as mg
import numpy as np

from rotri_exec.exceptions import ShapeError
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import ARMS
from rotri_exec.viz.placements import Placements, apply_placements
from rotri_exec.viz.shapes import (
    COLORS,
    beads_mesh,
    label_texture,
    material,
    segment_matrix,
    tube_mesh,
    unit_rod,
)
from rotri_exec.viz.viewer import at

PATHS, KEYPOSES, ROTRI = "paths", "keyposes", "rotri"
AXIS_COLORS = (0xe040a0, 0x30b030, 0x3050e0)  # x, y, z
ROTRI_EDGES = {"left_right": (0, 1), "left_object": (0, 2), "right_object": (1, 2)}
ROTRI_VERTICES = ("left", "right", "object")
_LABEL_ROTATION = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])  # R_x(+90 deg)


def _positions(x: np.ndarray, field: str) -> np.ndarray:
    x = np.asarray(x, float)
    if x.ndim != 3 or x.shape[1] != 2 or x.shape[2] not in (3, 7):
        raise ShapeError(field, "[T, 2, 7] or [T, 2, 3]", x.shape)
    return x[..., :3]


def show_paths(vis: meshcat.Visualizer, proposed: np.ndarray | None = None, executed: np.ndarray | None = None,
               radius: float = 0.004, prefix: str = PATHS) -> list[str]:
    """Draw TCP paths as tubes.

    Args:
        proposed: [T, 2, 7] (or [T, 2, 3]) proposed TCP poses (left, right), world frame.
        executed: [N, 2, 7] (or [N, 2, 3]) executed TCP poses.
        radius: executed tube radius [m] (proposed: beads of 1.5 x, line of 0.5 x).

    Returns:
        The tree paths drawn.
    """
    drawn = []
    for kind, traj in (("proposed", proposed), ("executed", executed)):
        if traj is None:
            continue
        P = _positions(traj, kind)
        for a, arm in enumerate(ARMS):
            path = f"{prefix}/{kind}/{arm}"
            pts = P[:, a] if len(P) > 1 else np.vstack([P[0, a], P[0, a]])
            geom = tube_mesh(pts, radius) if kind == "executed" else beads_mesh(pts, 1.5 * radius, 0.5 * radius)
            at(vis, path).set_object(geom, material(COLORS[kind]))
            drawn.append(path)
    return drawn


def show_keyposes(vis: meshcat.Visualizer, keyposes: np.ndarray, size: float = 0.05,
                  labels: list[str] | None = None, prefix: str = KEYPOSES) -> list[str]:
    """Draw keyposes as small frames with their index.

    Args:
        keyposes: [K, 2, 7] TCP poses (left, right) of each keypose.
        size: axis length [m].
        labels: K strings to print (default: the keypose index k).

    Returns:
        The ``/keyposes/<k>`` paths drawn.
    """
    kp = np.asarray(keyposes, float)
    if kp.ndim != 3 or kp.shape[1:] != (2, 7):
        raise ShapeError("keyposes", "[K, 2, 7]", kp.shape)
    at(vis, prefix).delete()
    drawn = []
    for k in range(len(kp)):
        base = f"{prefix}/{k}"
        for a, arm in enumerate(ARMS):
            node = at(vis, f"{base}/{arm}")
            for axis, color in enumerate(AXIS_COLORS):
                end = np.zeros(3)
                end[axis] = size
                node["xyz"[axis]].set_object(tube_mesh(np.stack([np.zeros(3), end]), 0.1 * size / 2),
                                              material(color))
            node.set_transform(pose_to_matrix(kp[k, a]))
        text = str(k) if labels is None else str(labels[k])
        tex, aspect = label_texture(text)
        h = 0.8 * size
        for a, arm in enumerate(ARMS):
            label = at(vis, f"{base}/labels/{arm}")
            label.set_object(mg.Box([0.002, h, aspect * h]), mg.MeshBasicMaterial(map=tex))
            T = _LABEL_ROTATION.copy()  # three.js maps a box's +x face with its v along y
            T[:3, 3] = kp[k, a, :3] + [0.0, 0.0, 1.2 * size]
            label.set_transform(T)
        drawn.append(base)
    return drawn


def _svd_map(left: np.ndarray, right: np.ndarray, obj: np.ndarray):
    """U, s, Vt with M = U diag(s) Vt = [right-left, obj-left, n]: the unit triangle's map.

    n is the unit normal a x b / |a x b| scaled to 1 mm, so det(M) > 0 and U, Vt can both
    be proper rotations with s > 0. A degenerate (collinear) triangle gets tiny s.
    """
    a, b = right - left, obj - left
    n = np.cross(a, b)
    if np.linalg.norm(n) < 1e-12:
        n = np.cross(a, [0.0, 0.0, 1.0]) if np.linalg.norm(np.cross(a, [0.0, 0.0, 1.0])) > 1e-12 else np.array([0, 1.0, 0])
    n = 1e-3 * n / np.linalg.norm(n)
    U, s, Vt = np.linalg.svd(np.stack([a, b, n], axis=1))
    if np.linalg.det(U) < 0:  # then det(Vt) < 0 too (det M >= 0): flip both
        U[:, -1] *= -1
        Vt[-1] *= -1
    return U, np.maximum(s, 1e-9), Vt


def rotri_placements(left: np.ndarray, right: np.ndarray, obj: np.ndarray, prefix: str = ROTRI) -> Placements:
    """Placements of the RoTri nodes for TCP / object positions (or [7] poses) [m]."""
    pts = [np.asarray(x, float)[:3] for x in (left, right, obj)]
    U, s, Vt = _svd_map(*pts)
    T = np.eye(4)
    T[:3, :3] = U
    T[:3, 3] = pts[0]
    R = np.eye(4)
    R[:3, :3] = Vt
    out: Placements = {f"{prefix}/triangle": (T, s), f"{prefix}/triangle/face": R}
    for name, (i, j) in ROTRI_EDGES.items():
        out[f"{prefix}/edges/{name}"] = segment_matrix(pts[i], pts[j])
    for name, p in zip(ROTRI_VERTICES, pts):
        V = np.eye(4)
        V[:3, 3] = p
        out[f"{prefix}/vertices/{name}"] = V
    return out


def show_rotri_triangle(vis: meshcat.Visualizer, left: np.ndarray, right: np.ndarray, obj: np.ndarray,
                        prefix: str = ROTRI) -> Placements:
    """Draw the RoTri triangle (left TCP, right TCP, object) at one step.

    Args:
        left, right, obj: world positions [3] or poses [7] [m].

    Returns:
        The placements that were set (what :func:`rotri_placements` computes).
    """
    at(vis, prefix).delete()
    unit = mg.TriangularMeshGeometry(np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]]), np.array([[0, 1, 2]]))
    at(vis, f"{prefix}/triangle/face").set_object(unit, material(COLORS["rotri"], opacity=0.35))
    for name in ROTRI_EDGES:
        at(vis, f"{prefix}/edges/{name}").set_object(unit_rod(0.004), material(COLORS["rotri"]))
    for name in ROTRI_VERTICES:
        at(vis, f"{prefix}/vertices/{name}").set_object(mg.Sphere(0.012), material(COLORS["rotri"]))
    placements = rotri_placements(left, right, obj, prefix)
    apply_placements(vis, placements)
    return placements
