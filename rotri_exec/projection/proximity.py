"""Nearest collision pairs of a configuration and the gradients of their distances.

Two sources, one interface ``nearest_pairs(q [12], held, threshold) -> list[pair]``
where each pair carries ``name_a, name_b, frame_a, frame_b, distance, point_a, point_b,
normal, allowance`` (points in the world, normal from a to b, frame = Pinocchio frame id
carrying the geometry or None for world-fixed geometry; allowance: how far the pair may
penetrate, the allowed touch of a hand on the object it is about to grasp):

* :class:`WorldProximity` wraps ``rotri_exec.checks.CollisionWorld`` (robot, table, scene
  objects and held objects);
* :class:`RobotProximity` uses Pinocchio/Coal on the model's own geometry (both arms and
  the table), batched with a broadphase, when no scene is given or the checks are absent;
* :class:`~rotri_exec.projection.scene_proximity.HybridProximity` adds scene and held
  objects.

The gradient of a signed distance d (positive = free) is
``grad d = n^T (J_p(b) - J_p(a))`` with the point Jacobian
``J_p = J_lin(f) - [p - o_f]_x J_ang(f)`` (``getFrameJacobian``, LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rotri_exec.model import TABLE, DualArmModel
from rotri_exec.projection.linear import skew


@dataclass(frozen=True)
class Proximity:
    """One close pair (the same fields as ``rotri_exec.checks.PairProximity``)."""

    name_a: str
    name_b: str
    frame_a: int | None
    frame_b: int | None
    distance: float  # [m] signed, positive = free
    point_a: np.ndarray  # [3] world
    point_b: np.ndarray  # [3] world
    normal: np.ndarray  # [3] unit, from a to b
    allowance: float = 0.0  # [m] allowed penetration (a hand's touch of what it is about to grasp)


class RobotProximity:
    """Distances of the model's own collision pairs (self, inter-arm, table) via Pinocchio/Coal.

    Batched over configurations: a bounding-sphere broadphase (world-fixed boxes such as
    the table: a sphere-box bound), computed for all configurations at once with the
    numpy kinematics, skips the exact Coal distance of every pair that is certainly
    farther than the threshold; the rest go through ``pin.computeDistance``.
    """

    def __init__(self, model: DualArmModel):
        import coal

        from rotri_exec.kinematics import ArmKinematics

        self.model = model
        self.data = model.model.createData()
        self.geom_data = pin.GeometryData(model.geom_model)
        gm = model.geom_model
        objs = gm.geometryObjects
        self._pairs = np.array([(cp.first, cp.second) for cp in gm.collisionPairs], int).reshape(-1, 2)
        self._names = [g.name for g in objs]
        self._frames = [None if g.name == TABLE else int(g.parentFrame) for g in objs]
        self._joint = np.array([int(g.parentJoint) for g in objs])
        self._local = np.array([g.placement.translation for g in objs])  # [G, 3] in the joint frame
        radius, boxes = [], []
        for k, g in enumerate(objs):
            geo = g.geometry
            if isinstance(geo, coal.Capsule):
                radius.append(geo.radius + geo.halfLength)
            elif isinstance(geo, coal.Box):
                radius.append(float(np.linalg.norm(geo.halfSide)))
            else:
                radius.append(np.inf)
            if g.parentJoint == 0 and isinstance(geo, coal.Box):
                boxes.append((k, g.placement.homogeneous, np.array(geo.halfSide)))
        self._radius = np.array(radius)
        self._boxes = boxes
        i, j = self._pairs[:, 0], self._pairs[:, 1]
        self._radius_sum = self._radius[i] + self._radius[j]
        self._box_pairs = []  # (pair indices, the other geometry, box placement, half sides)
        for k, M, half in boxes:
            for col, oth in ((i, j), (j, i)):
                sel = np.flatnonzero(col == k)
                if len(sel):
                    self._box_pairs.append((sel, oth[sel], M, half))
        self._kin = [ArmKinematics(base=model.base_placements[a]) for a in ("left", "right")]
        self.arm_kinematics = self._kin

    def _joint_frames(self, Q: np.ndarray) -> np.ndarray:
        N = len(Q)
        frames = np.empty((N, 13, 4, 4))
        frames[:, 0] = np.eye(4)
        frames[:, 1:7] = self._kin[0].joint_frames(Q[:, :6])[0]
        frames[:, 7:13] = self._kin[1].joint_frames(Q[:, 6:])[0]
        return frames[:, self._joint]  # [N, G, 4, 4]

    def centers(self, Q: np.ndarray) -> np.ndarray:
        """[N, G, 3] world centres of every geometry object for configurations Q [N, 12]."""
        F = self._joint_frames(np.atleast_2d(Q))
        return np.matmul(F[..., :3, :3], self._local[None, :, :, None])[..., 0] + F[..., :3, 3]

    def segment_motion(self, Q: np.ndarray) -> np.ndarray:
        """[N-1] bound on the relative motion of any two robot points along each straight
        joint segment Q[t] -> Q[t+1] [m].

        Every point of a body moves by at most ``|dc| + r * theta`` between the end points
        (centre motion, bounding radius, rotation angle); along the segment it leaves the
        chord by at most ``L (sum_j |dq_j|)^2 / 8`` (second derivative of a revolute chain
        with lever L = 1 m). Two points approach by at most the sum for both.
        """
        Q = np.atleast_2d(Q)
        F = self._joint_frames(Q)
        c = np.matmul(F[..., :3, :3], self._local[None, :, :, None])[..., 0] + F[..., :3, 3]
        R = F[..., :3, :3]
        tr = np.einsum("ngij,ngij->ng", R[:-1], R[1:])  # trace(R0^T R1)
        theta = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
        moving = self._joint > 0
        body = np.linalg.norm(c[1:] - c[:-1], axis=-1) + np.where(moving, self._radius, 0.0) * theta
        dq = np.abs(np.diff(Q, axis=0))
        arc = np.maximum(dq[:, :6].sum(1), dq[:, 6:].sum(1))
        return 2.0 * (body[:, moving].max(axis=1) + 1.0 * arc ** 2 / 8.0)

    def lower_bounds(self, Q: np.ndarray) -> np.ndarray:
        """[N, P] lower bounds of the pair distances (bounding spheres; sphere-box for fixed boxes)."""
        c = self.centers(Q)
        i, j = self._pairs[:, 0], self._pairs[:, 1]
        diff = c[:, i] - c[:, j]
        lb = np.sqrt(np.einsum("npk,npk->np", diff, diff)) - self._radius_sum
        for sel, other, M, half in self._box_pairs:
            loc = (c[:, other] - M[:3, 3]) @ M[:3, :3]  # [N, S, 3]
            out = np.maximum(np.abs(loc) - half, 0.0)
            lb[:, sel] = np.sqrt(np.einsum("nsk,nsk->ns", out, out)) - self._radius[other]
        return lb

    def distances(self, q: np.ndarray, threshold: float = np.inf) -> np.ndarray:
        """[P] signed distances at q [m]: exact where below ``threshold``, else a lower bound."""
        return self._exact(np.asarray(q, float), self.lower_bounds(q)[0], threshold)

    def _exact(self, q: np.ndarray, lb: np.ndarray, threshold: float) -> np.ndarray:
        cand = np.flatnonzero(lb < threshold)
        if len(cand) == 0:
            return lb
        m = self.model
        pin.forwardKinematics(m.model, self.data, q)
        pin.updateGeometryPlacements(m.model, self.data, m.geom_model, self.geom_data)
        d = lb.copy()
        for k in cand:
            d[k] = pin.computeDistance(m.geom_model, self.geom_data, int(k)).min_distance
        return d

    def _pairs_of(self, d: np.ndarray, threshold: float) -> list[Proximity]:
        out = []
        for k in np.flatnonzero(d < threshold):
            r = self.geom_data.distanceResults[int(k)]
            i, j = self._pairs[int(k)]
            out.append(Proximity(self._names[i], self._names[j], self._frames[i], self._frames[j],
                                 float(d[k]), np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2()),
                                 np.array(r.normal)))
        return out

    def nearest_pairs(self, q: np.ndarray, held=None, threshold: float = np.inf) -> list[Proximity]:
        """Pairs closer than ``threshold`` at q [12] (``held`` is ignored: no scene objects)."""
        q = np.asarray(q, float)
        return self._pairs_of(self._exact(q, self.lower_bounds(q)[0], threshold), threshold)

    def min_distances_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> np.ndarray:
        """[N] smallest pair distance per configuration: exact below ``threshold``, else
        ``threshold`` (the broadphase proves nothing is closer)."""
        Q = np.atleast_2d(np.asarray(Q, float))
        lb = self.lower_bounds(Q)
        out = np.full(len(Q), float(threshold))
        for n in np.flatnonzero(np.any(lb < threshold, axis=1)):
            out[n] = min(float(threshold), float(self._exact(Q[n], lb[n], threshold).min()))
        return out

    def nearest_pairs_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> list[list[Proximity]]:
        """:meth:`nearest_pairs` for every row of Q [N, 12]."""
        Q = np.atleast_2d(np.asarray(Q, float))
        lb = self.lower_bounds(Q)
        close = np.any(lb < threshold, axis=1)
        return [self._pairs_of(self._exact(Q[n], lb[n], threshold), threshold) if close[n] else []
                for n in range(len(Q))]


class WorldProximity:
    """Adapter of ``rotri_exec.checks.CollisionWorld`` (scene objects, held objects)."""

    def __init__(self, world):
        self.world = world
        self.arm_kinematics = None

    def nearest_pairs(self, q: np.ndarray, held=None, threshold: float = np.inf):
        held = held or {"left": None, "right": None}
        return self.world.nearest_pairs(q, held=held, threshold=threshold, carried=held.get("carried") or None,
                                        approach=held.get("approach") or None)

    def nearest_pairs_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf):
        """``held``: None or one held dict per row of Q."""
        return [self.nearest_pairs(q, None if held is None else held[n], threshold) for n, q in enumerate(Q)]

    def min_distances_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> np.ndarray:
        return np.array([min((p.distance for p in ps), default=float(threshold))
                         for ps in self.nearest_pairs_batch(Q, held, threshold)])


def make_proximity(model: DualArmModel, scene=None, check_config=None, robot=None):
    """See :func:`rotri_exec.projection.scene_proximity.make_proximity`."""
    from rotri_exec.projection.scene_proximity import make_proximity as make

    return make(model, scene, check_config, robot)


def point_jacobian(model: pin.Model, data: pin.Data, frame: int | None, p: np.ndarray) -> np.ndarray:
    """[3, nv] Jacobian of the world point p rigidly attached to ``frame`` (zeros for None).

    ``data`` must hold joint Jacobians and frame placements of the configuration.
    """
    if frame is None:
        return np.zeros((3, model.nv))
    J = pin.getFrameJacobian(model, data, int(frame), pin.LOCAL_WORLD_ALIGNED)
    r = np.asarray(p) - data.oMf[int(frame)].translation
    return J[:3] - skew(r) @ J[3:]


def distance_gradient(model: pin.Model, data: pin.Data, pair) -> np.ndarray:
    """[nv] gradient of the pair's signed distance: n^T (J_p(b) - J_p(a))."""
    n = np.asarray(pair.normal)
    return n @ (point_jacobian(model, data, pair.frame_b, pair.point_b)
                - point_jacobian(model, data, pair.frame_a, pair.point_a))
