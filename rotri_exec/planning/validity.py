"""State validity for planning: joint limits and collisions with a margin, and the
closure of a bimanual hold (the right arm derived from the left through IK).

Everything goes through Pinocchio's C++ broadphase (``computeCollisions`` with a
dynamic AABB tree, each request's ``security_margin`` set to the pair's margin: a pair
closer than it collides), scene and held objects included as extra geometry.
"""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin

from rotri_exec.geometry.convert import coal_shape
from rotri_exec.ik import IKConfig, IKStatus, TrajectoryIK
from rotri_exec.model import DualArmModel

log = logging.getLogger(__name__)


HOLDING_LINKS = ("link6", "gripper_body", "finger1", "finger2")




def _with_objects(model: DualArmModel, scene, held, carried=None) -> tuple[pin.GeometryModel, set[int]]:
    """The model's geometry plus the scene objects (free ones fixed in the world, held ones
    on their holder's last joint, carried ones -- ``{name: (carrier, T_carrier_obj)}``, what
    rides on a held object or is attached to it -- on their carrier's) and their pairs;
    returns (geometry, object pair indices).

    Held objects get no pair with the holding arm's flange, gripper and fingers (they
    touch it); objects moving with the same holder (held or carried) get no pair with each
    other. A carried object is checked against every link, as in the feasibility checker.
    """
    from rotri_exec.spatial import pose_to_matrix

    gm = model.geom_model.copy()
    n_robot = len(gm.geometryObjects)
    held = held or {}
    holder: dict = {}  # name -> (first holding arm, its T_tcp_obj)
    holding: dict = {}  # name -> every holding arm
    for arm in ("left", "right"):
        h = held.get(arm)
        if h is not None:
            holder.setdefault(h[0], (arm, np.asarray(h[1], float)))
            holding.setdefault(h[0], set()).add(arm)
    moving = dict(holding)  # name -> the arms it moves with
    for name, (carrier, T_c) in (carried or {}).items():
        if carrier in holder and name not in holder:
            arm, T = holder[carrier]
            holder[name] = (arm, T @ np.asarray(T_c, float))
            moving[name] = holding[carrier]
    objs = []
    for o in scene.objects if scene is not None else ():
        if o.name in holder:
            arm, T_tcp_obj = holder[o.name]
            f = model.tcp_frame_ids[0 if arm == "left" else 1]
            joint = model.model.frames[f].parentJoint
            M = model.model.frames[f].placement.homogeneous @ T_tcp_obj
        else:
            arm, joint, f, M = None, 0, 0, pose_to_matrix(o.pose)
        g = pin.GeometryObject(o.name, joint, pin.SE3(M[:3, :3], M[:3, 3]), coal_shape(o.shape))
        g.parentFrame = f
        objs.append((gm.addGeometryObject(g), arm, holding.get(o.name, set()), moving.get(o.name, set())))
    pairs = set()
    for k, arm, arms, moves in objs:
        for r in range(n_robot):
            link = model.link_of(r)
            if model.arm_of(link) in arms and link.split("_", 1)[1] in HOLDING_LINKS:
                continue
            if arm is None and model.arm_of(link) is None and link != "table":
                continue
            if arm is None and link == "table":
                continue  # a free object rests on the table: static, not the planner's business
            gm.addCollisionPair(pin.CollisionPair(r, k))
            pairs.add(len(gm.collisionPairs) - 1)
        for k2, arm2, _arms2, moves2 in objs:
            if k2 > k and (arm is not None or arm2 is not None) and not (moves & moves2):
                gm.addCollisionPair(pin.CollisionPair(k, k2))
                pairs.add(len(gm.collisionPairs) - 1)
    return gm, pairs


class StateValidity:
    """``validity(q [12]) -> bool``: inside the limits and no pair closer than its margin.

    Everything runs in Pinocchio's C++ ``computeCollisions`` with a dynamic AABB tree
    broadphase; each request's ``security_margin`` is ``margin`` for the robot's own
    pairs and the table, 0 for pairs with scene objects (touching an object is what a
    grasp does; penetrating it is invalid). Scene objects are added to a copy of the
    geometry model: free ones fixed in the world, held ones (``held``:
    ``{"left": (name, T_tcp_obj) | None, ...}``) attached to their holder's last joint, and
    ``carried`` ones (``{name: (carrier, T_carrier_obj)}``) to their carrier's.
    """

    def __init__(self, model: DualArmModel, margin: float, scene=None, held=None, check_config=None, carried=None):
        self.model = model
        self.margin = margin
        self.geom_model, object_pairs = _with_objects(model, scene, held, carried)
        self.data = model.model.createData()
        self.geom_data = pin.GeometryData(self.geom_model)
        for k, r in enumerate(self.geom_data.collisionRequests):
            r.security_margin = 0.0 if k in object_pairs else margin
        self.manager = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            model.model, self.geom_model, self.geom_data)
        self.calls = 0
        self._lower, self._upper = model.lower, model.upper

    def allow_contacts_at(self, q: np.ndarray, floor: float) -> bool:
        """Lower the margin of every pair closer than its margin at ``q`` [12] to its distance
        there (less 0.1 mm), so that a path may start (or end) where the robot already is, within
        the padding or in a shallow contact, and not come closer; False (nothing changed) when a
        pair at q penetrates deeper than ``floor`` [m]. The planner's path is re-checked by the
        feasibility checker, which alone decides what is a collision."""
        q = np.asarray(q, float)
        pin.computeDistances(self.model.model, self.data, self.geom_model, self.geom_data, q)
        d = np.array([r.min_distance for r in self.geom_data.distanceResults])
        reqs = self.geom_data.collisionRequests
        close = [k for k, r in enumerate(reqs) if d[k] < r.security_margin]
        if any(d[k] < -floor for k in close):
            return False
        for k in close:
            log.debug("planning: pair %d starts at %.2f mm (margin %.1f mm): margin lowered", k, 1e3 * d[k],
                      1e3 * reqs[k].security_margin)
            reqs[k].security_margin = float(d[k]) - 1e-4
        return True

    def __call__(self, q: np.ndarray) -> bool:
        self.calls += 1
        q = np.asarray(q, float)
        if not ((q >= self._lower).all() and (q <= self._upper).all()):
            return False
        return not pin.computeCollisions(self.model.model, self.data, self.manager, q, True)


class HoldClosure:
    """The right arm of a bimanual hold, derived from the left through the closure.

    ``T_right = T_left @ T_lr0``; the right joints come from IK (no random restarts),
    warm-started from the previous solution so that a path stays on one IK branch.
    """

    def __init__(self, model: DualArmModel, T_lr0: np.ndarray, q_right_seed: np.ndarray):
        self.model = model
        self.T_lr0 = np.asarray(T_lr0, float)
        self.ik = TrajectoryIK(model, IKConfig(restarts=0))
        self.seed = np.asarray(q_right_seed, float)
        self.data = model.model.createData()
        self._fl = model.tcp_frame_ids[0]

    def left_tcp(self, q_left: np.ndarray) -> np.ndarray:
        q = np.concatenate([q_left, self.seed])
        pin.framesForwardKinematics(self.model.model, self.data, q)
        return self.data.oMf[self._fl].homogeneous

    def right(self, q_left: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray | None:
        """[6] right joints closing the chain for the left joints, or None."""
        from rotri_exec.spatial import matrix_to_pose

        T_r = self.left_tcp(q_left) @ self.T_lr0
        q, status, _, _ = self.ik.solve_pose("right", matrix_to_pose(T_r), self.seed if seed is None else seed)
        return q if status == IKStatus.SUCCESS else None

    def full(self, q_left: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray | None:
        qr = self.right(q_left, seed)
        return None if qr is None else np.concatenate([q_left, qr])
