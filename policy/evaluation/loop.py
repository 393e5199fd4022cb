"""The closed loop: at each decision the policy proposes, the executor plans, the world executes.

One episode (:func:`run_episode`): a fresh :class:`~rotri_exec.tasks.world.World` of the task
instance, the robot at home with open grippers. Each decision:

1. the policy proposes from the current state (a :class:`~rotri_exec.types.Proposal` of
   ``h_c`` dense TCP targets + keyposes inside the chunk);
2. the chunk is cut at its first keypose at dense index >= ``min_keypose_step`` (the whole
   chunk if none): the motion "until the next keypose";
3. ``executor`` mode: :meth:`rotri_exec.pipeline.Executor.plan` (IK, checks, projection, OMPL
   fallback, TOPPRA, final check); ``ik_only`` mode: the same call in the executor's
   ``Mode.IK_ONLY`` (IK, checks, TOPPRA and the final check, no projection or planning, and
   executed whatever the checks say: the executor's own contribution is the difference);
4. the timed trajectory is executed sample by sample in the world (grasp / hold / closure
   rules of the task), then the arms rest ``1 + dwell`` recording periods with the last
   gripper command (as the experts do after a gripper change);
5. the raw proposal's IK path is checked (collision, RoTri closure) -- what would have
   happened without the executor -- and so is the executed path, against the world's scene.

The episode ends at success (the task's predicate after a decision), after ``max_decisions``,
or in ``ik_only`` mode at an executed collision (a real arm stops there: a failure).
Infeasible plans and rejected proposals (the executor's input validation) execute nothing
and use up a decision; the next proposal draws new noise.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.budget import NEVER
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import ConfigError, RotriError
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.pipeline import Executor, Mode
from rotri_exec.spatial import canonicalize_quat, interpolate_pose
from rotri_exec.tasks.base import WORLDS
from rotri_exec.tasks.executor_backend import world_scene
from rotri_exec.tasks.physics_world import PhysicsWorld
from rotri_exec.tasks.world import CLOSED_BELOW, World, WorldConfig
from rotri_exec.timing import TimingConfig
from rotri_exec.types import (
    ARMS,
    ArmTrajectory,
    Keyposes,
    Proposal,
    Scene,
    TimedTrajectory,
)

log = logging.getLogger(__name__)
MODES = ("executor", "ik_only")


class EpisodeStatus(str, enum.Enum):
    SUCCESS = "success"
    BUDGET = "budget"  # max_decisions used up, the success predicate false
    COLLISION = "collision"  # ik_only: the executed path collided


class Outcome(str, enum.Enum):
    """What became of one proposal (one value per decision; the shares add up to 1)."""

    UNCHANGED = "unchanged"
    PROJECTED = "projected"
    REPLANNED = "replanned"
    INFEASIBLE = "infeasible"
    REJECTED = "rejected"  # the executor's input validation refused it (RotriError)
    IK_ONLY = "ik_only"  # executed without checks


@dataclass(frozen=True)
class EvalConfig:
    """Attributes:
        mode: ``executor`` (full pipeline) or ``ik_only``.
        max_decisions: decision budget per episode (None: the task's ``decision_budget``, about
            twice its expert's keyposes: 10 for the short tasks, 20 for handover and drawer).
        min_keypose_step: a keypose before this dense index does not end the motion.
        gripper_window: where the keypose head puts a gripper change at the cut keypose, the
            dense actions' own gripper change within this many steps of it ends the motion
            instead (0: off); see :func:`cut_at_keypose`.
        gripper_events: a motion ends at the next keypose that opens or closes a gripper, passing
            through keyposes that do not (pre-grasp waypoints); see :func:`cut_at_keypose`.
        gripper_debounce: dense gripper commands binarised, a change taking effect only when it
            holds this many steps (0: off); see :func:`debounce_grippers`.
        gripper_from_keyposes: the dense gripper commands come from the keypose head (each
            keypose's command from its dense index on); see :func:`grippers_from_keyposes`.
        snap_to_keypose: a motion that ends at a keypose ends at the keypose head's TCP poses (its
            last dense targets blended onto them); see :func:`snap_to_keypose`. A motion that
            ``gripper_window`` ends at the dense gripper change instead is not snapped.
        binary_gripper: the measured gripper state after a motion is what the world's binary
            grippers read (0 closed / 1 open, as the demonstrations record it) instead of the
            last continuous command (e.g. 0.3, never seen in training).
        dwell: rest after each motion [recording periods], as the experts.
        control_hz / record_hz / velocity / acceleration: the experts' timing (MotionConfig).
        plan_budget_s: the executor's wall-clock budget per plan (``ExecutorConfig.budget_s``).
        world: where the plans run: ``kinematic`` (the task's grasp and support rules) or
            ``mujoco`` (contact physics, :class:`~rotri_exec.tasks.physics_world.PhysicsWorld`).
        twin_mujoco: with ``world="kinematic"``, every executed plan also runs in a MuJoCo twin
            of the same instance (the policy sees the kinematic world), and the episode is
            judged in both: where the two worlds disagree on identical plans.
            Larger than the deployment default (5 s) so that success does not depend on the
            machine's load; planning times are reported per decision.
    """

    mode: str = "executor"
    max_decisions: int | None = None
    min_keypose_step: int = 3
    gripper_window: int = 0
    binary_gripper: bool = False
    gripper_events: bool = False
    gripper_debounce: int = 0
    gripper_from_keyposes: bool = False
    snap_to_keypose: bool = False
    dwell: int = 1
    control_hz: float = 100.0
    record_hz: float = 20.0
    velocity: float = 1.2
    acceleration: float = 5.0
    plan_budget_s: float = 30.0
    world: str = "kinematic"
    twin_mujoco: bool = False

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"`mode` must be one of {MODES}. Got {self.mode!r}")
        if self.world not in WORLDS:
            raise ConfigError(f"`world` must be one of {WORLDS}. Got {self.world!r}")
        if self.twin_mujoco and self.world != "kinematic":
            raise ConfigError("`twin_mujoco` runs a MuJoCo twin beside the kinematic world: it needs world='kinematic'")
        for k in ("gripper_window", "gripper_debounce"):
            if not (isinstance(getattr(self, k), int) and getattr(self, k) >= 0):
                raise ConfigError(f"`{k}` must be an integer >= 0. Got {getattr(self, k)!r}")
        for k in ("max_decisions", "min_keypose_step"):
            if k == "max_decisions" and self.max_decisions is None:
                continue
            if not (isinstance(getattr(self, k), int) and getattr(self, k) > 0):
                raise ConfigError(f"`{k}` must be an integer > 0. Got {getattr(self, k)!r}")
        if not (isinstance(self.dwell, int) and self.dwell >= 0):
            raise ConfigError(f"`dwell` must be an integer >= 0. Got {self.dwell!r}")
        for k in ("control_hz", "record_hz", "velocity", "acceleration", "plan_budget_s"):
            if not getattr(self, k) > 0:
                raise ConfigError(f"`{k}` must be > 0. Got {getattr(self, k)!r}")


@dataclass
class Decision:
    outcome: Outcome
    steps: int  # dense steps of the executed cut
    executed_samples: int
    policy_ms: float
    planning_ms: float
    raw_collision: bool | None  # None: no raw report (unreachable / rejected before IK)
    raw_closure: bool | None
    executed_collision: bool
    executed_closure: bool  # a bimanual hold broke during this decision
    reason: str = ""
    observe_ms: float = 0.0  # part of policy_ms spent rendering the observation (RoTri-Diff policies)
    executed_touch_mm: float = 0.0  # deepest allowed touch in the executed path (a hand on what it grasps)
    events: list[str] = field(default_factory=list)  # the world's events while executing, see :func:`event_text`
    raw_drop: bool | None = None  # the raw IK path lets go of an object in mid-air (check release_support)
    executed_drop: bool = False
    world_drop: bool = False  # the world let an object fall farther than CheckConfig.release_drop (the judge's view)
    # deepest contact the executed path started in and was allowed to leave (collision group start_contact)
    executed_start_contact_mm: float = 0.0
    tracking_mm: float | None = None  # physics: largest TCP tracking error of the executed motion
    # the trace of the decision: the world when the policy was asked (:func:`world_snapshot`) and the
    # raw proposal's keyposes before the cut (:func:`keypose_list`), for reading a failure afterwards
    state: dict = field(default_factory=dict)
    keyposes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["outcome"] = self.outcome.value
        return d


@dataclass
class EpisodeResult:
    task: str
    seed: int
    status: EpisodeStatus
    reason: str
    decisions: list[Decision] = field(default_factory=list)
    time_s: float = 0.0
    last_plan: object = None  # the last Plan with a path (for the failure HTML)
    last_proposal: object = None
    last_scene: object = None
    twin: dict | None = None  # the MuJoCo twin's verdict on the same plans: {success, reason, refused}

    @property
    def success(self) -> bool:
        return self.status is EpisodeStatus.SUCCESS

    def to_dict(self) -> dict:
        d = {"task": self.task, "seed": self.seed, "status": self.status.value, "reason": self.reason,
             "time_s": self.time_s, "decisions": [d.to_dict() for d in self.decisions]}
        if self.twin is not None:
            d["twin"] = self.twin
        return d


def event_text(e) -> str:
    """One world event as ``kind body [arm] [(detail)]``, e.g. ``grasp item left (top)``."""
    return " ".join(x for x in (e.kind, e.body, e.arm or "", f"({e.detail})" if e.detail else "") if x)


def _rounded(v) -> list:
    """Positions [m] / openness as a JSON list, to 0.1 mm."""
    return np.round(np.asarray(v, float), 4).tolist()


def world_snapshot(world, gripper) -> dict:
    """The world at a decision: TCP positions [left, right], the measured grippers, what each arm
    holds and every body's position."""
    return {"tcp": _rounded(world.tcp[:, :3]), "gripper": _rounded(gripper),
            "held": {a: world.held_by(a) for a in ARMS},
            "bodies": {n: _rounded(b.pose[:3]) for n, b in world.bodies.items()}}


def keypose_list(p: Proposal) -> list[dict]:
    """The proposal's keyposes: dense index, TCP positions [left, right] and gripper openness."""
    kp = p.keyposes
    if kp is None:
        return []
    return [{"index": int(i), "tcp": _rounded([kp.left.pose[k, :3], kp.right.pose[k, :3]]),
             "gripper": _rounded([kp.left.gripper[k], kp.right.gripper[k]])} for k, i in enumerate(kp.index)]


def _closed(openness) -> np.ndarray:
    """Openness -> closed flags, by the world's rule (``CLOSED_BELOW``)."""
    return np.asarray(openness) < CLOSED_BELOW


def _keypose_grippers(kp: Keyposes) -> np.ndarray:
    """[K, 2] keypose gripper openness (left, right)."""
    return np.stack([kp.left.gripper, kp.right.gripper], -1)


def _first_gripper_change(p: Proposal) -> int | None:
    """The first dense index whose gripper command (open / closed) differs from the measured
    start state on either arm, or None."""
    hit = np.flatnonzero((_closed(p.grippers()) != _closed(p.state.gripper)).any(-1))
    return int(hit[0]) if len(hit) else None


def debounce_grippers(p: Proposal, n: int) -> Proposal:
    """Binarised gripper commands (0 closed / 1 open) in which a change from the measured
    start state takes effect only when it holds for ``n`` consecutive dense steps (or to the end
    of the chunk): a one-sample blip of the dense head (e.g. "open" for the first sample of a
    chunk whose grippers hold the object) is not a command a gripper could follow in 10 ms."""
    if n <= 0:
        return p
    closed = _closed(p.grippers())  # [T, 2]
    T = len(closed)
    out = np.empty_like(closed)
    for a, s in enumerate(_closed(p.state.gripper)):
        for i in range(T):
            c = closed[i, a]
            if c != s and (closed[i:i + n, a] == c).all():
                s = c
            out[i, a] = s
    return p.with_grippers(np.where(out, 0.0, 1.0))


def grippers_from_keyposes(p: Proposal) -> Proposal:
    """Dense gripper commands taken from the keypose head: the measured start state until the
    first keypose, then each keypose's command (binarised) from its dense index on. Without
    keyposes the proposal is returned unchanged."""
    kp = p.keyposes
    if kp is None or not len(kp.index):
        return p
    idx = np.asarray(kp.index, int)
    order = np.argsort(idx, kind="stable")
    closed = np.repeat(_closed(p.state.gripper)[None], p.T, 0)
    for i, c in zip(idx[order], _closed(_keypose_grippers(kp))[order]):
        closed[max(i, 0):] = c
    return p.with_grippers(np.where(closed, 0.0, 1.0))


def snap_to_keypose(p: Proposal, blend: int = 4) -> Proposal:
    """``p`` (cut at a keypose) ending at that keypose's TCP poses: the last ``blend`` dense targets
    move onto it linearly in position (rotations slerped), so the dense head's lag behind its own
    keypose (a grasp closing a few centimetres short of where the keypose head puts it) is not
    executed. Unchanged when the chunk does not end at a keypose."""
    kp = p.keyposes
    if kp is None or not len(kp.index) or int(np.max(kp.index)) != p.T - 1:
        return p
    k = int(np.argmax(kp.index))
    arms = []
    for traj, target in ((p.left, kp.left.pose[k]), (p.right, kp.right.pose[k])):
        pose = np.array(traj.pose, float, copy=True)
        n = min(blend, p.T)
        tail = interpolate_pose(pose[p.T - n:], target, np.arange(1, n + 1) / n)
        pose[p.T - n:] = np.concatenate([tail[:, :3], canonicalize_quat(tail[:, 3:])], axis=1)
        arms.append(ArmTrajectory(pose, traj.gripper))
    return dataclasses.replace(p, left=arms[0], right=arms[1])


def cut_at_keypose(p: Proposal, min_step: int, gripper_window: int = 0, gripper_events: bool = False) -> Proposal:
    """The proposal up to (and including) its first keypose at dense index >= ``min_step``
    (with ``gripper_events``: its first such keypose whose gripper differs from the start
    state -- a grasp or release; keyposes that keep the grippers are passed through -- or the
    first keypose when none changes them).

    With ``gripper_window`` > 0 and a gripper change at that keypose (the keypose head's gripper
    differs from the start state), the motion ends at the dense actions' own first gripper
    change instead when it lies within ``gripper_window`` steps of the keypose: the keypose
    heuristic's definition (a gripper change is a keypose), and the dense head's pose and
    gripper then agree at the end of the motion (the two heads' timings can differ by a few
    steps; cutting before the dense gripper closes executes no grasp at all)."""
    T = p.T
    end = T - 1
    kp = p.keyposes
    if kp is not None and len(kp.index):
        first = min(min_step, T - 1)
        changes = (_closed(_keypose_grippers(kp)) != _closed(p.state.gripper)).any(-1)  # [K]
        later = [(int(i), bool(c)) for i, c in zip(kp.index, changes) if i >= first]
        ends = [i for i, c in later if c] if gripper_events else []
        if later:
            end = min(ends or [i for i, _ in later])
            changes_here = next(c for i, c in later if i == end)  # the first keypose at that index
            change = _first_gripper_change(p) if gripper_window > 0 and changes_here else None
            if change is not None and change >= first and abs(change - end) <= gripper_window:
                end = change
    return p.head(end + 1)


def released(scene, gripper0, threshold: float) -> Scene:
    """``scene`` without the holds of the arms whose gripper is open at the first sample: in IK-only
    mode nothing refuses such a proposal, the gripper opens and the world lets go (the checker would
    raise on the contradiction). The executor's own path never gets here: it rejects the proposal."""
    if scene is None:
        return scene
    is_open = np.asarray(gripper0) >= threshold  # the checker's rule
    held = {a: (None if is_open[i] else scene.held.get(a)) for i, a in enumerate(ARMS)}
    return scene if held == scene.held else Scene(scene.objects, held)


def _failed(report, name: str) -> bool | None:
    if report is None:
        return None
    c = report.check(name)
    return None if c is None else not c.passed


class ClosedLoop:
    """Runs episodes of one task with one policy (``propose(ctx) -> Proposal``, see :mod:`.policies`)."""

    def __init__(self, task, model: DualArmModel | None = None, config: EvalConfig | None = None, executor=None):
        self.task = task
        self.model = model or DualArmModel.load()
        self.cfg = c = config or EvalConfig()
        if c.max_decisions is None:
            self.cfg = c = dataclasses.replace(c, max_decisions=task.decision_budget)
        self.executor = executor or Executor(self.model, ExecutorConfig(budget_s=c.plan_budget_s, timing=TimingConfig(
            velocity=c.velocity, acceleration=c.acceleration, rate_hz=c.control_hz)))
        self.sub = round(c.control_hz / c.record_hz)

    def run_episode(self, policy, seed: int) -> EpisodeResult:
        t0 = time.perf_counter()
        c, model = self.cfg, self.model
        inst = self.task.sample(seed)
        q, grip = model.home.copy(), np.ones(2)
        if c.world == "mujoco":
            world = PhysicsWorld(self.task, inst, model, q0=q)
        else:
            world = World(self.task, inst.bodies, table_z=model.table_top_z if np.isfinite(model.table_top_z) else 0.0,
                          config=WorldConfig())
            world.tcp = tcp_poses(model, q[None])[0]
            world.step(world.tcp, grip)
        twin = PhysicsWorld(self.task, inst, model, q0=q) if c.twin_mujoco else None
        twin_refused = None
        policy.reset(self, inst, world)
        res = EpisodeResult(self.task.name, seed, EpisodeStatus.BUDGET, "")
        for k in range(c.max_decisions):
            scene = world_scene(world)
            state = world_snapshot(world, grip)
            tp = time.perf_counter()
            prop = policy.propose(world, q, grip, scene, k)
            policy_ms = 1e3 * (time.perf_counter() - tp)
            raw_keyposes = keypose_list(prop)
            if c.gripper_from_keyposes:
                prop = grippers_from_keyposes(prop)
            prop = debounce_grippers(prop, c.gripper_debounce)
            prop = cut_at_keypose(prop, c.min_keypose_step, c.gripper_window, c.gripper_events)
            if c.snap_to_keypose:
                prop = snap_to_keypose(prop)
            d, timed, plan = self._plan(prop, scene, policy_ms)
            d.state, d.keyposes = state, raw_keyposes
            d.observe_ms = float(getattr(policy, "last", {}).get("observe_ms", 0.0))
            if plan is not None and (plan.timed is not None or plan.path is not None):  # the last drawable plan
                res.last_plan, res.last_proposal, res.last_scene = plan, prop, scene
            if timed is not None:
                gap = float(np.abs(timed.q[0] - q).max())
                if gap > 1e-6:  # the world would jump there: only with ExecutorConfig(anchor_start=False)
                    log.warning("decision %d: the plan starts %.4f rad from the state (not anchored)", k, gap)
                q, grip, d = self._execute(world, timed, scene, d)
                if twin is not None and twin_refused is None:
                    rep = twin.execute(timed)
                    if not rep.ok:  # physics went elsewhere: the twin stops following the plans
                        twin_refused = f"decision {k}: {rep.reason}"
            res.decisions.append(d)
            if c.mode == "ik_only" and d.executed_collision:
                res.status, res.reason = EpisodeStatus.COLLISION, f"decision {k}: executed path collided"
                break
            ok = self.task.success(world)
            if ok:
                res.status, res.reason = EpisodeStatus.SUCCESS, ok.reason
                break
            res.reason = ok.reason
        if twin is not None:
            verdict = self.task.success(twin)
            res.twin = {"world": "mujoco", "success": bool(verdict), "reason": verdict.reason,
                        "refused": twin_refused}
            twin.close()
        res.time_s = time.perf_counter() - t0
        return res

    def _plan(self, prop: Proposal, scene, policy_ms: float):
        ex = self.executor
        tp = time.perf_counter()
        if self.cfg.mode == "ik_only":
            return self._ik_only(prop, scene, policy_ms, tp)
        try:
            plan = ex.plan(prop, scene=scene)
        except RotriError as e:
            return Decision(Outcome.REJECTED, prop.T, 0, policy_ms, 1e3 * (time.perf_counter() - tp), None, None,
                            False, False, str(e)), None, None
        ms = 1e3 * (time.perf_counter() - tp)
        raw = plan.report_before
        if raw is None:  # unreachable: check the raw IK path anyway (outside the planning time)
            try:
                raw = ex.check(prop, scene=scene)
            except RotriError:
                raw = None
        out = Outcome(plan.status.value) if plan.status.value in Outcome._value2member_map_ else Outcome.INFEASIBLE
        d = Decision(out, prop.T, 0, policy_ms, ms, _failed(raw, "collision"), _failed(raw, "rotri_closure"),
                     False, False, plan.reason or "", raw_drop=_failed(raw, "release_support"))
        return d, (plan.timed if plan.feasible else None), plan

    def _ik_only(self, prop: Proposal, scene, policy_ms: float, tp: float):
        """The baseline: the executor's ``ik_only`` mode (its IK, checks, timing and final check,
        refusing nothing, no budget), executed whatever its verdict; where TOPPRA refused the IK
        path, its waypoints are played at the proposal's rate."""
        ex = self.executor
        anchored, _ = ex.anchor(prop, prop.state)  # the plan's first sample: its grippers decide what is let go
        scene = released(scene, anchored.grippers()[0], ex.checker.cfg.grasp_threshold)
        plan = ex.plan(prop, scene=scene, deadline=NEVER, mode=Mode.IK_ONLY)
        timed = plan.timed
        if timed is None:  # TOPPRA refused the raw path: play the IK waypoints at the proposal's rate
            q = plan.path
            dt = prop.dt or 1.0 / self.cfg.record_hz
            timed = TimedTrajectory(np.arange(len(q)) * dt, q, np.gradient(q, dt, axis=0), np.zeros_like(q),
                                    plan.gripper_path, 1.0 / dt)
        ms = 1e3 * (time.perf_counter() - tp)
        raw = plan.report_before
        d = Decision(Outcome.IK_ONLY, anchored.T, 0, policy_ms, ms, _failed(raw, "collision"),
                     _failed(raw, "rotri_closure"), False, False, plan.reason or "",
                     raw_drop=_failed(raw, "release_support"))
        return d, timed, None

    def _execute(self, world, timed: TimedTrajectory, scene, d: Decision):
        """Run the timed trajectory in the world (then rest), and judge what was executed: the
        checker on the executed path, the world's events. In physics the executed collisions are
        the contacts physics made, and the measured joints are the next plan's start."""
        n0 = len(world.events)
        q, g = timed.q, timed.gripper
        if isinstance(world, PhysicsWorld):
            rep = world.execute(timed)
            d.executed_samples = rep.steps_sent
            d.tracking_mm = 1e3 * float(rep.details["tracking"]["tcp_max"])
            collided = bool(rep.details.get("collisions"))  # what physics touched
            q_end = world.q.copy()
        else:
            tcp = tcp_poses(self.model, q)
            for i in range(1, len(q)):
                world.step(tcp[i], g[i])
            rest = (1 + self.cfg.dwell) * self.sub
            for _ in range(rest):
                world.step(tcp[-1], g[-1])
            d.executed_samples = len(q) - 1 + rest
            collided = None  # the checker on the executed path decides
            q_end = q[-1].copy()
        executed = self.executor.checker.evaluate(timed.as_joint_trajectory(),
                                                   released(scene, g[0], self.executor.checker.cfg.grasp_threshold), None)
        d.executed_collision = bool(_failed(executed, "collision")) if collided is None else collided
        d.executed_drop = bool(_failed(executed, "release_support"))
        col = executed.check("collision")
        d.executed_touch_mm = 1e3 * float(col.details.get("approach_touch_depth", 0.0)) if col is not None else 0.0
        starts = col.details.get("start_contacts", []) if col is not None else []
        d.executed_start_contact_mm = 1e3 * max((c["depth"] for c in starts), default=0.0)
        new = world.events[n0:]
        d.executed_closure = any(e.kind == "hold_broken" for e in new)
        d.events = [event_text(e) for e in new]
        fell = self.executor.checker.cfg.release_drop
        d.world_drop = any(e.kind == "drop" and (e.height or 0.0) > fell for e in new)
        grip = world.gripper_state if self.cfg.binary_gripper else np.asarray(g[-1], float).copy()
        return q_end, grip, d
