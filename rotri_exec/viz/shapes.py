"""Meshcat geometry for the project's primitives: capsules, boxes, tubes, frames, labels.

three.js has no capsule and draws lines one pixel wide, so capsules are triangle meshes
(a cylinder with two hemispherical caps, along z as ``coal.Capsule``) and paths are thin
tubes. Colours are RGB integers; red and orange are reserved for collisions and near
misses (see :data:`COLORS`) so that a highlighted pair stands out in a screenshot.
"""

from __future__ import annotations

import io

import coal
import meshcat.geometry as mg
import numpy as np

from rotri_exec.exceptions import InvalidInput
from rotri_exec.types import Shape

COLORS = {
    "left": 0x6f8fbf,  # left arm capsules: steel blue
    "right": 0x7fa77f,  # right arm capsules: sage green
    "gripper": 0x505860,
    "table": 0xb89b72,
    "object": 0xd8c84a,  # scene objects: yellow
    "held": 0xe0d040,
    "proposed": 0x3050ff,  # proposed TCP paths: blue
    "executed": 0x10b040,  # executed TCP paths: green
    "keypose": 0x202020,
    "rotri": 0x9040c0,  # RoTri triangle: purple
    "collision": 0xff0000,  # red: colliding pairs only
    "near_miss": 0xff8c00,  # orange: near misses only
    "witness_line": 0xffffff,
}


def material(color: int, opacity: float = 1.0, **kw) -> mg.MeshPhongMaterial:
    return mg.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0, **kw)


def flat_material(color: int, opacity: float = 1.0) -> mg.MeshBasicMaterial:
    """Unlit: the colour renders exactly (used for highlights so that they read as red)."""
    return mg.MeshBasicMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)


def ring_faces(rings: int, sides: int) -> np.ndarray:
    """[2 (rings - 1) sides, 3] triangles joining ``rings`` consecutive rings of ``sides``
    vertices each (ring i's vertices at i * sides .. i * sides + sides - 1), two per quad."""
    faces = []
    for i in range(rings - 1):
        a, b = i * sides, (i + 1) * sides
        for k in range(sides):
            k1 = (k + 1) % sides
            faces.append([a + k, a + k1, b + k1])
            faces.append([a + k, b + k1, b + k])
    return np.array(faces)


def capsule_mesh(radius: float, length: float, sides: int = 20, rings: int = 6) -> mg.TriangularMeshGeometry:
    """A capsule along z, centred at the origin: segment ``length`` [m], ``radius`` [m]."""
    if radius <= 0 or length < 0:
        raise InvalidInput("capsule", f"radius must be > 0 and length >= 0. Got {radius}, {length}")
    th = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    # latitude rings from the bottom pole to the top pole; the equator is duplicated at +-L/2
    phi = np.concatenate([np.linspace(-np.pi / 2, 0.0, rings + 1), np.linspace(0.0, np.pi / 2, rings + 1)])
    zoff = np.concatenate([np.full(rings + 1, -0.5 * length), np.full(rings + 1, 0.5 * length)])
    verts = []
    for p, z0 in zip(phi, zoff):
        r = radius * np.cos(p)
        verts.append(np.stack([r * np.cos(th), r * np.sin(th), np.full(sides, z0 + radius * np.sin(p))], -1))
    V = np.concatenate(verts)
    return mg.TriangularMeshGeometry(V, ring_faces(len(phi), sides))


def tube_mesh(points: np.ndarray, radius: float, sides: int = 6) -> mg.TriangularMeshGeometry:
    """A tube of ``radius`` [m] through ``points`` [N, 3] (N >= 2), for visible path lines."""
    P = np.asarray(points, float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2:
        raise InvalidInput("points", f"expected [N >= 2, 3], got {P.shape}")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-9])
    P = P[keep]
    if len(P) < 2:
        P = np.vstack([P[0], P[0] + [0.0, 0.0, 1e-4]])
    tang = np.gradient(P, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    # parallel-transported normal (no twist)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(tang[0], ref)
    n /= np.linalg.norm(n)
    normals = []
    for t in tang:
        n = n - np.dot(n, t) * t
        nn = np.linalg.norm(n)
        n = n / nn if nn > 1e-9 else np.cross(t, ref) / np.linalg.norm(np.cross(t, ref))
        normals.append(n)
    N = np.array(normals)
    B = np.cross(tang, N)
    th = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.cos(th)[None, :, None] * N[:, None] + np.sin(th)[None, :, None] * B[:, None]
    V = (P[:, None] + radius * ring).reshape(-1, 3)
    return mg.TriangularMeshGeometry(V, ring_faces(len(P), sides))


def merge_meshes(meshes: list[mg.TriangularMeshGeometry]) -> mg.TriangularMeshGeometry:
    """One triangle mesh of several (one scene node, one draw call)."""
    V, F, n = [], [], 0
    for m in meshes:
        V.append(m.vertices)
        F.append(m.faces + n)
        n += len(m.vertices)
    return mg.TriangularMeshGeometry(np.concatenate(V), np.concatenate(F))


def beads_mesh(points: np.ndarray, radius: float, line_radius: float = 0.0) -> mg.TriangularMeshGeometry:
    """Small spheres at ``points`` [N, 3] (waypoints), joined by a tube of ``line_radius`` if > 0."""
    P = np.asarray(points, float)
    ball = capsule_mesh(radius, 0.0, sides=8, rings=3)
    meshes = [mg.TriangularMeshGeometry(ball.vertices + p.astype(np.float32), ball.faces) for p in P]
    if line_radius > 0 and len(P) > 1:
        meshes.append(tube_mesh(P, line_radius))
    return merge_meshes(meshes)


def unit_rod(radius: float, sides: int = 8) -> mg.TriangularMeshGeometry:
    """A rod from the origin to (1, 0, 0): scaled along x to a segment's length."""
    return tube_mesh(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), radius, sides)


def segment_matrix(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transform (4x4, rotation + translation) and scale [3] that map :func:`unit_rod` onto a->b.

    The scale applies along the rod only (x), so the radius stays as built.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    L = float(np.linalg.norm(d))
    x = d / L if L > 1e-12 else np.array([1.0, 0.0, 0.0])
    ref = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(ref, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = a
    return T, np.array([max(L, 1e-6), 1.0, 1.0])


def coal_geometry(geom, inflate: float = 0.0) -> tuple[mg.Geometry, np.ndarray]:
    """Meshcat geometry for a coal shape, plus the 4x4 offset from the shape frame.

    Args:
        geom: ``coal.Capsule``, ``coal.Box``, ``coal.Sphere`` or ``coal.Cylinder``.
        inflate: grow the shape by this much on every side [m] (highlight overlays).
    """
    I4 = np.eye(4)
    if isinstance(geom, coal.Capsule):
        return capsule_mesh(geom.radius + inflate, 2.0 * geom.halfLength), I4
    if isinstance(geom, coal.Box):
        return mg.Box((2.0 * np.asarray(geom.halfSide) + 2.0 * inflate).tolist()), I4
    if isinstance(geom, coal.Sphere):
        return mg.Sphere(geom.radius + inflate), I4
    if isinstance(geom, coal.Cylinder):
        return mg.Cylinder(2.0 * (geom.halfLength + inflate), geom.radius + inflate), _Y_TO_Z
    raise InvalidInput("geometry", f"no meshcat drawing for {type(geom).__name__}")


# three.js cylinders run along y; coal's and the scene format's along z
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def shape_geometry(shape: Shape, inflate: float = 0.0) -> tuple[mg.Geometry, np.ndarray]:
    """Meshcat geometry for a scene :class:`~rotri_exec.types.Shape` and its offset."""
    if shape.type == "box":
        return mg.Box([s + 2.0 * inflate for s in shape.size]), np.eye(4)
    if shape.type == "cylinder":
        r, length = shape.size
        return mg.Cylinder(length + 2.0 * inflate, r + inflate), _Y_TO_Z
    return mg.Sphere(shape.size[0] + inflate), np.eye(4)


def label_texture(text: str, px: int = 64) -> mg.ImageTexture:
    """A PNG texture with ``text`` in black on white (keypose indices)."""
    # optional: Pillow (installed with matplotlib); only the keypose labels need it
    from PIL import Image, ImageDraw, ImageFont

    w = max(2, len(text)) * px // 2 + px // 4
    img = Image.new("RGB", (w, px), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    try:
        font = ImageFont.load_default(size=int(0.8 * px))
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    box = draw.textbbox((0, 0), text, font=font)
    draw.text(((w - (box[2] - box[0])) / 2 - box[0], (px - (box[3] - box[1])) / 2 - box[1]), text,
              fill=(0, 0, 0), font=font)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return mg.ImageTexture(image=mg.PngImage(buf.getvalue())), w / px
