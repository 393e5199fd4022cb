"""Numpy data types at the policy boundary, validated on construction.

Shapes are given in comments (``# [T, 7]``). Arms are named ``left`` and ``right``;
flat joint vectors put the left arm first (q[12] = left joint1..6, right joint1..6).
Poses are ``[x, y, z, qx, qy, qz, qw]`` in the world frame [m]; gripper openness is in
[0, 1] (1 open, 0 closed). Every constructor raises a typed
:class:`~rotri_exec.exceptions.InvalidInput` that names the offending field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotri_exec.exceptions import InvalidInput, NonFiniteError, ObjectNotFound, ShapeError
from rotri_exec.spatial import normalize_quat

ARMS = ("left", "right")
NQ_ARM = 6
NQ = 12
MAX_STEPS = 10_000  # longest dense trajectory accepted


def as_array(value: Any, field: str, shape: tuple, dtype=float) -> np.ndarray:
    """Convert to a float array and check its shape (None = any size) and finiteness."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"expected numbers of shape {_shape_str(shape)}: {exc}") from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ShapeError(field, _shape_str(shape), arr.shape)
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise NonFiniteError(field, bad)
    return arr


def _shape_str(shape: tuple) -> str:
    return "[" + ", ".join("N" if s is None else str(s) for s in shape) + "]"


def as_poses(value: Any, field: str, n: int | None = None) -> np.ndarray:
    """[N, 7] poses with unit quaternions (near-unit ones normalised, others rejected)."""
    arr = as_array(value, field, (n, 7))
    arr[:, 3:] = normalize_quat(arr[:, 3:], field + ".quaternion", strict=True)
    return arr


def as_gripper(value: Any, field: str, n: int | None = None) -> np.ndarray:
    arr = as_array(value, field, (n,))
    if np.any((arr < 0.0) | (arr > 1.0)):
        i = int(np.argwhere((arr < 0.0) | (arr > 1.0))[0, 0])
        raise InvalidInput(f"{field}[{i}]", f"gripper openness must be in [0, 1]. Got {arr[i]:g}")
    return arr


@dataclass(frozen=True)
class ArmTrajectory:
    """End-effector (TCP) targets of one arm over T steps."""

    pose: np.ndarray  # [T, 7]
    gripper: np.ndarray  # [T]

    @classmethod
    def create(cls, pose, gripper, field: str = "arm") -> ArmTrajectory:
        p = as_poses(pose, f"{field}.pose")
        if len(p) == 0:
            raise InvalidInput(f"{field}.pose", "empty trajectory (need at least 1 step)")
        if len(p) > MAX_STEPS:
            raise InvalidInput(f"{field}.pose", f"{len(p)} steps exceed the limit of {MAX_STEPS}")
        g = as_gripper(gripper, f"{field}.gripper", len(p))
        return cls(p, g)

    def __len__(self) -> int:
        return len(self.pose)


@dataclass(frozen=True)
class Shape:
    """A primitive: ``box`` (size [3]), ``cylinder`` (radius, length along z) or ``sphere``."""

    type: str
    size: tuple[float, ...]  # box: (sx, sy, sz); cylinder: (radius, length); sphere: (radius,)

    @classmethod
    def from_dict(cls, d: dict, field: str = "shape") -> Shape:
        if not isinstance(d, dict) or "type" not in d:
            raise InvalidInput(field, "expected {'type': 'box'|'cylinder'|'sphere', ...}")
        t = d["type"]
        need = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",)}.get(t, ())
        missing = [k for k in need if d.get(k) is None]
        if missing:
            raise InvalidInput(f"{field}.{missing[0]}", f"a {t} needs {' and '.join(need)}; missing {missing}")
        if t == "box":
            size = tuple(as_array(d.get("size"), f"{field}.size", (3,)))
        elif t == "cylinder":
            size = (float(as_array(d.get("radius"), f"{field}.radius", ())),
                    float(as_array(d.get("length"), f"{field}.length", ())))
        elif t == "sphere":
            size = (float(as_array(d.get("radius"), f"{field}.radius", ())),)
        else:
            raise InvalidInput(f"{field}.type", f"unknown shape type {t!r}; valid: box, cylinder, sphere")
        if min(size) <= 0:
            raise InvalidInput(field, f"dimensions must be > 0. Got {size}")
        return cls(t, size)

    def to_dict(self) -> dict:
        if self.type == "box":
            return {"type": "box", "size": list(self.size)}
        if self.type == "cylinder":
            return {"type": "cylinder", "radius": self.size[0], "length": self.size[1]}
        return {"type": "sphere", "radius": self.size[0]}

    @property
    def bounding_radius(self) -> float:
        if self.type == "box":
            return 0.5 * float(np.linalg.norm(self.size))
        if self.type == "cylinder":
            return float(np.hypot(self.size[0], 0.5 * self.size[1]))
        return self.size[0]


@dataclass(frozen=True)
class SceneObject:
    name: str
    shape: Shape
    pose: np.ndarray  # [7] world

    @classmethod
    def from_dict(cls, d: dict, field: str = "object") -> SceneObject:
        if not isinstance(d, dict) or not isinstance(d.get("name"), str) or not d["name"]:
            raise InvalidInput(f"{field}.name", "expected a non-empty string")
        return cls(d["name"], Shape.from_dict(d.get("shape"), f"{field}.shape"),
                   as_poses([d.get("pose")], f"{field}.pose")[0])

    def to_dict(self) -> dict:
        return {"name": self.name, "shape": self.shape.to_dict(), "pose": self.pose.tolist()}


@dataclass(frozen=True)
class Scene:
    """Movable objects and what each gripper holds at the start. The table is the robot's.

    ``attached``: ``{name: name}``, an object rigidly fixed to another (the parts of one
    multi-part body, e.g. a drawer's walls and its handle). Attachment is symmetric and
    transitive: the connected objects form one rigid body, and when a gripper holds any of
    them all of them move with it (:meth:`rigid_group`).
    """

    objects: tuple[SceneObject, ...] = ()
    held: dict = field(default_factory=lambda: {"left": None, "right": None})
    attached: dict = field(default_factory=dict)

    def __post_init__(self):
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise InvalidInput("scene.objects", f"object names must be unique. Got {names}")
        for arm in ARMS:
            h = self.held.get(arm)
            if h is not None and h not in names:
                raise ObjectNotFound(h, names)
        if not isinstance(self.attached, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                          for k, v in self.attached.items()):
            raise InvalidInput("scene.attached", f"expected {{object name: the object name it is fixed to}}. "
                                                 f"Got {self.attached!r}")
        for part, to in self.attached.items():
            for n in (part, to):
                if n not in names:
                    raise ObjectNotFound(n, names)
            if part == to:
                raise InvalidInput(f"scene.attached.{part}", "an object cannot be attached to itself")

    def object(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise ObjectNotFound(name, [o.name for o in self.objects])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def rigid_group(self, name: str) -> frozenset[str]:
        """The other objects rigidly attached to ``name`` (directly or through others)."""
        if name not in self.names:
            raise ObjectNotFound(name, list(self.names))
        if not self.attached:
            return frozenset()
        links: dict[str, set[str]] = {}
        for a, b in self.attached.items():
            links.setdefault(a, set()).add(b)
            links.setdefault(b, set()).add(a)
        seen, frontier = {name}, [name]
        while frontier:
            for m in links.get(frontier.pop(), ()):
                if m not in seen:
                    seen.add(m)
                    frontier.append(m)
        return frozenset(seen - {name})

    @classmethod
    def from_dict(cls, d: dict | None, field: str = "scene") -> Scene:
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise InvalidInput(field, "expected an object")
        objs = d.get("objects", [])
        if not isinstance(objs, list):
            raise InvalidInput(f"{field}.objects", "expected a list")
        objects = tuple(SceneObject.from_dict(o, f"{field}.objects[{i}]") for i, o in enumerate(objs))
        held = d.get("held") or {}
        if not isinstance(held, dict) or set(held) - set(ARMS):
            raise InvalidInput(f"{field}.held", "expected {'left': name|null, 'right': name|null}")
        attached = d.get("attached")
        if attached is None:
            attached = {}
        if not isinstance(attached, dict):
            raise InvalidInput(f"{field}.attached", f"expected {{object name: the object name it is fixed to}}. "
                                                    f"Got {attached!r}")
        return cls(objects, {"left": held.get("left"), "right": held.get("right")}, dict(attached))

    def to_dict(self) -> dict:
        out = {"objects": [o.to_dict() for o in self.objects], "held": dict(self.held)}
        if self.attached:
            out["attached"] = dict(self.attached)
        return out


@dataclass(frozen=True)
class RobotStateIn:
    """Measured start state: joints [12] and gripper openness per arm."""

    q: np.ndarray  # [12]
    gripper: np.ndarray  # [2] left, right

    @classmethod
    def create(cls, q, gripper=(1.0, 1.0), field: str = "state") -> RobotStateIn:
        if isinstance(gripper, dict):
            gripper = [gripper.get("left", 1.0), gripper.get("right", 1.0)]
        return cls(as_array(q, f"{field}.q", (NQ,)), as_gripper(gripper, f"{field}.gripper", 2))


@dataclass(frozen=True)
class Keyposes:
    left: ArmTrajectory
    right: ArmTrajectory
    index: np.ndarray  # [K] int, dense step of each keypose


@dataclass(frozen=True)
class Proposal:
    """What a policy proposes: dense TCP targets per arm plus optional keyposes."""

    state: RobotStateIn
    left: ArmTrajectory  # dense
    right: ArmTrajectory
    dt: float | None = None  # [s] nominal time between dense steps
    keyposes: Keyposes | None = None
    scene: Scene | None = None  # None: the robot's default scene
    object: str | None = None  # manipulated object (for RoTri)
    rotri: np.ndarray | None = None  # [T, 21]
    pointflow: np.ndarray | None = None  # [K, Nq, 3]
    robot: str = "dual_xarm6"

    def __post_init__(self):
        if len(self.left) != len(self.right):
            raise InvalidInput("dense", f"left and right must have the same length. Got "
                               f"{len(self.left)} and {len(self.right)}")
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise InvalidInput("dt", f"must be > 0. Got {self.dt}")
        T = len(self.left)
        if self.rotri is not None and self.rotri.shape != (T, 21):
            raise ShapeError("rotri", f"[{T}, 21]", self.rotri.shape)
        if self.keyposes is not None:
            idx = self.keyposes.index
            if len(idx) and (idx.min() < 0 or idx.max() >= T):
                raise InvalidInput("keyposes.index", f"indices must be in [0, {T - 1}]. Got {idx.tolist()}")
        if self.object is not None and self.scene is not None:
            self.scene.object(self.object)

    @property
    def T(self) -> int:
        return len(self.left)

    def targets(self) -> np.ndarray:
        """[T, 2, 7] TCP targets (left, right)."""
        return np.stack([self.left.pose, self.right.pose], axis=1)

    def grippers(self) -> np.ndarray:
        """[T, 2] gripper openness (left, right)."""
        return np.stack([self.left.gripper, self.right.gripper], axis=1)

    def head(self, n: int) -> Proposal:
        """The first ``n`` dense steps: the keyposes among them (and their pointflow), the RoTri
        rows of those steps."""
        if not (isinstance(n, (int, np.integer)) and 1 <= n <= self.T):
            raise InvalidInput("n", f"expected an integer in [1, {self.T}]. Got {n!r}")
        sl = slice(0, int(n))
        keys = flow = None
        if self.keyposes is not None:
            kp = self.keyposes
            keep = np.flatnonzero(np.asarray(kp.index) < n)
            if len(keep):
                keys = Keyposes(ArmTrajectory(kp.left.pose[keep], kp.left.gripper[keep]),
                                ArmTrajectory(kp.right.pose[keep], kp.right.gripper[keep]), np.asarray(kp.index)[keep])
                # pointflow rows are per keypose (in the keyposes' order); a shorter array keeps its prefix
                flow = (None if self.pointflow is None else self.pointflow[keep]
                        if len(self.pointflow) == len(kp.index) else self.pointflow[: len(keep)])
        return dataclasses.replace(self, left=ArmTrajectory(self.left.pose[sl], self.left.gripper[sl]),
                                   right=ArmTrajectory(self.right.pose[sl], self.right.gripper[sl]), keyposes=keys,
                                   rotri=None if self.rotri is None else self.rotri[sl], pointflow=flow)

    def with_grippers(self, openness: np.ndarray) -> Proposal:
        """This proposal with the dense gripper commands ``openness`` [T, 2] (left, right)."""
        g = np.asarray(openness, float)
        if g.shape != (self.T, 2):
            raise ShapeError("openness", f"[{self.T}, 2]", g.shape)
        return dataclasses.replace(self, left=ArmTrajectory(self.left.pose, g[:, 0].copy()),
                                   right=ArmTrajectory(self.right.pose, g[:, 1].copy()))


@dataclass(frozen=True)
class JointTrajectory:
    """A joint path q[T, 12] with gripper openness [T, 2] and an optional nominal dt."""

    q: np.ndarray  # [T, 12]
    gripper: np.ndarray  # [T, 2]
    dt: float | None = None

    @classmethod
    def create(cls, q, gripper=None, dt=None, field: str = "trajectory") -> JointTrajectory:
        qa = as_array(q, f"{field}.q", (None, NQ))
        if len(qa) == 0:
            raise InvalidInput(f"{field}.q", "empty trajectory")
        g = np.ones((len(qa), 2)) if gripper is None else as_array(gripper, f"{field}.gripper", (len(qa), 2))
        if dt is not None and not dt > 0:
            raise InvalidInput(f"{field}.dt", f"must be > 0. Got {dt}")
        return cls(qa, g, dt)

    def __len__(self) -> int:
        return len(self.q)


@dataclass(frozen=True)
class TimedTrajectory:
    """A trajectory sampled at a fixed controller rate."""

    t: np.ndarray  # [N] s
    q: np.ndarray  # [N, 12]
    qd: np.ndarray  # [N, 12]
    qdd: np.ndarray  # [N, 12]
    gripper: np.ndarray  # [N, 2]
    rate_hz: float

    def __post_init__(self):
        N = len(self.t)
        for name in ("q", "qd", "qdd"):
            a = getattr(self, name)
            if a.shape != (N, NQ):
                raise ShapeError(name, f"[{N}, 12]", a.shape)
        if self.gripper.shape != (N, 2):
            raise ShapeError("gripper", f"[{N}, 2]", self.gripper.shape)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def as_joint_trajectory(self) -> JointTrajectory:
        return JointTrajectory(self.q, self.gripper, 1.0 / self.rate_hz)
