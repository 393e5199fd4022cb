"""RGB-D and segmentation by ray casting against primitives (vectorised numpy).

The scene is a flat list of :class:`Primitive` (box, sphere, cylinder, capsule with a
world pose): the task's bodies, the table and the robot's own collision geometry
(capsules and gripper boxes, placed by Pinocchio at the configuration). Each pixel's
ray is intersected with every primitive whose bounding sphere it passes; the nearest
hit gives depth (along the optical axis, metres, 0 = no hit), the segmentation id and a
head-light shaded colour. Point clouds are the back-projected depth pixels of all
cameras, in the world frame, cropped to the workspace.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from rotri_exec.exceptions import ConfigError
from rotri_exec.model import TABLE, DualArmModel
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.tasks.camera import Camera

BOX, SPHERE, CYLINDER, CAPSULE = 0, 1, 2, 3
BACKGROUND, TABLE_ID, LEFT_ARM_ID, RIGHT_ARM_ID, FIRST_OBJECT_ID = 0, 1, 2, 3, 4
EPS = 1e-9


@dataclass(frozen=True)
class Primitive:
    kind: int  # BOX, SPHERE, CYLINDER, CAPSULE
    T: np.ndarray  # [4, 4] world placement (z: cylinder / capsule axis)
    params: tuple  # box: half extents (3); sphere: (r,); cylinder / capsule: (r, half length)
    seg: int  # segmentation id
    color: tuple  # RGB in [0, 1]

    @property
    def radius(self) -> float:
        if self.kind == BOX:
            return float(np.linalg.norm(self.params))
        if self.kind == SPHERE:
            return self.params[0]
        if self.kind == CYLINDER:
            return float(np.hypot(*self.params))
        return self.params[0] + self.params[1]


def shape_primitive(shape, T: np.ndarray, seg: int, color) -> Primitive:
    if shape.type == "box":
        return Primitive(BOX, T, tuple(0.5 * np.asarray(shape.size)), seg, tuple(color))
    if shape.type == "sphere":
        return Primitive(SPHERE, T, (shape.size[0],), seg, tuple(color))
    return Primitive(CYLINDER, T, (shape.size[0], 0.5 * shape.size[1]), seg, tuple(color))


# ---- ray / primitive intersections in the primitive's frame -------------------------
def _box(o, d, h):
    # slabs per axis, written out on columns (numpy reductions over a size-3 axis are slow)
    t_near, t_far, axis = None, None, None
    for k in range(3):
        dk = d[:, k]
        dk = np.where(np.abs(dk) < EPS, EPS, dk)
        t1, t2 = (-h[k] - o[:, k]) / dk, (h[k] - o[:, k]) / dk
        tn, tf = np.minimum(t1, t2), np.maximum(t1, t2)
        if t_near is None:
            t_near, t_far, axis = tn, tf, np.zeros(len(o), np.int64)
        else:
            bigger = tn > t_near
            t_near = np.where(bigger, tn, t_near)
            axis = np.where(bigger, k, axis)
            t_far = np.minimum(t_far, tf)
    hit = (t_far >= t_near) & (t_near > EPS)
    n = np.zeros_like(o)
    rows = np.arange(len(o))
    n[rows, axis] = -np.sign(d[rows, axis])
    return np.where(hit, t_near, np.inf), n


def _sphere(o, d, r, c=None):
    oc = o if c is None else o - c
    b = oc[:, 0] * d[:, 0] + oc[:, 1] * d[:, 1] + oc[:, 2] * d[:, 2]
    disc = b * b - (oc[:, 0] ** 2 + oc[:, 1] ** 2 + oc[:, 2] ** 2 - r * r)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    ok = (disc >= 0) & (t > EPS)
    n = (oc + t[:, None] * d) / r
    return np.where(ok, t, np.inf), n


def _side(o, d, r, h):
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1]
    c = o[:, 0] ** 2 + o[:, 1] ** 2 - r * r
    disc = b * b - a * c
    a = np.maximum(a, EPS)
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    z = o[:, 2] + t * d[:, 2]
    ok = (disc >= 0) & (t > EPS) & (np.abs(z) <= h)
    p = o + t[:, None] * d
    n = np.stack([p[:, 0] / r, p[:, 1] / r, np.zeros(len(o))], 1)
    return np.where(ok, t, np.inf), n


def _cylinder(o, d, r, h):
    t, n = _side(o, d, r, h)
    dz = np.where(np.abs(d[:, 2]) < EPS, EPS, d[:, 2])
    for s in (1.0, -1.0):
        tc = (s * h - o[:, 2]) / dz
        p = o + tc[:, None] * d
        ok = (tc > EPS) & (p[:, 0] ** 2 + p[:, 1] ** 2 <= r * r) & (tc < t)
        t = np.where(ok, tc, t)
        n[ok] = (0.0, 0.0, s)
    return t, n


def _capsule(o, d, r, h):
    t, n = _side(o, d, r, h)
    for s in (1.0, -1.0):
        ts, ns = _sphere(o, d, r, np.array([0.0, 0.0, s * h]))
        better = ts < t
        t = np.where(better, ts, t)
        n[better] = ns[better]
    return t, n


def intersect(prim: Primitive, origin: np.ndarray, dirs: np.ndarray):
    """Ray hits with one primitive: origin [3], dirs [N, 3] (unit, world) -> t [N], normal [N, 3]."""
    R, p = prim.T[:3, :3], prim.T[:3, 3]
    o = np.broadcast_to((origin - p) @ R, dirs.shape)
    d = dirs @ R
    if prim.kind == BOX:
        t, n = _box(o, d, prim.params)
    elif prim.kind == SPHERE:
        t, n = _sphere(o, d, prim.params[0])
    elif prim.kind == CYLINDER:
        t, n = _cylinder(o, d, *prim.params)
    else:
        t, n = _capsule(o, d, *prim.params)
    return t, n @ R.T


@dataclass
class Frame:
    """One camera image: rgb [H, W, 3] uint8, depth [H, W] float32 [m] (0 = none), seg [H, W] uint8."""

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    cam_to_world: np.ndarray  # [4, 4]


_RAYS: dict = {}
BLOCK = 8  # [px] side of the pixel blocks used for culling


def _camera_rays(camera: Camera):
    """Rays [N, 3] (camera frame) and the culling blocks: unit centre directions [B, 3],
    half-angles [B] covering every ray of the block, the block of every pixel [N]."""
    key = (camera.width, camera.height, camera.fov_y)
    if key not in _RAYS:
        d = camera.pixel_rays()
        H, W = camera.height, camera.width
        v, u = np.divmod(np.arange(H * W), W)
        block = (v // BLOCK) * ((W + BLOCK - 1) // BLOCK) + u // BLOCK
        order = np.argsort(block, kind="stable")
        _, starts = np.unique(block[order], return_index=True)
        groups = np.split(order, starts[1:])
        centres = np.stack([d[g].mean(0) for g in groups])
        centres /= np.linalg.norm(centres, axis=1, keepdims=True)
        half = np.array([np.arccos(np.clip(d[g] @ c, -1.0, 1.0)).max() for g, c in zip(groups, centres)])
        block_of_pixel = np.empty(H * W, np.int64)
        for k, g in enumerate(groups):
            block_of_pixel[g] = k
        _RAYS[key] = (d, centres, half + 1e-6, block_of_pixel)
    return _RAYS[key]


def render(camera: Camera, cam_to_world: np.ndarray, prims: list[Primitive], far: float = 5.0) -> Frame:
    """Ray cast one image of the primitives.

    Culling: a primitive is intersected only with the rays of the 8 x 8 pixel blocks whose
    cone meets its bounding sphere, and of those only with the rays that pass the sphere;
    primitives are visited nearest first, so that a ray that already hit something closer
    than a primitive's sphere skips it.
    """
    dirs_c, block_dirs, block_half, block_of_pixel = _camera_rays(camera)
    R, o = cam_to_world[:3, :3], cam_to_world[:3, 3]
    dirs = dirs_c @ R.T
    bdirs = block_dirs @ R.T
    N = len(dirs)
    best = np.full(N, np.inf)
    seg = np.zeros(N, np.uint8)
    color = np.zeros((N, 3))
    normal = np.zeros((N, 3))
    if prims:
        C = np.stack([p.T[:3, 3] for p in prims]) - o  # [P, 3]
        rad = np.array([p.radius for p in prims])
        dist = np.linalg.norm(C, axis=1)
        for i in np.argsort(dist - rad):
            prim, c, r, dc = prims[i], C[i], rad[i], dist[i]
            if dc <= r * 1.001:
                rays = np.arange(N)
            else:
                alpha = np.arcsin(r / dc)
                ang = np.arccos(np.clip(bdirs @ (c / dc), -1.0, 1.0))
                sel = ang <= block_half + alpha
                if not sel.any():
                    continue
                rays = np.flatnonzero(sel[block_of_pixel]) if not sel.all() else np.arange(N)
            tc = dirs[rays] @ c
            keep = (dc * dc - tc * tc <= r * r) & (tc + r > camera.near) & (tc - r < best[rays])
            cand = rays[keep]
            if len(cand) == 0:
                continue
            t, n = intersect(prim, o, dirs[cand])
            closer = (t < best[cand]) & (t > camera.near)
            idx = cand[closer]
            best[idx] = t[closer]
            seg[idx] = prim.seg
            color[idx] = prim.color
            normal[idx] = n[closer]
    hit = np.isfinite(best) & (best < far)
    shade = 0.35 + 0.65 * np.abs(normal[:, 0] * dirs[:, 0] + normal[:, 1] * dirs[:, 1] + normal[:, 2] * dirs[:, 2])
    rgb = np.where(hit[:, None], np.clip(color * shade[:, None], 0, 1), 0.0)
    depth = np.where(hit, best * dirs_c[:, 2], 0.0)
    seg = np.where(hit, seg, BACKGROUND).astype(np.uint8)
    H, W = camera.height, camera.width
    return Frame((255 * rgb).round().astype(np.uint8).reshape(H, W, 3), depth.astype(np.float32).reshape(H, W),
                 seg.reshape(H, W), cam_to_world)


class SceneRenderer:
    """Builds the primitive list of a task scene at a robot configuration and renders cameras.

    Args:
        model: the dual-arm model (robot geometry and table).
        object_names: scene object (part) names; their segmentation ids are
            ``FIRST_OBJECT_ID + index`` in sorted order.
    """

    ROBOT_COLOR = (0.82, 0.82, 0.85)
    GRIPPER_COLOR = (0.25, 0.25, 0.28)
    TABLE_COLOR = (0.76, 0.72, 0.64)

    def __init__(self, model: DualArmModel, object_names):
        self.model = model
        self.data = model.model.createData()
        self.gdata = pin.GeometryData(model.geom_model)
        names = sorted(object_names)
        if len(names) + FIRST_OBJECT_ID > 255:
            raise ConfigError(f"at most {255 - FIRST_OBJECT_ID} objects can be segmented. Got {len(names)}")
        self.seg_ids = {n: FIRST_OBJECT_ID + i for i, n in enumerate(names)}
        self._robot = []
        for i, g in enumerate(model.geom_model.geometryObjects):
            link = model.link_of(i)
            geom = g.geometry
            if link == TABLE:
                seg, col = TABLE_ID, self.TABLE_COLOR
            else:
                seg = LEFT_ARM_ID if model.arm_of(link) == "left" else RIGHT_ARM_ID
                col = self.GRIPPER_COLOR if "finger" in link or "gripper" in link else self.ROBOT_COLOR
            if isinstance(geom, coal.Capsule):
                kind, params = CAPSULE, (geom.radius, geom.halfLength)
            elif isinstance(geom, coal.Box):
                kind, params = BOX, tuple(np.asarray(geom.halfSide, float))
            elif isinstance(geom, coal.Sphere):
                kind, params = SPHERE, (geom.radius,)
            elif isinstance(geom, coal.Cylinder):
                kind, params = CYLINDER, (geom.radius, geom.halfLength)
            else:
                raise ConfigError(f"cannot render geometry {g.name!r} of type {type(geom).__name__}")
            self._robot.append((i, kind, params, seg, col))

    def labels(self) -> dict[int, str]:
        out = {BACKGROUND: "background", TABLE_ID: "table", LEFT_ARM_ID: "left_arm", RIGHT_ARM_ID: "right_arm"}
        out.update({v: k for k, v in self.seg_ids.items()})
        return out

    def labels_json(self) -> str:
        return json.dumps({str(k): v for k, v in sorted(self.labels().items())})

    def primitives(self, q: np.ndarray, parts) -> list[Primitive]:
        """Robot at q [12] + the table + parts: iterable of (name, Shape, pose [7], color)."""
        pin.forwardKinematics(self.model.model, self.data, np.asarray(q, float))
        pin.updateGeometryPlacements(self.model.model, self.data, self.model.geom_model, self.gdata)
        prims = [Primitive(kind, self.gdata.oMg[i].homogeneous.copy(), params, seg, col)
                 for i, kind, params, seg, col in self._robot]
        for name, shape, pose, color in parts:
            prims.append(shape_primitive(shape, pose_to_matrix(pose), self.seg_ids[name], color))
        return prims

    def render_all(self, cameras, q: np.ndarray, tcp: np.ndarray, parts) -> dict[str, Frame]:
        prims = self.primitives(q, list(parts))
        return {c.name: render(c, c.cam_to_world(tcp), prims) for c in cameras}


def depth_to_points(camera: Camera, depth: np.ndarray, cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image: (world points [M, 3], flat pixel indices [M]) of valid pixels."""
    K = camera.K
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    z = depth.reshape(-1).astype(float)
    valid = np.flatnonzero(z > 0)
    x = (u.reshape(-1)[valid] + 0.5 - K[0, 2]) / K[0, 0] * z[valid]
    y = (v.reshape(-1)[valid] + 0.5 - K[1, 2]) / K[1, 1] * z[valid]
    pc = np.stack([x, y, z[valid]], 1)
    return pc @ cam_to_world[:3, :3].T + cam_to_world[:3, 3], valid
