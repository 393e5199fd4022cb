"""Kinematic simulation: the embedded default backend.

It steps a timed trajectory sample by sample with perfect joint tracking and moves the
scene's objects by simple rules:

* grasp: a gripper closing on an object the hold rule says it pinches
  (:mod:`rotri_exec.grasping.holds`, the rule the executor's checks use) holds it once the
  fingers have closed to its width there; the object then moves rigidly with the TCP, and the
  fingers stop at its width;
* release: a holding gripper opening wider than the object lets it go;
* an object resting on the top face of an object a gripper picks up rides on it (the grasp
  schedule's rule, :mod:`rotri_exec.grasping.carry`) until that face tilts beyond
  ``carry_tilt_limit``;
* an object that was held and is let go (released or dropped) falls straight down onto
  the table (it keeps its x, y and orientation) -- a kinematic rule, not a physics engine;
  objects that were never moved stay where the scene puts them (on the table, or on a
  support the scene does not model, such as a stand);
* both hands, holding nothing, that press an object from opposite sides squeeze it (the same
  hold rule); the squeeze ends, and the object drops, when the hands part or press it out;
* an object held by both grippers is a rigid closed chain: if the relative pose of the
  two TCPs drifts from the one at the grasp by more than the tolerance (2 mm / 1 degree),
  the object is dropped; when one gripper of a bimanual pinch opens, the other holds it.

It records joint states, gripper openness, object poses, what is held, and the events.
Observers (e.g. a meshcat viewer) can watch every step through :meth:`add_observer`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rotri_exec.backends.base import (
    Backend,
    Event,
    ExecutionReport,
    ExecutionStatus,
    validate_timed,
)
from rotri_exec.geometry.convert import coal_shape
from rotri_exec.grasping.carry import riders, tilt_of
from rotri_exec.grasping.fingers import between_fingers, half_height
from rotri_exec.grasping.holds import HoldConfig, grip_width, pinch, squeeze_of, squeezed
from rotri_exec.kinematics import ArmKinematics
from rotri_exec.model import GRIPPER_MAX_OPENING, DualArmModel
from rotri_exec.spatial import matrix_to_pose, pose_to_matrix, rotation_angle
from rotri_exec.types import ARMS, RobotStateIn, Scene, TimedTrajectory, as_array
from rotri_exec.validation import require

log = logging.getLogger(__name__)

Observer = Callable[[int, float, np.ndarray, np.ndarray, dict], None]
"""observer(step, t, q [12], gripper [2], {object name: 4x4 world placement})"""


@dataclass(frozen=True)
class SimConfig:
    """Rules of the kinematic simulation.

    Attributes:
        closure_tolerance: drift [m] of the TCP-to-TCP position that drops a bimanual hold.
        closure_angle_tolerance: drift [rad] of the TCP-to-TCP rotation that drops it.
        finger_slack: how far [m] beyond the open fingers an object may reach and still
            count as between them, and how much wider than an object a gripper must open
            to release it.
        start_tolerance: largest joint difference [rad] between the simulated state and a
            plan's first sample (a farther start is refused, as on the real arms).
        realtime: pace the steps at the plan's rate (for watching), else run at once.
        contact_tol: an object this close [m] above a held object's top face rides on it.
        carry_tilt_limit: a rider falls off when its support tilts beyond this [rad].
    """

    closure_tolerance: float = 0.002
    closure_angle_tolerance: float = float(np.deg2rad(1.0))
    finger_slack: float = 0.002
    start_tolerance: float = 0.01
    realtime: bool = False
    contact_tol: float = 0.001
    carry_tilt_limit: float = float(np.deg2rad(10.0))

    def __post_init__(self):
        require(self, positive=("closure_tolerance", "closure_angle_tolerance", "finger_slack", "start_tolerance",
                                "carry_tilt_limit"), non_negative=("contact_tol",))


@dataclass
class _Hold:
    obj: str
    grasp: np.ndarray  # 4x4 object placement in the TCP frame
    width: float  # [m] between the fingers
    squeeze: bool = False  # pressed between both hands: the gripper's command does not release it


class KinematicSim(Backend):
    """Kinematic dual-arm simulation with grasp, release and drop rules.

    Args:
        model: the dual-arm model (TCP kinematics, table height).
        scene: objects and initial holds; default: none.
        config: the rules; default :class:`SimConfig()`.
        q0: [12] initial joints; None: adopt the first plan's start.
        gripper0: [2] initial openness (left, right).
    """

    name = "sim"

    def __init__(self, model: DualArmModel, scene: Scene | None = None, config: SimConfig | None = None,
                 q0=None, gripper0=(1.0, 1.0)):
        super().__init__()
        self.model = model
        self.config = config or SimConfig()
        self._kin = [ArmKinematics(base=model.base_placements[a]) for a in ARMS]
        self._q = None if q0 is None else as_array(q0, "q0", (12,))
        self._grip = as_array(gripper0, "gripper0", (2,)).copy()
        self._observers: list[Observer] = []
        self._scene = scene or Scene()
        self._poses: dict[str, np.ndarray] = {}
        self._holds: list[_Hold | None] = [None, None]
        self._closure: dict[str, np.ndarray] = {}  # object -> 4x4 left TCP -> right TCP at the grasp
        self._pending_holds = True
        self._load_scene(self._scene)

    # ---- Backend -------------------------------------------------------------------
    def _connect(self) -> None:
        log.debug("kinematic simulation ready")

    def _disconnect(self) -> None:
        pass

    def add_observer(self, fn: Observer) -> None:
        """Call ``fn(step, t, q, gripper, placements)`` after every simulated step."""
        self._observers.append(fn)

    def current_state(self) -> RobotStateIn:
        q = self.model.home if self._q is None else self._q
        return RobotStateIn.create(q, self._grip)

    @property
    def object_poses(self) -> dict[str, np.ndarray]:
        """Current world poses [7] of the scene's objects."""
        return {n: matrix_to_pose(T) for n, T in self._poses.items()}

    @property
    def held(self) -> dict[str, str | None]:
        return {a: (h.obj if h else None) for a, h in zip(ARMS, self._holds)}

    def execute(self, timed: TimedTrajectory, scene: Scene | None = None) -> ExecutionReport:
        """Simulate a timed trajectory. ``scene`` (if given) resets the objects and holds."""
        validate_timed(timed)
        self._require_connected()
        wall0 = time.perf_counter()
        if scene is not None:
            self._load_scene(scene)
        N = len(timed.t)
        if self._q is not None:
            gap = float(np.abs(timed.q[0] - self._q).max())
            if gap > self.config.start_tolerance:
                return ExecutionReport(ExecutionStatus.REFUSED_START, self.name,
                                       f"the plan starts {gap:.4f} rad from the simulated state "
                                       f"(tolerance {self.config.start_tolerance})", steps_planned=N)
        tcp = self._tcp_placements(timed.q)  # [N, 2, 4, 4]
        if self._pending_holds:
            self._init_holds(tcp[0], timed.gripper[0])
        names = sorted(self._poses)
        q_out, g_out = timed.q.copy(), np.empty((N, 2))
        poses = {n: np.empty((N, 7)) for n in names}
        held = np.full((N, 2), -1, dtype=int)
        events: list[Event] = []
        prev_cmd = timed.gripper[0].copy()
        for k in range(N):
            t = float(timed.t[k] - timed.t[0])
            cmd = timed.gripper[k]
            self._follow(tcp[k], k, t, events)
            self._check_closure(tcp[k], k, t, events)
            for a, arm in enumerate(ARMS):
                if cmd[a] != prev_cmd[a]:
                    events.append(Event(t, k, "gripper", arm, None, f"{prev_cmd[a]:.3f} -> {cmd[a]:.3f}"))
                self._gripper_rules(a, cmd[a], prev_cmd[a], tcp[k], k, t, events)
            self._squeeze_rules(cmd, tcp[k], k, t, events)
            prev_cmd = cmd.copy()
            self._settle_free(k, t, events)
            self._grip = np.array([max(cmd[a], (h.width / GRIPPER_MAX_OPENING) if h else 0.0)
                                   for a, h in enumerate(self._holds)])
            g_out[k] = self._grip
            for n in names:
                poses[n][k] = matrix_to_pose(self._poses[n])
            for a, h in enumerate(self._holds):
                if h is not None:
                    held[k, a] = names.index(h.obj)
            for fn in self._observers:
                fn(k, t, timed.q[k], self._grip.copy(), dict(self._poses))
            if self.config.realtime:
                lag = wall0 + t - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
        self._q = timed.q[-1].copy()
        return ExecutionReport(ExecutionStatus.COMPLETED, self.name, None, timed.t - timed.t[0], timed.q.copy(),
                               timed.gripper.copy(), q_out, g_out, poses, held, events, N,
                               time.perf_counter() - wall0)

    # ---- rules ---------------------------------------------------------------------
    def _load_scene(self, scene: Scene) -> None:
        self._scene = scene
        self._riders = {}
        self._poses = {o.name: pose_to_matrix(o.pose) for o in scene.objects}
        self._holds = [None, None]
        self._closure = {}
        self._moved: set[str] = set()  # objects held at some point: unsupported once let go
        self._riders: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}  # rider -> (carrier, rel, face normal)
        self._pending_holds = True

    def _shape(self, name: str):
        return self._scene.object(name).shape

    def _tcp_placements(self, q: np.ndarray) -> np.ndarray:
        out = np.empty((len(q), 2, 4, 4))
        for a, arm in enumerate(ARMS):
            out[:, a] = self._kin[a].fk(q[:, self.model.arm_slice(arm)])
        return out

    def _init_holds(self, tcp0: np.ndarray, grip0: np.ndarray) -> None:
        """Holds given by the scene: the grasp transform is taken at the plan's start."""
        self._pending_holds = False
        for a, arm in enumerate(ARMS):
            name = self._scene.held.get(arm)
            if name is None:
                continue
            T = self._poses[name]
            width = between_fingers(self._shape(name), T, tcp0[a], GRIPPER_MAX_OPENING, self.config.finger_slack)
            self._holds[a] = _Hold(name, np.linalg.solve(tcp0[a], T),
                                   width if width is not None else float(grip0[a]) * GRIPPER_MAX_OPENING)
            self._pick_up(name)
        both = self._holds[0] and self._holds[1] and self._holds[0].obj == self._holds[1].obj
        if both:
            self._closure[self._holds[0].obj] = np.linalg.solve(tcp0[0], tcp0[1])

    def _follow(self, tcp: np.ndarray, k: int = 0, t: float = 0.0, events: list | None = None) -> None:
        """Held objects move with the first (left before right) gripper holding them, and what rides
        on them with them until their top face tilts beyond the carry limit (then it falls off)."""
        for a in (1, 0):  # left last, so that it wins for a bimanual hold
            h = self._holds[a]
            if h is not None:
                self._poses[h.obj] = tcp[a] @ h.grasp
        held = {h.obj for h in self._holds if h is not None}
        for name, (carrier, rel, n) in list(self._riders.items()):
            if carrier not in held:  # set down with its carrier: it stays where it is
                del self._riders[name]
                continue
            if float(tilt_of(self._poses[carrier][:3, :3], n)) > self.config.carry_tilt_limit:
                del self._riders[name]
                if events is not None:
                    events.append(Event(t, k, "fell_off", None, name, f"{carrier} tilted"))
                continue
            self._poses[name] = self._poses[carrier] @ rel

    def _pick_up(self, name: str) -> None:
        """``name`` is now held: what rests on its top face rides on it (the grasp schedule's rule)."""
        self._moved.add(name)
        names = list(self._poses)
        k = names.index(name)
        free = {j for j, n in enumerate(names)
                if n != name and n not in self._riders and all(h is None or h.obj != n for h in self._holds)}
        shapes = [self._shape(n) for n in names]
        found = riders(k, shapes, np.stack([self._poses[n] for n in names]), free, self.config.contact_tol,
                       self.config.carry_tilt_limit)
        for j, (rel, n) in found.items():
            self._riders[names[j]] = (name, rel, n)
            self._moved.add(names[j])

    def _holders(self, name: str) -> list[int]:
        return [a for a, h in enumerate(self._holds) if h is not None and h.obj == name]

    def _gripper_rules(self, a, cmd, prev, tcp, k, t, events) -> None:
        arm, h = ARMS[a], self._holds[a]
        opening = cmd * GRIPPER_MAX_OPENING
        if h is not None:
            if not h.squeeze and opening > h.width + self.config.finger_slack:
                self._release(a, k, t, events)
            return
        if cmd >= prev:
            return
        # closing: the fingers hold what the hold rule says they pinch, once they reach its width
        names = list(self._poses)
        if not names:
            return
        shapes = [self._shape(n) for n in names]
        hold = HoldConfig()
        k = pinch(tcp[a], prev * GRIPPER_MAX_OPENING, shapes, [coal_shape(s) for s in shapes],
                  np.stack([self._poses[n] for n in names]), hold)
        if k < 0:
            return
        name = names[k]
        width = grip_width(shapes[k], self._poses[name], tcp[a], prev * GRIPPER_MAX_OPENING, hold)
        if width is None or opening >= width:
            return
        self._holds[a] = _Hold(name, np.linalg.solve(tcp[a], self._poses[name]), width)
        self._riders.pop(name, None)  # picked off what it rode on
        self._pick_up(name)
        events.append(Event(t, k, "grasp", arm, name, f"width {width * 1e3:.1f} mm"))
        if len(self._holders(name)) == 2:
            self._closure[name] = np.linalg.solve(tcp[0], tcp[1])
            events.append(Event(t, k, "grasp", None, name, "bimanual hold: closure recorded"))

    def _squeeze_rules(self, cmd, tcp, k, t, events) -> None:
        """Both hands free: they squeeze what they press from opposite sides (the hold rule); a
        squeeze ends when the hands part or press it out (a drop)."""
        hold = HoldConfig()
        openings = (cmd[0] * GRIPPER_MAX_OPENING, cmd[1] * GRIPPER_MAX_OPENING)
        h = self._holds[0]
        if h is not None and h.squeeze:
            sq = squeeze_of(tcp, openings, self._shape(h.obj), self._poses[h.obj], hold)
            if not sq.keeps(hold):
                self._holds = [None, None]
                self._closure.pop(h.obj, None)
                events.append(Event(t, k, "drop", None, h.obj, f"the hands let the squeeze go (press "
                                                               f"{1e3 * sq.total:.1f} mm)"))
            return
        names = list(self._poses)
        if not names or any(x is not None for x in self._holds):
            return
        i = squeezed(tcp, openings, [self._shape(n) for n in names], np.stack([self._poses[n] for n in names]), hold)
        if i < 0:
            return
        name = names[i]
        for a in range(2):
            self._holds[a] = _Hold(name, np.linalg.solve(tcp[a], self._poses[name]), openings[a], squeeze=True)
            events.append(Event(t, k, "grasp", ARMS[a], name, "squeeze"))
        self._riders.pop(name, None)
        self._pick_up(name)
        self._closure[name] = np.linalg.solve(tcp[0], tcp[1])
        events.append(Event(t, k, "grasp", None, name, "bimanual hold: closure recorded"))

    def _release(self, a, k, t, events) -> None:
        name = self._holds[a].obj
        self._holds[a] = None
        events.append(Event(t, k, "release", ARMS[a], name))
        self._closure.pop(name, None)  # the other gripper's pinch holds it alone

    def _check_closure(self, tcp, k, t, events) -> None:
        for name, C0 in list(self._closure.items()):
            C = np.linalg.solve(tcp[0], tcp[1])
            dp = float(np.linalg.norm(C[:3, 3] - C0[:3, 3]))
            dth = float(rotation_angle(matrix_to_pose(C)[3:], matrix_to_pose(C0)[3:]))
            if dp > self.config.closure_tolerance or dth > self.config.closure_angle_tolerance:
                del self._closure[name]
                self._holds = [None if (h is not None and h.obj == name) else h for h in self._holds]
                events.append(Event(t, k, "drop", None, name,
                                    f"closure drifted {dp * 1e3:.2f} mm / {np.rad2deg(dth):.2f} deg"))

    def _settle_free(self, k, t, events) -> None:
        """Objects let go (held before, held by nothing now) fall straight down onto the table."""
        table_z = self.model.table_top_z
        if not np.isfinite(table_z):
            return
        held = {h.obj for h in self._holds if h is not None}
        for name, T in self._poses.items():
            if name in held or name in self._riders or name not in self._moved:
                continue
            rest = table_z + half_height(self._shape(name), T[:3, :3])
            if T[2, 3] > rest + 1e-4:
                events.append(Event(t, k, "land", None, name, f"fell {(T[2, 3] - rest) * 1e3:.1f} mm"))
                T = T.copy()
                T[2, 3] = rest
                self._poses[name] = T
