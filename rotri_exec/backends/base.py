"""The small interface every execution backend implements, and its report.

A backend executes a :class:`~rotri_exec.types.TimedTrajectory` (already checked after
timing, at the controller rate) and reports what it actually sent and observed:

>>> with KinematicSim(model, scene) as sim:
...     report = sim.execute(timed)
>>> report.status, report.events

Backends are named in a registry (``create_backend("sim", model, ...)``); the meshcat
playback of the visualisation package registers itself there as ``"meshcat"``, lazily,
so that ``rotri_exec.backends`` never imports meshcat.
"""

from __future__ import annotations

import abc
import enum
import importlib
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import InvalidInput, NotFound, RotriError
from rotri_exec.types import RobotStateIn, Scene, TimedTrajectory


class BackendError(RotriError):
    """A backend was used against its contract (not connected, connection failed)."""


class ExecutionStatus(enum.Enum):
    """One value per way an execution ends."""

    COMPLETED = "completed"  # every sample was sent
    REFUSED_START = "refused_start"  # the measured state is too far from the plan's start
    REFUSED_PLAN = "refused_plan"  # the plan breaks a backend limit (rate, step size, joint range)
    ABORTED_ERROR = "aborted_error"  # an arm reported an error; both arms were stopped
    INTERRUPTED = "interrupted"  # stopped on request (interrupt, stop()); both arms stopped


@dataclass(frozen=True)
class Event:
    """Something that happened during an execution.

    kind: ``grasp``, ``release``, ``drop`` (simulation), ``gripper`` (command sent),
    ``error``, ``stop``; arm: ``left``, ``right`` or None; object: a scene object or None.
    """

    t: float  # [s] since the start of the execution
    step: int  # sample index
    kind: str
    arm: str | None = None
    object: str | None = None
    detail: str = ""


@dataclass
class ExecutionReport:
    """What a backend actually sent, and what it observed.

    Attributes:
        status: how it ended; ``reason`` says why in a sentence.
        backend: the backend's name.
        t: [M] times [s] the samples were sent (planned times for a simulation).
        q_sent: [M, 12] joint commands sent [rad] (left joint1..6, right joint1..6).
        gripper_sent: [M, 2] openness commanded at each sent sample.
        q: [M, 12] joint state observed after each sample (the simulation's state; for
            the real arms the last measured state is read only at the start and end).
        gripper: [M, 2] gripper openness observed (a simulated gripper closed on an
            object stops at its width).
        objects: object name -> [M, 7] world pose after each sample (simulation).
        held: [M, 2] index into the sorted object names held by (left, right), -1 for none.
        events: what happened, in order.
        steps_planned: samples in the plan.
        wall_s: wall-clock time of the execution [s].
        details: what a backend measures beyond these (the physics backend: tracking error,
            contacts, executed collisions).
    """

    status: ExecutionStatus
    backend: str
    reason: str | None = None
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q_sent: np.ndarray = field(default_factory=lambda: np.zeros((0, 12)))
    gripper_sent: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 12)))
    gripper: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    objects: dict = field(default_factory=dict)
    held: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    events: list = field(default_factory=list)
    steps_planned: int = 0
    wall_s: float = 0.0
    details: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status is ExecutionStatus.COMPLETED

    @property
    def steps_sent(self) -> int:
        return len(self.t)

    @property
    def final_object_poses(self) -> dict[str, np.ndarray]:
        """Object name -> [7] world pose after the last sample (simulation)."""
        return {n: p[-1].copy() for n, p in self.objects.items() if len(p)}

    def events_of(self, kind: str) -> list:
        return [e for e in self.events if e.kind == kind]

    def summary(self) -> str:
        lines = [f"{self.backend}: {self.status.value}" + (f" ({self.reason})" if self.reason else ""),
                 f"  sent {self.steps_sent}/{self.steps_planned} samples in {self.wall_s:.3f} s"]
        for e in self.events:
            who = "/".join(x for x in (e.arm, e.object) if x)
            lines.append(f"  t={e.t:7.3f} s  step {e.step:>5}  {e.kind:<8} {who:<16} {e.detail}")
        return "\n".join(lines)


class Backend(abc.ABC):
    """connect / disconnect / context manager / current_state / execute.

    Subclasses implement ``_connect``, ``_disconnect``, ``current_state`` and ``execute``.
    """

    name = "backend"

    def __init__(self):
        self._connected = False

    @property
    def connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if not self._connected:
            self._connect()
            self._connected = True

    def disconnect(self) -> None:
        if self._connected:
            try:
                self._disconnect()
            finally:
                self._connected = False

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, exc_type, exc, tb):
        self.disconnect()
        return False

    def _require_connected(self) -> None:
        if not self._connected:
            raise BackendError(f"{self.name}: not connected (use connect() or a `with` block)")

    @abc.abstractmethod
    def _connect(self) -> None: ...

    @abc.abstractmethod
    def _disconnect(self) -> None: ...

    @abc.abstractmethod
    def current_state(self) -> RobotStateIn:
        """Measured joints [12] and gripper openness [2]."""

    @abc.abstractmethod
    def execute(self, timed: TimedTrajectory, scene: Scene | None = None) -> ExecutionReport:
        """Run a timed trajectory; return what was sent and observed."""


def validate_timed(timed: TimedTrajectory) -> None:
    """Contract checks shared by the backends (type, finiteness, uniform sampling)."""
    if not isinstance(timed, TimedTrajectory):
        raise InvalidInput("timed", f"expected a TimedTrajectory, got {type(timed).__name__}")
    if len(timed.t) == 0:
        raise InvalidInput("timed.t", "empty trajectory")
    for name in ("t", "q", "qd", "qdd", "gripper"):
        if not np.all(np.isfinite(getattr(timed, name))):
            raise InvalidInput(f"timed.{name}", "contains NaN or infinite values")
    if not (np.isfinite(timed.rate_hz) and timed.rate_hz > 0):
        raise InvalidInput("timed.rate_hz", f"must be > 0. Got {timed.rate_hz}")
    if len(timed.t) > 1 and np.abs(np.diff(timed.t) - 1.0 / timed.rate_hz).max() > 1e-6:
        raise InvalidInput("timed.t", f"samples are not uniformly spaced at 1/{timed.rate_hz:g} s")
    if np.any((timed.gripper < 0) | (timed.gripper > 1)):
        raise InvalidInput("timed.gripper", "openness must be in [0, 1]")


# ---- registry (the meshcat playback plugs in here) ---------------------------------
_REGISTRY: dict[str, str | type] = {
    "sim": "rotri_exec.backends.sim:KinematicSim",
    "mujoco": "rotri_exec.backends.mujoco_sim:MujocoSim",
    "xarm": "rotri_exec.backends.xarm:XArmPair",
    "meshcat": "rotri_exec.viz.playback:MeshcatPlayback",
}


def register_backend(name: str, target: str | type) -> None:
    """Register a backend class, or a lazy ``"module:Class"`` path, under a name."""
    if not isinstance(name, str) or not name:
        raise InvalidInput("name", "expected a non-empty string")
    _REGISTRY[name] = target


def backend_names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def backend_class(name: str) -> type:
    """The class registered under ``name`` (imported on first use)."""
    if name not in _REGISTRY:
        raise NotFound("backend", name, _REGISTRY)
    target = _REGISTRY[name]
    if isinstance(target, str):
        module, _, cls = target.partition(":")
        try:
            target = getattr(importlib.import_module(module), cls)
        except (ImportError, AttributeError) as exc:
            raise BackendError(f"backend {name!r} ({module}:{cls}) is not available: {exc}") from exc
    if not (isinstance(target, type) and issubclass(target, Backend)):
        raise BackendError(f"backend {name!r} is {target!r}, not a Backend subclass")
    return target


def create_backend(name: str, *args, **kwargs) -> Backend:
    """Instantiate a registered backend: ``create_backend("sim", model, scene)``."""
    return backend_class(name)(*args, **kwargs)
