"""The collision geometry of robot + table + scene objects as flat arrays.

Every geometry ``g`` is a convex primitive attached to a Pinocchio joint (0 = world):
its world placement is ``oMi[joint[g]] @ local[g]``. Kinds: capsule (segment along the
local z axis inflated by a radius; a sphere is a capsule of zero length), box, cylinder
(along z). Which pairs are checked, and in which group, depends on what is held: a held
object is re-attached to its TCP's joint and is not checked against the gripper holding it.
An object carried on a held object (:mod:`.carry`) is attached to the same joint, checked
like a held object against both arms, the table and other objects, but not against its
carrier nor what rides on the same carrier (they move as one rigid body).
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from robots import xarm6_description as xd
from rotri_exec.exceptions import InvalidInput, ObjectNotFound
from rotri_exec.model import TABLE, DualArmModel
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import ARMS, Scene

from .convert import coal_shape
from .fk import TCP_JOINT

CAPSULE, BOX, CYLINDER = 0, 1, 2
_JOINT_OFFSETS = np.array([np.linalg.norm(j.xyz) for j in xd.JOINTS])  # [6] joint i from joint i-1 [m]
GROUPS = ("self_left", "self_right", "inter_arm", "table", "object", "held", "held_support", "grasp_approach",
          "start_contact")
# held_support: a held object against what it may rest on (the table, free objects, another
# moving object). Touching
# (|d| <= CheckConfig.contact_tol) is contact, not collision: a tray is grasped on the table.
# grasp_approach: the hand of an arm about to grasp an object against that object; touching
# down to CheckConfig.grasp_approach_depth is allowed (the fingers press onto what they close on).
# start_contact: a pair already in collision at a trajectory's first configuration (the measured
# start), down to CheckConfig.start_contact_depth; it may stay in contact, no deeper than at the
# start plus CheckConfig.contact_tol (:meth:`CollisionCheck.evaluate`).
GROUP_ID = {g: i for i, g in enumerate(GROUPS)}
# Links of an arm that touch what its gripper holds (not checked against the held object).
HOLDING_LINKS = ("link6", "gripper_body", "finger1", "finger2")


def _core(geom: coal.CollisionGeometry) -> tuple[int, tuple[float, float, float], float]:
    """(kind, params, bounding radius around the local origin) of a coal primitive."""
    if isinstance(geom, coal.Capsule):
        return CAPSULE, (geom.radius, geom.halfLength, 0.0), geom.radius + geom.halfLength
    if isinstance(geom, coal.Sphere):
        return CAPSULE, (geom.radius, 0.0, 0.0), geom.radius
    if isinstance(geom, coal.Box):
        h = np.asarray(geom.halfSide, float)
        return BOX, tuple(h), float(np.linalg.norm(h))
    if isinstance(geom, coal.Cylinder):
        return CYLINDER, (geom.radius, geom.halfLength, 0.0), float(np.hypot(geom.radius, geom.halfLength))
    raise TypeError(f"unsupported collision geometry {type(geom).__name__}")


@dataclass
class Layout:
    """Geometry attachments and checked pairs for one holding state.

    Attributes:
        joint: [G] joint each geometry is attached to (0 = world).
        local: [G, 3, 4] placement in that joint's frame.
        pairs: [P, 2] geometry indices; group: [P] index into GROUPS.
        frame: [G] Pinocchio frame id of the carrying link, -1 for world-fixed.
    """

    joint: np.ndarray
    local: np.ndarray
    pairs: np.ndarray
    group: np.ndarray
    frame: np.ndarray
    lever: np.ndarray | None = None  # [12] lever-arm bounds of the joints [m]

    def only(self, keep: np.ndarray) -> Layout:
        """The same attachments with the pairs where ``keep`` [P] (bool) is True."""
        return Layout(self.joint, self.local, np.ascontiguousarray(self.pairs[keep]),
                      np.ascontiguousarray(self.group[keep]), self.frame, self.lever)


class GeometrySet:
    """Robot (29 primitives incl. the table) + one primitive per scene object."""

    def __init__(self, model: DualArmModel, scene: Scene | None = None):
        self.model = model
        self.scene = scene or Scene()
        gm = model.geom_model
        names, geoms, kind, prm, rad, joint, local, frame, link = [], [], [], [], [], [], [], [], []
        for g in gm.geometryObjects:
            k, p, r = _core(g.geometry)
            names.append(g.name)
            geoms.append(g.geometry)
            kind.append(k)
            prm.append(p)
            rad.append(r)
            joint.append(g.parentJoint)
            local.append(g.placement.homogeneous[:3])
            lk = model.link_of(len(names) - 1)
            link.append(lk)
            frame.append(-1 if lk == TABLE else g.parentFrame)
        self.n_robot = len(names)
        self.object_names = tuple(sorted(self.scene.names))
        self.object_index = {}
        for n in self.object_names:
            o = self.scene.object(n)
            cg = coal_shape(o.shape)
            k, p, r = _core(cg)
            self.object_index[n] = len(names)
            names.append(n)
            geoms.append(cg)
            kind.append(k)
            prm.append(p)
            rad.append(r)
            joint.append(0)
            local.append(pose_to_matrix(o.pose)[:3])
            frame.append(-1)
            link.append(n)
        self.names = tuple(names)
        self.geoms = geoms
        self.kind = np.array(kind, dtype=np.int64)
        self.params = np.array(prm, dtype=float).reshape(-1, 3)
        self.radius = np.array(rad, dtype=float)
        self.joint0 = np.array(joint, dtype=np.int64)
        self.local0 = np.array(local, dtype=float).reshape(-1, 3, 4)
        self.frame0 = np.array(frame, dtype=np.int64)
        self.links = tuple(link)
        self.arm = tuple(model.arm_of(lk) for lk in link[:self.n_robot]) + (None,) * len(self.object_names)
        self.table = names.index(TABLE) if TABLE in names else -1
        # robot pairs and their groups, from the model
        rp = np.array([[cp.first, cp.second] for cp in gm.collisionPairs], dtype=np.int64)
        rg = np.zeros(len(rp), dtype=np.int64)
        for gname, pg in model.groups.items():
            rg[pg.pairs] = GROUP_ID[gname]
        self.robot_pairs, self.robot_groups = rp, rg
        self._layouts: dict = {}
        tcp = model.model.frames[model.tcp_frame_ids[0]].placement.homogeneous
        self.tcp_in_joint6 = tcp

    def robot_geoms(self, arm: str | None = None, exclude_holding: bool = False) -> list[int]:
        out = []
        for g in range(self.n_robot):
            if g == self.table or (arm is not None and self.arm[g] != arm):
                continue
            if exclude_holding and self.links[g].split("_", 1)[1] in HOLDING_LINKS:
                continue
            out.append(g)
        return out

    def layout(self, held: dict | None = None, object_poses: dict | None = None,
               carried: dict | None = None, approach: dict | None = None) -> Layout:
        """Attachments and pairs for a holding state.

        Args:
            held: ``{"left": (name, T_tcp_obj [4, 4]) | None, "right": ...}``.
            object_poses: world poses (4x4) of free objects that moved (released ones);
                others stay at their scene pose.
            carried: ``{name: (carrier name, T_carrier_obj [4, 4])}``, the carrier a held object
                (see :meth:`GraspSchedule.carried_at`).
            approach: ``{arm: name}``, the object each arm is about to grasp (see
                :meth:`GraspSchedule.approaching_at`): the pairs of its hand with that object
                are group ``grasp_approach`` (an arm already holding the object has none).
        Raises:
            ObjectNotFound: an unknown name; InvalidInput: a carrier that nobody holds.
        """
        held = held or {}
        carried = carried or {}
        approach = {a: n for a, n in (approach or {}).items() if n is not None}
        for arm, name in approach.items():
            if arm not in ARMS:
                raise InvalidInput("approach", f"unknown arm {arm!r}; valid: {list(ARMS)}")
            if name not in self.object_index:
                raise ObjectNotFound(name, self.object_names)
        joint = self.joint0.copy()
        local = self.local0.copy()
        frame = self.frame0.copy()
        holders: dict[str, list[str]] = {}
        for arm in ARMS:
            h = held.get(arm)
            if h is None:
                continue
            name, T = h
            if name not in self.object_index:
                raise ObjectNotFound(name, self.object_names)
            holders.setdefault(name, []).append(arm)
        for name, (carrier, _) in carried.items():
            for n in (name, carrier):
                if n not in self.object_index:
                    raise ObjectNotFound(n, self.object_names)
            if carrier not in holders or name in holders:
                raise InvalidInput(f"carried.{name}", f"rides on {carrier!r}, which must be held "
                                   f"(held: {sorted(holders)}) while {name!r} is not")
        for name, (idx) in self.object_index.items():
            if name in holders:
                arm = holders[name][0]
                T = np.asarray(held[arm][1], float)
                joint[idx] = TCP_JOINT[arm]
                local[idx] = (self.tcp_in_joint6 @ T)[:3]
                frame[idx] = self.model.tcp_frame_ids[ARMS.index(arm)]
            elif name in carried:
                carrier, T_c = carried[name]
                arm = holders[carrier][0]
                T = np.asarray(held[arm][1], float) @ np.asarray(T_c, float)
                joint[idx] = TCP_JOINT[arm]
                local[idx] = (self.tcp_in_joint6 @ T)[:3]
                frame[idx] = self.model.tcp_frame_ids[ARMS.index(arm)]
            elif object_poses and name in object_poses:
                local[idx] = np.asarray(object_poses[name], float)[:3]
        rides = {n: c for n, (c, _) in carried.items()}
        key = (tuple(sorted((n, tuple(a)) for n, a in holders.items())), tuple(sorted(rides.items())),
               tuple(sorted(approach.items())))
        if key not in self._layouts:
            self._layouts[key] = self._pairs(holders, rides, approach)
        pairs, group = self._layouts[key]
        lay = Layout(joint, local, pairs, group, frame)
        lay.lever = self.lever_arms(lay)
        return lay

    def _pairs(self, holders: dict, rides: dict | None = None,
               approach: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Checked pairs; ``holders``: held name -> arms; ``rides``: carried name -> carrier;
        ``approach``: arm -> the object it is about to grasp."""
        rides = rides or {}
        approach = approach or {}

        def hand_pairs(idx: int, name: str, arms: list, group: str) -> None:
            """Robot geometry of both arms against object idx (the holding arms' hands excepted)."""
            for arm in ARMS:
                hand = set(self.robot_geoms(arm)) - set(self.robot_geoms(arm, exclude_holding=True))
                for g in self.robot_geoms(arm, exclude_holding=arm in arms):
                    extra.append((g, idx))
                    eg.append(GROUP_ID["grasp_approach" if g in hand and approach.get(arm) == name else group])

        pairs = [self.robot_pairs]
        groups = [self.robot_groups]
        extra, eg = [], []
        body = {n: n for n in holders} | dict(rides)  # moving object -> the held object it moves with
        for name, idx in self.object_index.items():
            if name in body:
                # (a carried object: nobody holds it, so every link of both arms is checked)
                hand_pairs(idx, name, holders.get(name, []), "held")
                if self.table >= 0:
                    extra.append((self.table, idx))
                    eg.append(GROUP_ID["held_support"])
                for other, j in self.object_index.items():
                    if other == name:
                        continue
                    if other not in body:
                        extra.append((idx, j))
                        eg.append(GROUP_ID["held_support"])
                    elif body[other] != body[name] and other > name:  # two moving bodies: each pair once
                        # (resting contact as with a free object: a held lid on a held jar touches it)
                        extra.append((idx, j))
                        eg.append(GROUP_ID["held_support"])
            else:
                hand_pairs(idx, name, [], "object")
        if extra:
            pairs.append(np.array(extra, dtype=np.int64))
            groups.append(np.array(eg, dtype=np.int64))
        return np.concatenate(pairs), np.concatenate(groups)

    def lever_arms(self, layout: Layout) -> np.ndarray:
        """[12] per joint: an upper bound of the distance from its axis to any point beyond it.

        Configuration independent: by the triangle inequality, the distance from joint i's
        origin to a point of geometry g on joint k >= i is at most the sum of the joint
        offsets from i to k plus |g's centre in joint k| plus g's bounding radius.
        """
        joint = layout.joint
        reach = np.linalg.norm(layout.local[:, :, 3], axis=-1) + self.radius  # [G] from the own joint
        lever = np.zeros(12)
        for a in range(2):
            for kk in range(6):  # geometry on joint kk of arm a: reach grows by the offsets down the chain
                sel = joint == 1 + 6 * a + kk
                if not sel.any():
                    continue
                r = reach[sel].max()
                for i in range(kk, -1, -1):
                    lever[6 * a + i] = max(lever[6 * a + i], r)
                    r += _JOINT_OFFSETS[i]  # offset of joint i from its parent
        return lever
