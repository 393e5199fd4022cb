"""Kinematic world of a task: grasp, hold, release, drop and ride rules, step by step.

The rules (kinematic, no dynamics, honest about what breaks):

* What is held is decided by the one model of holds (:mod:`rotri_exec.grasping.holds`), the same
  rules the executor's checks use: a gripper that closes (openness crosses 0.5) with a movable
  body's part between its pads, fitting between the open fingers, pinches the body; both hands,
  holding nothing, that press one body from opposite sides squeeze it. The body then follows the
  (left) TCP rigidly.
* A body pinched by both grippers is a closed chain: it breaks (the body drops) when the relative
  pose of the TCPs drifts from its value at the second grasp by more than ``closure_pos_tol`` /
  ``closure_rot_tol``. A squeezed body is let go when the hands part (a release, as a gripper
  opening is) and breaks out of the hold when they press it too deep; the grippers' commands do
  not release it.
* Opening a gripper releases a pinch; a body with no holder drops straight down onto the
  highest support under its centre (the table or a body's support face) and lies flat
  (its yaw is kept). A body resting on another body's support rides with it until that
  support tilts beyond ``tilt_limit``; then it falls off onto the table.
* Task hooks add what is specific (a drawer's rail, a button, a lid).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.geometry.convert import coal_shape
from rotri_exec.grasping.holds import HoldConfig, opening_of, pinch, squeeze_of, squeezed
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.tasks.base import Body, Task, yaw_quat
from rotri_exec.tasks.fastpose import angle as rotation_angle
from rotri_exec.tasks.fastpose import pinv as pose_inv
from rotri_exec.tasks.fastpose import pmul as pose_mul
from rotri_exec.tasks.fastpose import prel as relative_pose
from rotri_exec.tasks.fastpose import qrot as quat_rotate
from rotri_exec.tasks.fastpose import tilt as _tilt
from rotri_exec.types import ARMS
from rotri_exec.validation import require

log = logging.getLogger(__name__)
CLOSED_BELOW = HoldConfig().closed_below  # openness below this counts as closed
REST_GAP = 0.001  # [m] a resting body floats this far above its support (contacts stay non-penetrating)


@dataclass(frozen=True)
class WorldConfig:
    """Tolerances of the kinematic rules.

    Attributes:
        closure_pos_tol: relative TCP position drift that breaks a bimanual hold [m].
        closure_rot_tol: relative TCP rotation drift that breaks a bimanual hold [rad].
        tilt_limit: tilt of a support beyond which what rides on it falls off [rad].
        hold: the hold rules' tolerances (the executor's checks use the same defaults).
    """

    closure_pos_tol: float = 0.01
    closure_rot_tol: float = np.deg2rad(3.0)
    tilt_limit: float = np.deg2rad(10.0)
    hold: HoldConfig = field(default_factory=HoldConfig)

    def __post_init__(self):
        require(self, positive=("closure_pos_tol", "closure_rot_tol", "tilt_limit"))


@dataclass
class Event:
    step: int  # simulation step
    kind: str  # grasp, release, drop, closure_broken, fell_off, ...
    body: str
    arm: str | None = None
    detail: str = ""
    height: float | None = None  # drop: how far the body fell [m]


def tilt(q: np.ndarray) -> float:
    """Angle [rad] between a body's z axis and world z."""
    return _tilt(q)


def yaw_of(q: np.ndarray) -> float:
    x = quat_rotate(q, np.array([1.0, 0.0, 0.0]))
    return float(np.arctan2(x[1], x[0]))


class World:
    """Bodies of a task instance and the rules that move them.

    Args:
        task: the task (its hooks).
        bodies: the instance's bodies (copied).
        table_z: height of the table top [m].
    """

    def __init__(self, task: Task, bodies: dict[str, Body], table_z: float = 0.0,
                 config: WorldConfig = WorldConfig()):
        self.task = task
        self.cfg = config
        self.bodies = {k: b.copy() for k, b in bodies.items()}
        self.table_z = table_z
        self.grasp = {arm: None for arm in ARMS}  # arm -> (body, T_tcp_body [7])
        self.closure: dict[str, np.ndarray] = {}  # body -> left^-1 right at the second grasp
        self.riders: dict[str, tuple[str, np.ndarray]] = {}  # rider -> (support body, T_support_rider)
        self.events: list[Event] = []
        self.state: dict = {}  # task-specific state (pressed buttons, ...)
        self.step_index = 0
        self._closed = np.zeros(2, bool)
        self._opening = np.full(2, opening_of(1.0))
        self.squeezed: dict[str, int] = {}  # body -> index of its part the hands squeeze
        self.tcp = np.zeros((2, 7))
        for name in self.bodies:
            self._settle_support(name)
        self.initial = self.poses()  # body -> [7] at the start

    # ---- queries -------------------------------------------------------------------
    def holders(self, body: str) -> tuple[str, ...]:
        return tuple(a for a in ARMS if self.grasp[a] is not None and self.grasp[a][0] == body)

    def held_by(self, arm: str) -> str | None:
        g = self.grasp[arm]
        return None if g is None else g[0]

    @property
    def gripper_state(self) -> np.ndarray:
        """What the grippers' sensors read [2] (openness, left, right): the simulation's grippers
        are binary, so 0.0 once a command below ``CLOSED_BELOW`` has closed them, else 1.0."""
        return np.where(self._closed, 0.0, 1.0)

    def poses(self) -> dict[str, np.ndarray]:
        return {k: b.pose.copy() for k, b in self.bodies.items()}

    def emit(self, kind: str, body: str, arm: str | None = None, detail: str = "", height: float | None = None) -> None:
        self.events.append(Event(self.step_index, kind, body, arm, detail, height))
        log.debug("step %d: %s %s %s %s", self.step_index, kind, body, arm or "", detail)

    # ---- the step ------------------------------------------------------------------
    def step(self, tcp: np.ndarray, gripper: np.ndarray) -> None:
        """Advance one simulation step with TCP poses [2, 7] and gripper openness [2]."""
        self.tcp = np.asarray(tcp, float)
        gripper = np.asarray(gripper, float)
        closed = gripper < self.cfg.hold.closed_below
        for a, arm in enumerate(ARMS):
            body = self.held_by(arm)
            if body is not None and body in self.squeezed:
                continue  # the hands press it whatever their grippers do
            if closed[a] and not self._closed[a]:
                self._try_grasp(a, arm)
            elif not closed[a] and self._closed[a] and body is not None:
                self.release(arm)
        self._closed = closed
        self._opening = np.array([opening_of(x) for x in gripper])
        if self.grasp["left"] is None and self.grasp["right"] is None:
            self._try_squeeze()
        self.task.on_step(self, self.tcp, gripper)
        self._move_held()
        self._move_riders()
        self.step_index += 1

    def _parts(self) -> list[tuple[str, int, object, np.ndarray]]:
        """(body, part index, part shape, part placement [4, 4]) of every movable body's parts."""
        return [(name, i, part.shape, pose_to_matrix(P)) for name, b in self.bodies.items() if b.movable
                for i, (part, P) in enumerate(zip(b.parts, b.part_poses()))]

    def _try_grasp(self, a: int, arm: str) -> None:
        """The gripper of ``arm`` has just closed: it pinches what is between its pads."""
        parts = self._parts()
        if not parts:
            return
        tcp = pose_to_matrix(self.tcp[a])
        k = pinch(tcp, self._opening[a], [p[2] for p in parts], [coal_shape(p[2]) for p in parts],
                  np.stack([p[3] for p in parts]), self.cfg.hold)
        if k >= 0:
            self.attach(arm, parts[k][0], site=f"pinch {parts[k][2].type}")

    def _try_squeeze(self) -> None:
        """Both hands are free: they squeeze a body they press from opposite sides."""
        parts = self._parts()
        if not parts:
            return
        tcp = np.stack([pose_to_matrix(t) for t in self.tcp])
        k = squeezed(tcp, tuple(self._opening), [p[2] for p in parts], np.stack([p[3] for p in parts]),
                     self.cfg.hold)
        if k >= 0:
            body, i, shape, P = parts[k]
            sq = squeeze_of(tcp, tuple(self._opening), shape, P, self.cfg.hold)
            self.squeezed[body] = i
            self.attach("left", body, site=f"squeeze, press {1e3 * sq.total:.1f} mm")
            self.attach("right", body, site="squeeze")

    def attach(self, arm: str, body: str, site: str = "") -> None:
        """``arm`` holds ``body`` from now on (its current pose relative to the TCP)."""
        a = ARMS.index(arm)
        b = self.bodies[body]
        self.grasp[arm] = (body, relative_pose(self.tcp[a], b.pose))
        self.riders.pop(body, None)
        if len(self.holders(body)) == 2:
            self.closure[body] = relative_pose(self.tcp[0], self.tcp[1])
        self.emit("grasp", body, arm, site)

    def release(self, arm: str, drop: bool = True) -> None:
        body = self.held_by(arm)
        if body is None:
            return
        self.grasp[arm] = None
        self.closure.pop(body, None)
        self.squeezed.pop(body, None)
        self.emit("release", body, arm)
        if drop and not self.holders(body):
            self.drop(body)

    def break_hold(self, body: str, reason: str) -> None:
        for arm in self.holders(body):
            self.grasp[arm] = None
        self.closure.pop(body, None)
        self.squeezed.pop(body, None)
        self.emit("hold_broken", body, detail=reason)
        self.drop(body)

    def _move_held(self) -> None:
        for name, b in self.bodies.items():
            hs = self.holders(name)
            if not hs:
                continue
            if name in self.squeezed:
                part = b.parts[self.squeezed[name]]
                tcp = np.stack([pose_to_matrix(t) for t in self.tcp])
                # the squeezed part where the left TCP carries the body this step
                carried = pose_mul(self.tcp[ARMS.index(hs[0])], self.grasp[hs[0]][1])
                P = pose_to_matrix(pose_mul(carried, part.offset))
                sq = squeeze_of(tcp, tuple(self._opening), part.shape, P, self.cfg.hold)
                if not sq.keeps(self.cfg.hold):
                    press = (f"press {1e3 * sq.total:.1f} mm (left {1e3 * sq.press[0]:.1f}, "
                             f"right {1e3 * sq.press[1]:.1f})")
                    if sq.total > self.cfg.hold.press_max:  # pressed out of the hands: a broken hold
                        self.break_hold(name, f"squeezed out: {press}")
                    else:  # the hands parted: they let go of it (as a gripper opening does)
                        self.squeezed.pop(name)
                        self.release("left", drop=False)
                        self.release("right")
                    continue
            elif len(hs) == 2:
                rel = relative_pose(self.tcp[0], self.tcp[1])
                c = self.closure[name]
                dp = float(np.linalg.norm(rel[:3] - c[:3]))
                dr = float(rotation_angle(rel[3:], c[3:]))
                if dp > self.cfg.closure_pos_tol or dr > self.cfg.closure_rot_tol:
                    self.break_hold(name, f"closure drifted {1e3 * dp:.1f} mm / {np.rad2deg(dr):.1f} deg")
                    continue
            a = ARMS.index(hs[0])
            proposed = pose_mul(self.tcp[a], self.grasp[hs[0]][1])
            new = self.task.constrain(self, b, proposed)
            if new is None:
                self.break_hold(name, "constraint violated")
                continue
            b.pose = new

    def _move_riders(self) -> None:
        for rider, (sup, rel) in list(self.riders.items()):
            s = self.bodies[sup]
            if tilt(s.pose[3:]) > self.cfg.tilt_limit:
                self.riders.pop(rider)
                self.emit("fell_off", rider, detail=f"{sup} tilted {np.rad2deg(tilt(s.pose[3:])):.1f} deg")
                self.drop(rider, exclude=sup)
                continue
            self.bodies[rider].pose = pose_mul(s.pose, rel)

    # ---- dropping ------------------------------------------------------------------
    def support_height(self, xy: np.ndarray, below: float, exclude: tuple[str, ...] = ()):
        """Highest support (name or 'table', z) under ``xy`` whose top is below ``below``."""
        best = ("table", self.table_z)
        for name, b in self.bodies.items():
            if b.support is None or name in exclude:
                continue
            c, hx, hy = b.support
            if tilt(b.pose[3:]) > self.cfg.tilt_limit:
                continue
            top = pose_mul(b.pose, np.concatenate([c, [0, 0, 0, 1]]))
            local = quat_rotate(np.array([-b.pose[3], -b.pose[4], -b.pose[5], b.pose[6]]), np.r_[xy, top[2]] - top[:3])
            if abs(local[0]) <= hx and abs(local[1]) <= hy and best[1] < top[2] <= below + 1e-6:
                best = (name, float(top[2]))
        return best

    def drop(self, body: str, exclude: str | None = None) -> None:
        """``body`` falls straight down and lies flat on what is below it."""
        b = self.bodies[body]
        bottom = b.pose[2] - b.bottom
        sup, z = self.support_height(b.pose[:2], bottom + 0.005, exclude=(body,) + ((exclude,) if exclude else ()))
        b.pose = np.concatenate([[b.pose[0], b.pose[1], z + REST_GAP + b.bottom], yaw_quat(yaw_of(b.pose[3:]))])
        self.emit("drop", body, detail=f"onto {sup}", height=max(0.0, float(bottom - z - REST_GAP)))
        if sup != "table":
            self.riders[body] = (sup, pose_mul(pose_inv(self.bodies[sup].pose), b.pose))

    def _settle_support(self, name: str) -> None:
        """At the start, a body lying on another's support face rides on it."""
        b = self.bodies[name]
        sup, z = self.support_height(b.pose[:2], b.pose[2] - b.bottom + 0.002, exclude=(name,))
        if sup != "table" and abs(b.pose[2] - b.bottom - z) < 0.003 and self.bodies[sup].movable:
            self.riders[name] = (sup, relative_pose(self.bodies[sup].pose, b.pose))
