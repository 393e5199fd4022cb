"""Task library data: bodies made of primitives, grasp sites, script segments, the Task API.

A task is plain data plus numpy: :meth:`Task.sample` draws a randomised
:class:`TaskInstance` (bodies with poses and sizes, an instruction), :meth:`Task.expert`
is a keypose-level script (a generator of :class:`Segment` that may read the world
between segments), :meth:`Task.success` is the success predicate on the final world.
Task-specific physics (rails, buttons, lids) lives in the hooks :meth:`Task.on_step`
and :meth:`Task.constrain`; the generic grasp / release / drop rules are in
:mod:`rotri_exec.tasks.world`.

Conventions: metres, radians; poses ``[x, y, z, qx, qy, qz, qw]`` in the world frame;
TCP frame z along the tool, fingers closing along TCP y; gripper openness 1 open, 0 closed.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import ConfigError, InvalidInput
from rotri_exec.spatial import pose_mul
from rotri_exec.types import Scene, SceneObject, Shape

IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
# Where a task's plans run: its kinematic world (rotri_exec.tasks.world) or MuJoCo contact
# physics (rotri_exec.tasks.physics_world).
WORLDS = ("kinematic", "mujoco")
# TCP pointing straight down with the fingers closing along world y (the home orientation).
DOWN = np.array([1.0, 0.0, 0.0, 0.0])


class Coordination(str, enum.Enum):
    SYMMETRIC = "symmetric"
    SYNCHRONOUS = "synchronous"
    ASYNCHRONOUS = "asynchronous"


def pose(xyz, quat=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """[7] pose from a position and an xyzw quaternion."""
    return np.concatenate([np.asarray(xyz, float), np.asarray(quat, float)])


def yaw_quat(yaw: float) -> np.ndarray:
    """[4] rotation about world z by ``yaw`` [rad] (xyzw)."""
    return np.array([0.0, 0.0, np.sin(0.5 * yaw), np.cos(0.5 * yaw)])


def box(sx: float, sy: float, sz: float) -> Shape:
    return Shape("box", (float(sx), float(sy), float(sz)))


def sphere(r: float) -> Shape:
    return Shape("sphere", (float(r),))


def cylinder(r: float, length: float) -> Shape:
    return Shape("cylinder", (float(r), float(length)))


@dataclass(frozen=True)
class Part:
    """One primitive of a body, placed in the body frame, with a colour for rendering."""

    name: str  # scene object name (unique in the scene)
    shape: Shape
    offset: np.ndarray = field(default_factory=lambda: IDENTITY.copy())  # [7] in the body frame
    color: tuple[float, float, float] = (0.6, 0.6, 0.6)  # RGB in [0, 1]


@dataclass(frozen=True)
class GraspSite:
    """Where the task's expert closes a gripper on a body: the TCP pose in the body frame.

    A site is where to aim, not what holds: whether a closing gripper holds the body is the hold
    rule's answer (:mod:`rotri_exec.grasping.holds`), the same for the world and the executor.
    """

    name: str
    offset: np.ndarray  # [7] TCP pose in the body frame


@dataclass
class Body:
    """A rigid body of the task: parts (primitives), grasp sites, support surface."""

    name: str
    parts: tuple[Part, ...]
    pose: np.ndarray  # [7] world
    sites: tuple[GraspSite, ...] = ()
    movable: bool = True
    # support surface in the body frame: (centre [3], half extents x, y) of a face others rest on
    support: tuple[np.ndarray, float, float] | None = None
    bottom: float = 0.0  # [m] distance from the body origin down to its lowest point when upright

    def attachments(self) -> dict[str, str]:
        """{part: part it is fixed to} (``Scene.attached``): a movable body's parts move as one,
        fixed to its first part; a static body's stand where they are."""
        return {p.name: self.parts[0].name for p in self.parts[1:]} if self.movable else {}

    def part_poses(self) -> np.ndarray:
        """[P, 7] world poses of the parts."""
        return np.stack([pose_mul(self.pose, p.offset) for p in self.parts])

    def site_pose(self, name: str) -> np.ndarray:
        for s in self.sites:
            if s.name == name:
                return pose_mul(self.pose, s.offset)
        raise InvalidInput("site", f"body {self.name!r} has no site {name!r}; valid: "
                           f"{', '.join(s.name for s in self.sites)}")

    def copy(self) -> Body:
        return Body(self.name, self.parts, self.pose.copy(), self.sites, self.movable,
                    self.support, self.bottom)


@dataclass
class TaskInstance:
    """One randomised initial state of a task."""

    task: str
    seed: int
    bodies: dict[str, Body]
    instruction: str
    params: dict = field(default_factory=dict)  # task-specific sampled values (sizes, targets)

    def scene(self, held: dict | None = None) -> Scene:
        """The executor's view: one SceneObject per part."""
        objs = []
        for b in self.bodies.values():
            for p, P in zip(b.parts, b.part_poses()):
                objs.append(SceneObject(p.name, p.shape, P))
        return Scene(tuple(objs), dict(held or {"left": None, "right": None}))


@dataclass(frozen=True)
class Segment:
    """One keypose-level motion of the script: both TCPs move to ``target`` and stop, then
    the grippers take ``gripper`` (a change there is a gripper keypose).

    Attributes:
        name: what the motion does ("approach", "grasp", "lift"...).
        target: [2, 7] TCP poses (left, right) at the end of the motion.
        gripper: openness commanded after arriving (left, right).
        path: optional s [N] in [0, 1] -> [N, 2, 7] TCP path (default: straight line + slerp
            from the current TCPs to ``target``).
        allow: bodies the robot may touch during this motion (grasped or pressed objects).
    """

    name: str
    target: np.ndarray
    gripper: tuple[float, float]
    path: Callable[[np.ndarray], np.ndarray] | None = None
    allow: tuple[str, ...] = ()

    def __post_init__(self):
        t = np.asarray(self.target, float)
        if t.shape != (2, 7):
            raise InvalidInput(f"segment {self.name}.target", f"expected shape [2, 7], got {t.shape}")
        if any(not 0.0 <= g <= 1.0 for g in self.gripper):
            raise InvalidInput(f"segment {self.name}.gripper", f"openness must be in [0, 1]. Got {self.gripper}")


@dataclass(frozen=True)
class SuccessResult:
    success: bool
    reason: str  # a sentence: what held or what failed

    def __bool__(self) -> bool:
        return self.success


class Task:
    """Base class of a task. Subclasses set the class attributes and implement the methods."""

    name: str = ""
    coordination: Coordination = Coordination.SYNCHRONOUS
    phrasings: tuple[str, ...] = ()
    primary: tuple[str, ...] = ()  # bodies with F0 / pointflow / RoTri ground truth
    decision_budget: int = 10  # closed-loop evaluation's default budget: about twice the expert's keyposes

    def sample(self, seed: int) -> TaskInstance:
        raise NotImplementedError

    def expert(self, inst: TaskInstance, world) -> Iterator[Segment]:
        raise NotImplementedError

    def success(self, world) -> SuccessResult:
        raise NotImplementedError

    # ---- physics hooks (defaults: nothing task-specific) -------------------------------
    def on_step(self, world, tcp: np.ndarray, gripper: np.ndarray) -> None:
        """Called at every simulation step after the generic grasp rules."""

    def constrain(self, world, body: Body, proposed: np.ndarray) -> np.ndarray | None:
        """Pose a held body may take given the pose its holders propose; None: the hold breaks."""
        return proposed

    # ---- the same mechanisms under contact physics (rotri_exec.tasks.physics) ----------
    def physics(self, inst: TaskInstance) -> dict:
        """{body name: BodyPhysics}: joints, masses, friction that differ from the defaults
        (a free body when movable, fixed when static, mass from the volume)."""
        return {}

    def adhesions(self, inst: TaskInstance) -> tuple:
        """Bodies that stick to what they touch (``Adhesion``), e.g. a tight lid."""
        return ()

    def on_physics(self, world) -> None:
        """Called after each motion in physics (``PhysicsWorld``): record in ``world.state``
        what the success predicate reads that physics does not keep (a latched button)."""

    def instruction(self, rng: np.random.Generator) -> str:
        if not self.phrasings:
            raise ConfigError(f"task {self.name!r} has no phrasings")
        return self.phrasings[int(rng.integers(len(self.phrasings)))]

    def rng(self, seed: int) -> np.random.Generator:
        """The task's random stream for a seed (independent of every other task's)."""
        return np.random.default_rng([int(seed), sum(map(ord, self.name))])
