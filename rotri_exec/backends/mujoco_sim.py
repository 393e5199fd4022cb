"""``MujocoSim``: a timed plan executed under MuJoCo's contact dynamics.

The plan is streamed as the xArm SDK streams it in servo mode: at each sample (the plan's
rate) the joint targets and the gripper commands are set, and physics runs at its own,
finer step until the next sample. The arms' actuators are the force-limited servos of
``robots/dual_xarm6.xml``; the streamed target carries the plan's velocity and
acceleration as feedforward (a PD servo with feedforward tracks a timed path the way a
position-controlled arm does), and gravity is compensated through the actuators.

What happened is read from the physics state, not from rules:

* tracking: the largest joint error and TCP position error against the plan's samples;
* contacts: every touching pair, with its deepest penetration and largest normal force;
* holds: an object is held by a gripper while both of its finger pads touch it (a pinch),
  or by both arms while their grippers press it from opposite sides (a squeeze), the two
  holds of :mod:`rotri_exec.grasping.holds` read from contacts (:func:`held_from_contacts`): a
  ``grasp`` event when that starts; ``release`` when it ends after the gripper opened or with
  the object resting on something again, ``slip`` when it ends in the air with the gripper
  still closed;
* drops: an object that falls more than ``drop_height`` below where it was let go;
* executed collisions: contacts that no plan should make -- robot with robot, robot with
  the table, an arm link (not the gripper) with an object.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from robots import mjcf
from robots import xarm6_description as D
from rotri_exec.backends.base import (
    Backend,
    Event,
    ExecutionReport,
    ExecutionStatus,
    validate_timed,
)
from rotri_exec.backends.mujoco_scene import TABLE, ObjectPhysics, scene_mjcf
from rotri_exec.exceptions import ConfigError
from rotri_exec.grasping.holds import HoldConfig, held_from_contacts
from rotri_exec.model import DualArmModel
from rotri_exec.types import ARMS, RobotStateIn, Scene, TimedTrajectory, as_array
from rotri_exec.validation import require

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is a dependency
    mujoco = None

log = logging.getLogger(__name__)

PAD_PARTS = ("finger1", "finger2")
GRIPPER_PARTS = ("gripper_body", *PAD_PARTS)
# a pad pinches when its contact normal is within the hold rule's grip cone of the closing axis
PINCH_COS = float(np.cos(HoldConfig().grip_cone))


@dataclass(frozen=True)
class MujocoConfig:
    """How a plan is run in physics.

    Attributes:
        timestep: physics step [s] (the plan's period must be a whole number of them).
        settle_s: physics time after the last sample with the last targets held [s], so
            that what was let go comes to rest before the state is read.
        start_tolerance: largest joint difference [rad] between the simulated state and a
            plan's first sample (a farther start is refused, as on the real arms).
        drop_height: an object that falls farther than this [m] below where it was let go
            is a ``drop``.
        feedforward: stream the plan's velocity and acceleration with the target.
        release_samples: a hold ends after its contacts have been missing for this many
            samples in a row (contacts flicker while pads settle on a surface).
        grasp_samples: a hold begins after its contacts have been there this many samples in a row.
        objects: mass density and friction of the scene's objects.
    """

    timestep: float = mjcf.TIMESTEP
    settle_s: float = 0.5
    start_tolerance: float = 0.01
    drop_height: float = 0.03
    feedforward: bool = True
    release_samples: int = 3
    grasp_samples: int = 3
    objects: ObjectPhysics = field(default_factory=ObjectPhysics)

    def __post_init__(self):
        require(self, positive=("timestep", "start_tolerance", "drop_height"), non_negative=("settle_s",),
                at_least_one=("release_samples", "grasp_samples"))


@dataclass
class _Contact:
    """The worst of one touching pair over an execution."""

    pair: tuple[str, str]
    kind: str  # "collision" (unexpected) or "contact"
    first_t: float
    depth: float = 0.0  # [m] deepest penetration (positive)
    force: float = 0.0  # [N] largest normal force
    samples: int = 0

    def to_dict(self) -> dict:
        return {"pair": list(self.pair), "kind": self.kind, "first_t": round(self.first_t, 4),
                "depth": self.depth, "force": self.force, "samples": self.samples}


@dataclass
class Motion:
    """One streamed motion: its rate, what it has seen so far (see :meth:`MujocoSim.advance`)."""

    rate_hz: float
    sub: int  # physics steps per sample
    names: list[str]  # the objects, sorted
    prev: np.ndarray  # the gripper command in force [2]
    k: int = 0  # samples streamed
    events: list = field(default_factory=list)
    contacts: dict = field(default_factory=dict)
    joint_err: float = 0.0
    tcp_err: float = 0.0


class MujocoSim(Backend):
    """The dual xArm6 and a scene's objects under MuJoCo physics.

    Args:
        model: the dual-arm model (its base placements and table place the physics model).
        scene: the objects (free bodies); default: none.
        config: :class:`MujocoConfig`.
        q0: [12] initial joints; None: adopt the first plan's start.
        gripper0: [2] initial openness (left, right).
        xml: a whole MJCF scene to run instead of ``scene``'s (a task's, from
            :func:`rotri_exec.tasks.physics.task_mjcf`), with ``bodies`` the names of its
            bodies that are objects (not robot, not table).
    """

    name = "mujoco"

    def __init__(self, model: DualArmModel, scene: Scene | None = None, config: MujocoConfig | None = None,
                 q0=None, gripper0=(1.0, 1.0), xml: str | None = None, bodies: tuple[str, ...] = ()):
        if mujoco is None:  # pragma: no cover
            raise ConfigError("MujocoSim needs the mujoco package")
        super().__init__()
        self.model = model
        self.config = config or MujocoConfig()
        self._scene = scene or Scene()
        self._q0 = None if q0 is None else as_array(q0, "q0", (12,))
        self._grip = as_array(gripper0, "gripper0", (2,)).copy()
        self._given = (xml, tuple(bodies)) if xml is not None else None
        self._observers: list = []
        self._build()

    def add_observer(self, fn) -> None:
        """Call ``fn(step, t)`` after every streamed sample (the physics state is current)."""
        self._observers.append(fn)

    # ---- model ---------------------------------------------------------------------
    def _build(self) -> None:
        if self._given is not None:
            self.xml, names = self._given
        else:
            self.xml = scene_mjcf(self.model, self._scene, self.config.objects)
            names = tuple(o.name for o in self._scene.objects)
        m = mujoco.MjModel.from_xml_string(self.xml)
        m.opt.timestep = self.config.timestep
        self.mj, self.data = m, mujoco.MjData(m)
        self._ref = mujoco.MjData(m)  # planned configuration, for the planned TCP
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
        arm_joints = [jid(f"{a}_{j.name}") for a in ARMS for j in D.JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in arm_joints])
        self._vadr = np.array([m.jnt_dofadr[j] for j in arm_joints])
        self._finger_adr = np.array([[m.jnt_qposadr[jid(f"{a}_{f}_joint")] for f in PAD_PARTS] for a in ARMS])
        aid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
        self._arm_act = np.array([aid(f"{a}_{j.name}") for a in ARMS for j in D.JOINTS])
        self._grip_act = np.array([aid(f"{a}_gripper") for a in ARMS])
        self._kp = m.actuator_gainprm[self._arm_act, 0].copy()
        self._kv = -m.actuator_biasprm[self._arm_act, 2].copy()
        self._tcp = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{a}_tcp") for a in ARMS])
        self._bodies = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in names}
        missing = [n for n, b in self._bodies.items() if b < 0]
        if missing:
            raise ConfigError(f"the MJCF scene has no bodies {missing}")
        # adhesion (a tight lid) is on from the start
        self._adhesion = [a for a in range(m.nu) if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_BODY]
        # who owns each geom: ("robot", arm, part) | ("table",) | ("object", name)
        owner = []
        names = set(self._bodies)
        for g in range(m.ngeom):
            gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or ""
            if gname == TABLE:
                owner.append(("table", None, TABLE))
            elif bname in names:
                owner.append(("object", None, bname))
            else:
                arm, _, part = bname.partition("_")
                owner.append(("robot", arm, part))
        self._owner = owner
        self._reset_state()

    def _reset_state(self) -> None:
        m, d = self.mj, self.data
        mujoco.mj_resetData(m, d)
        d.ctrl[self._adhesion] = 1.0
        q0 = self.model.home if self._q0 is None else self._q0
        d.qpos[self._qadr] = q0
        d.ctrl[self._arm_act] = q0
        for a in range(2):
            travel = mjcf.gripper_ctrl(self._grip[a])
            d.qpos[self._finger_adr[a]] = travel
            d.ctrl[self._grip_act[a]] = travel
        mujoco.mj_forward(m, d)
        self._started = self._q0 is not None
        self._free_since: dict[str, float] = {}  # object -> z where it was let go
        self._held: list[str | None] = [None, None]
        self._missing = [0, 0]  # samples each arm's hold has been missing from the contacts
        self._present = [0, 0]  # samples each arm's new hold has been in the contacts
        self._supported: set[str] = set()  # objects touching something not a gripper, at the last read
        self._dropped: dict[str, float] = {}  # object -> how far it fell [m]
        self.poses_now = self.object_poses  # object -> [7] at the last streamed sample (or the reset)

    # ---- Backend -------------------------------------------------------------------
    def _connect(self) -> None:
        log.debug("mujoco %s: %d bodies, %d geoms", mujoco.__version__, self.mj.nbody, self.mj.ngeom)

    def _disconnect(self) -> None:
        pass

    def current_state(self) -> RobotStateIn:
        return RobotStateIn.create(self.data.qpos[self._qadr].copy(), self._openness())

    @property
    def object_poses(self) -> dict[str, np.ndarray]:
        """Current world poses [7] (xyzw quaternion) of the scene's objects."""
        out = {}
        for n, b in self._bodies.items():
            w, x, y, z = self.data.xquat[b]
            q = np.array([x, y, z, w]) * (1 if w >= 0 else -1)
            out[n] = np.concatenate([self.data.xpos[b], q])
        return out

    @property
    def held(self) -> dict[str, str | None]:
        return dict(zip(ARMS, self._held))

    def object_contacts(self) -> list[tuple[str, str, np.ndarray]]:
        """The current contacts between two objects: (object, object, contact point [3])."""
        d = self.data
        out = []
        for i in range(d.ncon):
            c = d.contact[i]
            o1, o2 = self._owner[c.geom1], self._owner[c.geom2]
            if o1[0] == "object" and o2[0] == "object" and o1[2] != o2[2]:
                out.append((o1[2], o2[2], np.array(c.pos)))
        return out

    @property
    def drops(self) -> dict[str, float]:
        """Objects that fell farther than ``drop_height`` after they were let go: how far [m]."""
        return dict(self._dropped)

    def execute(self, timed: TimedTrajectory, scene: Scene | None = None) -> ExecutionReport:
        """Run a timed trajectory in physics. ``scene`` (if given) rebuilds the world with it."""
        validate_timed(timed)
        self._require_connected()
        wall0 = time.perf_counter()
        if scene is not None:
            self._scene, self._given = scene, None
            self._q0 = None
            self._build()
        N = len(timed.t)
        refused = self._refusal(timed.rate_hz)
        if refused:
            return ExecutionReport(ExecutionStatus.REFUSED_PLAN, self.name, refused, steps_planned=N)
        if not self._started:
            self._q0 = timed.q[0].copy()
            self._grip = timed.gripper[0].copy()
            self._reset_state()
        gap = float(np.abs(timed.q[0] - self.data.qpos[self._qadr]).max())
        if gap > self.config.start_tolerance:
            return ExecutionReport(ExecutionStatus.REFUSED_START, self.name,
                                   f"the plan starts {gap:.4f} rad from the simulated state "
                                   f"(tolerance {self.config.start_tolerance})", steps_planned=N)
        motion = self.start_motion(timed.rate_hz, timed.gripper[0])
        names = motion.names
        q_out, g_out = np.empty((N, 12)), np.empty((N, 2))
        poses = {n: np.empty((N, 7)) for n in names}
        held = np.full((N, 2), -1, dtype=int)
        for k in range(N):
            self.advance(motion, timed.q[k], timed.qd[k], timed.qdd[k], timed.gripper[k])
            q_out[k] = self.data.qpos[self._qadr]
            g_out[k] = self._openness()
            obj = self.poses_now  # read by the sample's hold update
            for n in names:
                poses[n][k] = obj[n]
            for a, h in enumerate(self._held):
                if h is not None:
                    held[k, a] = names.index(h)
        details = self.finish_motion(motion)
        for n in names:  # the rest pose after settling
            poses[n][-1] = self.poses_now[n]
        return ExecutionReport(ExecutionStatus.COMPLETED, self.name, None, timed.t - timed.t[0], timed.q.copy(),
                               timed.gripper.copy(), q_out, g_out, poses, held, motion.events, N,
                               time.perf_counter() - wall0, details)

    # ---- streaming, one sample at a time (what execute does; demonstrations use it) ----
    def _refusal(self, rate_hz: float) -> str | None:
        period = 1.0 / rate_hz
        sub = round(period / self.mj.opt.timestep)
        if sub < 1 or abs(sub * self.mj.opt.timestep - period) > 1e-9:
            return (f"the plan's period {period:g} s is not a whole number of physics steps "
                    f"({self.mj.opt.timestep:g} s)")
        return None

    def start_motion(self, rate_hz: float, gripper) -> Motion:
        """Begin streaming samples at ``rate_hz`` from the current state (gripper: the command
        in force)."""
        self._require_connected()
        refused = self._refusal(rate_hz)
        if refused:
            raise ConfigError(refused)
        self._pair_rec = {}  # geom pair -> its record in the motion's contacts
        return Motion(rate_hz, round(1.0 / rate_hz / self.mj.opt.timestep), sorted(self._bodies),
                      np.asarray(gripper, float).copy())

    def advance(self, motion: Motion, q, qd, qdd, gripper) -> None:
        """Stream one sample (joint target q [12] with its qd, qdd; gripper openness [2]) and run
        physics for one command period."""
        m, d = self.mj, self.data
        k, t = motion.k, motion.k / motion.rate_hz
        gripper = np.asarray(gripper, float)
        start, target = d.ctrl[self._arm_act].copy(), self._target(q, qd, qdd)
        d.ctrl[self._grip_act] = [mjcf.gripper_ctrl(g) for g in gripper]
        for a, arm in enumerate(ARMS):
            if gripper[a] != motion.prev[a]:
                motion.events.append(Event(t, k, "gripper", arm, None, f"{motion.prev[a]:.3f} -> {gripper[a]:.3f}"))
        sub = motion.sub
        for s in range(sub):
            # the controller moves to the latest target over one command period (servo mode:
            # the speed is the step size times the send rate)
            d.ctrl[self._arm_act] = start + (target - start) * ((s + 1) / sub)
            mujoco.mj_step(m, d)
            self._contacts(t, motion.contacts, forces=s == sub - 1)
        motion.joint_err = max(motion.joint_err, float(np.abs(d.qpos[self._qadr] - q).max()))
        motion.tcp_err = max(motion.tcp_err, self._tcp_error(q))
        self._holds(k, t, gripper, motion.prev, motion.events)
        motion.prev = gripper.copy()
        motion.k += 1
        for fn in self._observers:
            fn(k, t)

    def finish_motion(self, motion: Motion) -> dict:
        """Let things settle (``settle_s``, the last targets held) and report the motion:
        tracking, contacts, executed collisions, drops; its events are in ``motion.events``."""
        m, d = self.mj, self.data
        k, t_end = max(0, motion.k - 1), max(0, motion.k - 1) / motion.rate_hz
        sub = motion.sub
        for s in range(round(self.config.settle_s / m.opt.timestep)):
            mujoco.mj_step(m, d)
            self._contacts(t_end, motion.contacts, forces=s % sub == sub - 1)
            if s % sub == sub - 1:
                self._holds(k, t_end, motion.prev, motion.prev, motion.events)
        self._holds(k, t_end, motion.prev, motion.prev, motion.events)
        self._grip = self._openness()
        collisions = [c.to_dict() for c in motion.contacts.values() if c.kind == "collision"]
        for c in collisions:
            motion.events.append(Event(c["first_t"], round(c["first_t"] * motion.rate_hz), "collision", None, None,
                                       f"{c['pair'][0]} - {c['pair'][1]}: {1e3 * c['depth']:.1f} mm, "
                                       f"{c['force']:.1f} N"))
        return {"world": "mujoco", "mujoco": mujoco.__version__, "timestep": m.opt.timestep,
                "tracking": {"joint_max": motion.joint_err, "tcp_max": motion.tcp_err},
                "contacts": [c.to_dict() for c in motion.contacts.values()], "collisions": collisions,
                "drops": [{"object": n, "height": h} for n, h in sorted(self._dropped.items())]}

    # ---- one sample ----------------------------------------------------------------
    def _target(self, q, qd, qdd) -> np.ndarray:
        """The joint target streamed for a sample, with its velocity and acceleration as
        feedforward: the servo's force is kp (ctrl - q) - kv qd, so a target shifted by
        (kv qd_ref + M qdd_ref) / kp gives kp e + kv e_dot + M qdd_ref (gravity is compensated
        apart)."""
        target = np.array(q, float)
        if self.config.feedforward:
            m, d = self.mj, self.data
            acc = np.zeros(m.nv)
            acc[self._vadr] = qdd
            tau = np.zeros(m.nv)
            mujoco.mj_mulM(m, d, tau, acc)
            target += (self._kv * np.asarray(qd, float) + tau[self._vadr]) / self._kp
        return target

    def _openness(self) -> np.ndarray:
        travel = self.data.qpos[self._finger_adr[:, 0]]
        return np.clip(1.0 - travel / mjcf.FINGER_STROKE, 0.0, 1.0)

    def _tcp_error(self, q_ref: np.ndarray) -> float:
        r = self._ref
        r.qpos[:] = self.data.qpos
        r.qpos[self._qadr] = q_ref
        mujoco.mj_kinematics(self.mj, r)
        return float(np.linalg.norm(self.data.site_xpos[self._tcp] - r.site_xpos[self._tcp], axis=1).max())

    def _contacts(self, t: float, out: dict, forces: bool = True) -> None:
        """Fold the current contacts into ``out`` (pair -> worst depth, force, count). The
        normal forces are read only when ``forces`` (once per streamed sample: a call per
        contact); depths and pairs at every physics step."""
        m, d = self.mj, self.data
        n = d.ncon
        if n == 0:
            return
        g1, g2, dist = d.contact.geom1[:n], d.contact.geom2[:n], d.contact.dist[:n]
        force = np.zeros(6)
        for i in range(n):
            key = (int(g1[i]), int(g2[i]))
            rec = self._pair_rec.get(key)
            if rec is None or rec.pair not in out:
                o1, o2 = self._owner[key[0]], self._owner[key[1]]
                pair = tuple(sorted((self._label(o1), self._label(o2))))
                rec = out.get(pair) or _Contact(pair, "collision" if self._unexpected(o1, o2) else "contact", t)
                out[pair] = self._pair_rec[key] = rec
            depth = -float(dist[i])
            rec.depth = max(rec.depth, depth)
            if forces:
                mujoco.mj_contactForce(m, d, i, force)
                if abs(force[0]) > rec.force:
                    rec.force = float(abs(force[0]))
            rec.samples += 1

    @staticmethod
    def _label(owner) -> str:
        kind, arm, name = owner
        return f"{arm}_{name}" if kind == "robot" else name

    @staticmethod
    def _unexpected(o1, o2) -> bool:
        """Robot-robot, robot-table, an arm link (not the gripper) with an object."""
        kinds = {o1[0], o2[0]}
        if kinds == {"robot"}:
            return True
        if kinds == {"robot", "table"}:
            return True
        if kinds == {"robot", "object"}:
            part = o1[2] if o1[0] == "robot" else o2[2]
            return part not in GRIPPER_PARTS
        return False

    def _held_now(self) -> list[str | None]:
        """Per arm, the object it holds now, read from the contacts by the hold model
        (:func:`~rotri_exec.grasping.holds.held_from_contacts`): a pinch (both finger pads press
        the object across the closing axis, the fingers apart) or a squeeze (the grippers of both
        arms press it from opposite sides, nothing else touching it: they carry it)."""
        d = self.data
        pads = [[set(), set()], [set(), set()]]
        hands: dict[str, dict[str, np.ndarray]] = {}  # object -> arm -> summed normal, object to gripper
        other: set[str] = set()  # objects touched by something not a gripper
        closing = d.site_xmat[self._tcp].reshape(2, 3, 3)[:, :, 1]  # each TCP's y axis: the pads close along it
        for i in range(d.ncon):
            c = d.contact[i]
            n = np.asarray(c.frame[:3], float)  # from geom1 to geom2
            for g, h, sign in ((c.geom1, c.geom2, -1.0), (c.geom2, c.geom1, 1.0)):
                kind, arm, part = self._owner[g]
                okind, _, name = self._owner[h]
                if okind != "object":
                    continue
                if kind != "robot" or part not in GRIPPER_PARTS:
                    if kind != "robot":
                        other.add(name)
                    continue
                per_arm = hands.setdefault(name, {})
                per_arm[arm] = per_arm.get(arm, np.zeros(3)) + sign * n
                a = ARMS.index(arm)
                # a pad pinches when it presses across the closing axis (not with its tip)
                if part in PAD_PARTS and abs(float(n @ closing[a])) > PINCH_COS:
                    pads[a][PAD_PARTS.index(part)].add(name)
        self._supported = other
        return held_from_contacts(pads, hands, other, self._openness() * D.GRIPPER_MAX_OPENING)

    def _holds(self, k: int, t: float, cmd: np.ndarray, prev: np.ndarray, events: list) -> None:
        """Update who holds what from the pads' contacts; grasp / release / slip / drop events."""
        held = self._held_now()
        before = {h for h in self._held if h is not None}
        for a, arm in enumerate(ARMS):
            was = self._held[a]
            now = held[a]
            if now == was:
                self._missing[a] = self._present[a] = 0
                continue
            if now is not None and was is None:
                # likewise a hold begins once its contacts have been there `grasp_samples` in a row
                # (a ball's fingertip press flickers on and off the table before it is lifted)
                self._present[a] += 1
                if self._present[a] < self.config.grasp_samples:
                    continue
            self._present[a] = 0
            if was is not None and now is None:
                # contacts flicker while pads settle on a surface: a hold ends when it has been
                # missing for `release_samples` samples in a row
                self._missing[a] += 1
                if self._missing[a] < self.config.release_samples:
                    continue
            self._missing[a] = 0
            if was is not None:
                opened = cmd[a] > prev[a] or cmd[a] >= 0.5
                if opened:
                    events.append(Event(t, k, "release", arm, was, ""))
                elif was in self._supported:  # it rests on something again: set down, not lost
                    events.append(Event(t, k, "release", arm, was, "set down with the gripper closed"))
                else:
                    events.append(Event(t, k, "slip", arm, was, "the pads lost the object with the gripper closed"))
            if now is not None:
                how = "both hands press it" if held[1 - a] == now else "both pads press it"
                events.append(Event(t, k, "grasp", arm, now, how))
            self._held[a] = now
        holding = {h for h in self._held if h is not None}
        poses = self.poses_now = self.object_poses
        for name in before - holding:  # let go by every gripper: falls from here
            self._free_since[name] = float(poses[name][2])
        for name in holding:
            self._free_since.pop(name, None)
        for name, z0 in self._free_since.items():
            fell = z0 - float(poses[name][2])
            if fell > self.config.drop_height and fell > self._dropped.get(name, 0.0):
                new = name not in self._dropped
                self._dropped[name] = fell
                if not new:
                    continue
                events.append(Event(t, k, "drop", None, name, f"fell {1e3 * fell:.0f} mm after it was let go"))
