"""Proximity with scene objects: the robot's batched source plus free and held objects.

Free objects are checked with Coal directly against the robot geometry (exact, only
the pairs a bound cannot rule out); held objects go through the checks'
``CollisionWorld`` so that its grasp semantics apply (no pairs with the holding
gripper), and only where a bounding-sphere bound says they may be close.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rotri_exec.geometry.convert import coal_shape, transform
from rotri_exec.model import DualArmModel
from rotri_exec.projection.proximity import Proximity, RobotProximity


class HybridProximity:
    """Robot pairs from :class:`RobotProximity` (batched); robot against free scene objects
    with Coal directly (the object's own shape, pairs that a broadphase cannot rule out);
    pairs with held objects from the checks' ``CollisionWorld`` (its grasp semantics),
    called only where a bounding-sphere bound says one may be close.

    Args:
        robot: the batched robot source; world: a CollisionWorld of the scene.
        scene: the scene (object shapes and poses at rest).
    """

    def __init__(self, robot: RobotProximity, world, scene):

        from rotri_exec.spatial import pose_to_matrix

        self.robot = robot
        self.world = world
        self.arm_kinematics = robot.arm_kinematics
        self.object_names = frozenset(o.name for o in scene.objects)
        self._objects = []  # (name, coal shape, 4x4 pose, half extents | None, bounding radius)
        for o in scene.objects:
            shape = coal_shape(o.shape)
            half = 0.5 * np.asarray(o.shape.size, float) if o.shape.type == "box" else None
            self._objects.append((o.name, shape, pose_to_matrix(o.pose), half, float(o.shape.bounding_radius)))
        gm = robot.model.geom_model
        self._robot_geoms = [k for k, g in enumerate(gm.geometryObjects) if robot._frames[k] is not None]
        links = [robot.model.link_of(k) for k in range(len(gm.geometryObjects))]
        holding = ("link6", "gripper_body", "finger1", "finger2")
        self._holding_geoms = {arm: np.array([robot.model.arm_of(l) == arm and l.split("_", 1)[1] in holding
                                              for l in links]) for arm in ("left", "right")}
        self._moving = np.array([f is not None for f in robot._frames])
        self._radius_of = {o.name: float(o.shape.bounding_radius) for o in scene.objects}
        self._rest = {o.name: o.pose[:3].copy() for o in scene.objects}
        self._table_z = robot.model.table_top_z
        self._approach_depth = float(world.cfg.grasp_approach_depth)

    def segment_motion(self, Q: np.ndarray) -> np.ndarray:
        # held objects move with a TCP: their extent is added to the robot's bound
        extra = 2.0 * max((o[4] for o in self._objects), default=0.0)
        dq = np.abs(np.diff(np.atleast_2d(Q), axis=0))
        rot = np.maximum(dq[:, :6].sum(1), dq[:, 6:].sum(1))
        return self.robot.segment_motion(Q) + extra * rot

    @staticmethod
    def _holds(h) -> bool:
        return bool(h) and any(h.get(a) is not None for a in ("left", "right"))

    def _free_pairs(self, q: np.ndarray, c: np.ndarray, held_names: set, threshold: float,
                    approach: dict | None = None) -> list[Proximity]:
        """Robot geometry against free objects at one configuration (c: [G, 3] centres);
        ``approach``: arm -> the object it is about to grasp (its hand's pairs with that
        object carry the allowed touch depth)."""
        import coal

        rp = self.robot
        touch = {}  # object -> [G] hand geometry allowed to touch it
        for arm, name in (approach or {}).items():
            touch[name] = touch.get(name, np.zeros(len(self._moving), bool)) | self._holding_geoms[arm]
        out, placed = [], False
        for name, shape, M, half, radius in self._objects:
            if name in held_names:
                continue
            if half is not None:
                loc = (c - M[:3, 3]) @ M[:3, :3]
                lb = np.linalg.norm(np.maximum(np.abs(loc) - half, 0.0), axis=1) - rp._radius
            else:
                lb = np.linalg.norm(c - M[:3, 3], axis=1) - rp._radius - radius
            for g in self._robot_geoms:
                if lb[g] >= threshold:
                    continue
                if not placed:
                    m = rp.model
                    pin.forwardKinematics(m.model, rp.data, q)
                    pin.updateGeometryPlacements(m.model, rp.data, m.geom_model, rp.geom_data)
                    placed = True
                Tg = rp.geom_data.oMg[int(g)]
                req, res = coal.DistanceRequest(), coal.DistanceResult()
                req.enable_signed_distance = True
                d = coal.distance(rp.model.geom_model.geometryObjects[int(g)].geometry,
                                  transform(Tg.homogeneous), shape,
                                  transform(M), req, res)
                if d < threshold:
                    pa, pb = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
                    allow = self._approach_depth if name in touch and touch[name][g] else 0.0
                    out.append(Proximity(rp._names[g], name, rp._frames[g], None, float(d), pa, pb,
                                         np.array(res.normal), allow))
        return out

    def _held_may_be_close(self, q: np.ndarray, c: np.ndarray, h: dict, threshold: float) -> bool:
        """Bounding-sphere bound of a held object against the robot (less the holding
        gripper), the table and the other objects."""
        rg = self.robot._radius
        for a, arm in enumerate(("left", "right")):
            if h.get(arm) is None:
                continue
            name, T_tcp_obj = h[arm]
            tcp = self.arm_kinematics[a].fk(q[None, 6 * a:6 * a + 6])[0]
            centre = (tcp @ np.asarray(T_tcp_obj, float))[:3, 3]
            r = self._radius_of[name]
            skip = np.zeros(len(rg), bool)
            for arm2 in ("left", "right"):
                if h.get(arm2) is not None and h[arm2][0] == name:
                    skip |= self._holding_geoms[arm2]
            sel = self._moving & ~skip
            if np.any(np.linalg.norm(c[sel] - centre, axis=1) - rg[sel] - r < threshold):
                return True
            if centre[2] - r - self._table_z < threshold:
                return True
            for other, p in self._rest.items():
                if other != name and np.linalg.norm(p - centre) - r - self._radius_of[other] < threshold:
                    return True
        return False

    def nearest_pairs_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf):
        Q = np.atleast_2d(np.asarray(Q, float))
        out = self.robot.nearest_pairs_batch(Q, None, threshold)
        if not self._objects:
            return out
        C = self.robot.centers(Q)
        for n in range(len(Q)):
            h = None if held is None else held[n]
            held_names = {h[a][0] for a in ("left", "right") if h and h.get(a) is not None}
            carried = (h or {}).get("carried") or None
            approach = (h or {}).get("approach") or None
            moving = held_names | set(carried or ())
            extra = self._free_pairs(Q[n], C[n], moving, threshold, approach)
            if moving and (carried or self._held_may_be_close(Q[n], C[n], h, threshold)):
                # held and carried objects: the checks' semantics (no pairs with the holding
                # fingers, a rider placed on its carrier, the approaching hand's allowed touch)
                extra += [p for p in self.world.nearest_pairs(Q[n], held=h, threshold=threshold, carried=carried,
                                                              approach=approach)
                          if p.name_a in moving or p.name_b in moving]
            if extra:
                out[n] = sorted(out[n] + extra, key=lambda p: p.distance)
        return out

    def nearest_pairs(self, q: np.ndarray, held=None, threshold: float = np.inf):
        return self.nearest_pairs_batch(np.asarray(q, float)[None], None if held is None else [held], threshold)[0]

    def min_distances_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> np.ndarray:
        return np.array([min((p.distance for p in ps), default=float(threshold))
                         for ps in self.nearest_pairs_batch(Q, held, threshold)])


def make_proximity(model: DualArmModel, scene=None, check_config=None, robot: RobotProximity | None = None):
    """RobotProximity without scene objects; with them (and the checks installed) a
    HybridProximity over the checks' CollisionWorld."""
    robot = robot or RobotProximity(model)
    if scene is not None and scene.objects:
        try:
            from rotri_exec.checks import CheckConfig
            from rotri_exec.geometry.world import CollisionWorld
        except ImportError:
            return robot
        return HybridProximity(robot, CollisionWorld(model, scene, check_config or CheckConfig()), scene)
    return robot
