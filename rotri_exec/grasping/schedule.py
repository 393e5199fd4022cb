"""Grasp phases along a joint trajectory: which object each gripper holds, and how.

An arm grasps when its gripper closes (openness falls below ``grasp_threshold``) with an
object between its fingers (the object's signed distance to the finger-pad region is at
most ``grasp_slack``); it releases when the gripper opens again. The grasp transform
``T_tcp_obj = TCP^-1 * object`` is fixed at grasp time: the object then follows the TCP.
When both arms hold the same object the chain is closed (bimanual hold); the object
follows the left TCP and the right arm's drift is what the RoTri closure check measures.
Free objects resting on the top face of a grasped object are carried by it (:mod:`.carry`), and
so are the objects rigidly attached to it (``Scene.attached``: the other parts of its body),
which never fall off; what rests on those rides along too. A grasp of a part of a body that
the other gripper holds by another part is a hold of that body (its held part stands for it):
a bimanual hold whose closure the RoTri check measures.
Both hands holding nothing that press one object from opposite sides squeeze it (:mod:`.holds`):
the squeeze begins at the first step the rule holds once the hands have stopped pressing in (the
press no longer grows), is a bimanual hold from there (the object follows the left TCP, the
closure is checked), ignores the grippers' commands, and ends where the hands part (``"slip"``
event: the rule no longer keeps it).
In the steps just before an arm closes on an object (its TCP within ``approach_distance``
of where it closes, the gripper open) the arm *approaches* that object, and likewise in the
steps just after it lets go of one (the retreat) and, from the start, for an object between
its fingers that it does not hold: the collision check allows its hand a bounded touch
of that object (``CheckConfig.grasp_approach_depth``; :func:`approach_steps`).
"""

from __future__ import annotations

import dataclasses
import enum
import logging
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import InvalidInput, ObjectNotFound, ShapeError
from rotri_exec.geometry.convert import coal_shape
from rotri_exec.geometry.fk import JointFK
from rotri_exec.model import GRIPPER_MAX_OPENING, DualArmModel
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import ARMS, JointTrajectory, Scene

from .carry import riders, tilt_of
from .holds import HoldConfig, between_pads, pinch, squeeze_of, squeeze_totals

log = logging.getLogger(__name__)



class GraspPhase(enum.IntEnum):
    NONE = 0  # nothing held
    LEFT = 1  # only the left gripper holds an object
    RIGHT = 2  # only the right gripper holds an object
    BOTH = 3  # both hold the same object: a closed kinematic chain
    SEPARATE = 4  # each gripper holds a different object



@dataclass
class GraspSchedule:
    """Per step: what each arm holds and the grasp transforms.

    Attributes:
        names: object names, sorted (indices below refer to this order, as in episodes).
        held: [T, 2] index of the object held by (left, right), -1 for none.
        grasp: [T, 2, 4, 4] TCP^-1 * object of the current hold (identity where none).
        object_poses: [T, N, 4, 4] world pose of every object at every step.
        phase: [T] :class:`GraspPhase`.
        events: ``{"step", "arm", "event", "object"}`` in order; event "grasp"|"release" (arm
            "left"|"right"), or "carry"|"set_down"|"fell_off" (arm None; ``"carrier"``: the
            held object it rides on).
        carrier: [T, N] index of the held object each object rides on, -1 for none.
        carry: [T, N, 4, 4] carrier^-1 * object of the current ride (identity where none).
        approaching: [T, 2] index of the object each arm's hand may touch, -1 for none
            (the approach before a grasp, the retreat after a release: see :func:`approach_steps`).
    """

    names: tuple[str, ...]
    held: np.ndarray
    grasp: np.ndarray
    object_poses: np.ndarray
    phase: np.ndarray
    events: list = field(default_factory=list)
    carrier: np.ndarray | None = None
    carry: np.ndarray | None = None
    approaching: np.ndarray | None = None

    def __post_init__(self):
        T, N = len(self.held), len(self.names)
        if self.carrier is None:
            self.carrier = np.full((T, N), -1, dtype=int)
        if self.carry is None:
            self.carry = np.tile(np.eye(4), (T, N, 1, 1))
        if self.approaching is None:
            self.approaching = np.full((T, 2), -1, dtype=int)

    def __len__(self) -> int:
        return len(self.held)

    def held_at(self, t: int) -> dict:
        """``{"left": (name, T_tcp_obj [4, 4]) | None, "right": ...}`` at step t."""
        out = {}
        for a, arm in enumerate(ARMS):
            k = int(self.held[t, a])
            out[arm] = None if k < 0 else (self.names[k], self.grasp[t, a].copy())
        return out

    def carried_at(self, t: int) -> dict:
        """``{name: (carrier name, T_carrier_obj [4, 4])}`` of the objects riding at step t."""
        return {self.names[j]: (self.names[int(self.carrier[t, j])], self.carry[t, j].copy())
                for j in np.flatnonzero(self.carrier[t] >= 0)}

    def approaching_at(self, t: int) -> dict:
        """``{arm: name}`` of the objects the arms are about to grasp at step t (may be empty)."""
        return {arm: self.names[int(k)] for arm, k in zip(ARMS, self.approaching[t]) if k >= 0}

    def acting_end(self, last: int) -> int:
        """The last step a holding run ending at ``last`` acts on: the step after it. A gripper acts
        at rest at the step whose command changes (TOPP-RA ends its segments there; the world steps
        the same way), so the hands move into a release still holding."""
        return min(last + 1, len(self) - 1)

    def intervals(self, carried: bool = False) -> list[tuple[int, int, GraspPhase, tuple[int, int]]]:
        """Maximal runs of constant holding: (first step, last step, phase, held pair).

        ``carried``: also start a run where what rides on a held object or what an arm
        approaches changes (the collision layouts need that; the closure drift is measured
        per holding run).
        """
        T = len(self)
        change = np.zeros(T, dtype=bool)
        change[0] = True
        if T > 1:
            change[1:] = (np.any(self.held[1:] != self.held[:-1], axis=1)
                          | np.any(self.grasp[1:] != self.grasp[:-1], axis=(1, 2, 3)))
            if carried and self.names:
                change[1:] |= (np.any(self.carrier[1:] != self.carrier[:-1], axis=1)
                               | np.any(self.carry[1:] != self.carry[:-1], axis=(1, 2, 3))
                               | np.any(self.approaching[1:] != self.approaching[:-1], axis=1))
        starts = np.flatnonzero(change)
        ends = np.append(starts[1:] - 1, T - 1)
        return [(int(a), int(b), GraspPhase(int(self.phase[a])), (int(self.held[a, 0]), int(self.held[a, 1])))
                for a, b in zip(starts, ends)]

    def object_pose(self, name: str, t: int) -> np.ndarray:
        if name not in self.names:
            raise ObjectNotFound(name, self.names)
        return self.object_poses[t, self.names.index(name)].copy()




_FK: dict = {}


def _fk_of(model: DualArmModel) -> JointFK:
    hit = _FK.get(id(model))
    if hit is None or hit[0] is not model:
        _FK.clear()
        hit = _FK[id(model)] = (model, JointFK(model))
    return hit[1]


def grasp_schedule(model: DualArmModel, traj: JointTrajectory, scene: Scene | None,
                   threshold: float = 0.5, slack: float = 0.005, tcp: np.ndarray | None = None,
                   contact_tol: float = 0.001, tilt_limit: float = np.deg2rad(10.0),
                   approach_distance: float = 0.02, hold: HoldConfig | None = None) -> GraspSchedule:
    """Grasp phases of a trajectory in a scene (see the module docstring).

    Args:
        threshold, slack: the pinch rule's ``closed_below`` and ``pad_slack`` (they override
            ``hold``'s: one value per concept, the checks config's).
        tcp: optional [T, 2, 4, 4] TCP placements of ``traj.q`` (computed when not given).
        contact_tol: an object within this signed distance [m] of a grasped object's top
            face (and above it) rides on it (:mod:`.carry`).
        tilt_limit: a rider falls off when its support tilts beyond this [rad].
        approach_distance: the steps before a grasp (after a release) whose TCP is within
            this distance [m] of the TCP at the grasp (release) may touch the object (0: none).
        hold: the other tolerances of the hold rules (:class:`~.holds.HoldConfig`).
    Raises:
        ObjectNotFound: ``scene.held`` names an object that is not in the scene.
        InvalidInput: a held object at the start while that gripper is open (unless both hands
            squeeze it); bad gripper data.
    """
    hcfg = dataclasses.replace(hold or HoldConfig(), closed_below=threshold, pad_slack=slack)
    scene = scene or Scene()
    q = np.asarray(traj.q, float)
    g = np.asarray(traj.gripper, float)
    T = len(q)
    if g.shape != (T, 2):
        raise ShapeError("trajectory.gripper", f"[{T}, 2]", g.shape)
    if not np.all(np.isfinite(g)):
        raise InvalidInput("trajectory.gripper", "contains NaN or infinite values")
    if tcp is None:
        tcp = _fk_of(model).tcp(q)  # [T, 2, 4, 4]
    if not scene.names:  # nothing to hold
        return GraspSchedule((), np.full((T, 2), -1, dtype=int), np.tile(np.eye(4), (T, 2, 1, 1)),
                             np.zeros((T, 0, 4, 4)), np.zeros(T, dtype=int), [])
    run = _Stepper(scene, g, tcp, hcfg, contact_tol, tilt_limit)
    H, G, P, C, Rel = run.run()
    phase = np.where(H[:, 0] < 0, np.where(H[:, 1] < 0, GraspPhase.NONE, GraspPhase.RIGHT),
                     np.where(H[:, 1] < 0, GraspPhase.LEFT,
                              np.where(H[:, 0] == H[:, 1], GraspPhase.BOTH, GraspPhase.SEPARATE))).astype(int)
    at_start = {}
    for a in range(2 if approach_distance > 0 else 0):  # an object between the fingers at the start, not held
        if H[0, a] < 0:
            k = between_pads(tcp[0, a], run.geoms, P[0], slack)
            if k >= 0:
                at_start[a] = k
    return GraspSchedule(run.names, H, G, P, phase, run.events, C, Rel,
                         approach_steps(run.events, run.names, H, tcp, approach_distance, ~run.closed, at_start))


class _Stepper:
    """The hold rules stepped along one trajectory: what each hand holds, what rides on it.

    The trajectory is cut into segments at the grippers' events and at the steps where a squeeze
    begins or ends or a rider falls off; inside a segment nothing changes hands, so held objects
    follow their TCP (the left one for a bimanual hold) and riders their carrier, vectorised.
    """

    def __init__(self, scene: Scene, gripper: np.ndarray, tcp: np.ndarray, cfg: HoldConfig,
                 contact_tol: float, tilt_limit: float):
        self.scene, self.tcp, self.cfg = scene, tcp, cfg
        self.contact_tol, self.tilt_limit = contact_tol, tilt_limit
        self.names = tuple(sorted(scene.names))
        objs = [scene.object(n) for n in self.names]
        self.shapes = [o.shape for o in objs]
        self.geoms = [coal_shape(o.shape) for o in objs]
        self.reach = np.array([o.shape.bounding_radius for o in objs]) + 0.05  # farther, a hand touches nothing
        self.pose = np.stack([pose_to_matrix(o.pose) for o in objs])  # [N, 4, 4] now
        self.gripper = gripper
        self.closed = gripper < cfg.closed_below  # [T, 2]
        self.opening = np.clip(gripper, 0.0, 1.0) * GRIPPER_MAX_OPENING  # [T, 2] m (holds.opening_of)
        self.group = [{self.names.index(m) for m in scene.rigid_group(n)} for n in self.names]
        self.held = [-1, -1]
        self.grasp = [np.eye(4), np.eye(4)]
        self.squeezing = False  # the two hands hold held[0] == held[1] by pressing it
        self.carried: dict[int, tuple[int, np.ndarray, np.ndarray | None]] = {}  # rider -> (carrier,
        #                                                   T_carrier_rider, n in carrier; None: attached)
        self.events: list = []

    # ---- what changes hands ------------------------------------------------------------------
    def event(self, t: int, arm: str | None, kind: str, k: int, **extra) -> None:
        self.events.append({"step": int(t), "arm": arm, "event": kind, "object": self.names[k], **extra})

    def openings(self, t: int) -> tuple[float, float]:
        return float(self.opening[t, 0]), float(self.opening[t, 1])

    def start_holds(self) -> None:
        """The holds the scene gives at step 0 (two parts of one body: one hold of it)."""
        names, tcp, g = self.names, self.tcp, self.gripper
        given = {a: (self.scene.held or {}).get(arm) for a, arm in enumerate(ARMS)}
        for h in given.values():
            if h is not None and h not in names:
                raise ObjectNotFound(h, names)
        if given[0] is not None and given[0] == given[1]:
            k = names.index(given[0])
            self.squeezing = squeeze_of(tcp[0], self.openings(0), self.shapes[k], self.pose[k], self.cfg).keeps(self.cfg)
        for a, arm in enumerate(ARMS):
            h = given[a]
            if h is None:
                continue
            if not self.closed[0, a] and not self.squeezing:
                raise InvalidInput(f"scene.held.{arm}", f"{arm} holds {h!r} at the start but its gripper is "
                                   f"open ({g[0, a]:g} >= grasp threshold {self.cfg.closed_below:g})")
            k = names.index(h)
            if not self.squeezing and between_pads(tcp[0, a], [self.geoms[k]], self.pose[k:k + 1],
                                                   self.cfg.pad_slack) < 0:
                log.warning("scene says %s holds %r but it is not between the fingers at step 0", arm, h)
            if a == 1 and self.held[0] >= 0 and names[self.held[0]] in self.scene.rigid_group(h):
                k = self.held[0]  # two parts of one body: a bimanual hold of it, its closure checked
            self.held[a] = k
            self.grasp[a] = np.linalg.inv(tcp[0, a]) @ self.pose[k]
        for k in dict.fromkeys(h for h in self.held if h >= 0):
            self.pick_up(k, 0)

    def pick_up(self, k: int, t: int) -> None:
        """From step t, what is attached to the newly grasped object k moves with it rigidly (never
        falls off: ``n`` None), and objects resting on k or on those ride on it."""
        free = {j for j in range(len(self.names)) if j not in self.held and j not in self.carried}
        inv = np.linalg.inv(self.pose[k])
        for j in sorted(self.group[k] & free):
            self.carried[j] = (k, inv @ self.pose[j], None)
            self.event(t, None, "carry", j, carrier=self.names[k])
        body = [k, *sorted(self.group[k] & free)]
        for j, (rel, n) in riders(k, self.shapes, self.pose, free - set(body), self.contact_tol, self.tilt_limit,
                                  supports=body).items():
            self.carried[j] = (k, rel, n)
            self.event(t, None, "carry", j, carrier=self.names[k])

    def put_down(self, j: int, t: int, why: str) -> None:
        k = self.carried.pop(j)[0]
        self.event(t, None, why, j, carrier=self.names[k])

    def let_go(self, k: int, t: int) -> None:
        """Nobody holds k any more: what rides on it stays where it is."""
        if k not in self.held:
            for j in [j for j, c in self.carried.items() if c[0] == k]:
                self.put_down(j, t, "set_down")

    def act(self, t: int) -> None:
        """At a segment's first step: the objects are where their holders took them, then the
        grippers act (a pinch's release; a pinch where a gripper closes)."""
        tcp = self.tcp
        for a in (1, 0):
            if self.held[a] >= 0:
                self.pose[self.held[a]] = tcp[t, a] @ self.grasp[a]
        for j, (k, rel, _) in self.carried.items():
            self.pose[j] = self.pose[k] @ rel
        if self.squeezing:  # the hands press the object whatever their grippers do
            return
        for a, arm in enumerate(ARMS):
            was, now = self.closed[t - 1, a], self.closed[t, a]
            if was and not now and self.held[a] >= 0:
                k = self.held[a]
                self.event(t, arm, "release", k)
                self.held[a], self.grasp[a] = -1, np.eye(4)
                self.let_go(k, t)
            elif now and not was:
                k = pinch(tcp[t, a], self.opening[t - 1, a], self.shapes, self.geoms, self.pose, self.cfg)
                if k >= 0 and k in self.carried and self.carried[k][2] is None:
                    # a part of a body held by its other part: a hold of the body (the other
                    # hand's part represents it; a bimanual hold whose closure is checked)
                    k = self.carried[k][0]
                if k >= 0:
                    new = k not in self.held
                    if k in self.carried:  # picked off its carrier
                        self.put_down(k, t, "set_down")
                    self.held[a] = k
                    self.grasp[a] = np.linalg.inv(tcp[t, a]) @ self.pose[k]
                    self.event(t, arm, "grasp", k)
                    if new:
                        self.pick_up(k, t)

    def begin_squeeze(self, t: int, k: int) -> None:
        self.squeezing = True
        for a, arm in enumerate(ARMS):
            self.held[a], self.grasp[a] = k, np.linalg.inv(self.tcp[t, a]) @ self.pose[k]
            self.event(t, arm, "grasp", k, hold="squeeze")
        self.pick_up(k, t)

    def end_squeeze(self, t: int) -> None:
        k = self.held[0]
        self.pose[k] = self.tcp[t, 0] @ self.grasp[0]
        for arm in ARMS:
            self.event(t, arm, "slip", k, hold="squeeze")
        self.held, self.grasp, self.squeezing = [-1, -1], [np.eye(4), np.eye(4)], False
        self.let_go(k, t)

    # ---- where a segment ends ---------------------------------------------------------------------
    def squeeze_onset(self, t0: int, t1: int) -> tuple[int, int] | None:
        """(step, object) of the first squeeze in [t0, t1): the first step of a run of steps the
        rule holds from which the press grows by no more than ``settle_tol`` while the run lasts
        (the hands have stopped pressing in; the same at any sampling rate)."""
        tcp, cfg = self.tcp, self.cfg
        near = np.all(np.linalg.norm(tcp[t0:t1, :, None, :3, 3] - self.pose[None, None, :, :3, 3], axis=-1)
                      <= self.reach[None, None], axis=1)  # [n, N] both hands near the object
        best = None
        for k in (int(k) for k in np.flatnonzero(near.any(axis=0))):
            if k in self.carried:
                continue
            total = np.full(t1 - t0, -np.inf)  # the press where the rule holds, -inf elsewhere
            i = np.flatnonzero(near[:, k])
            total[i] = squeeze_totals(tcp[t0 + i], self.opening[t0 + i], self.shapes[k], self.pose[k], cfg)
            for i, j in _runs(np.isfinite(total)):
                ahead = np.maximum.accumulate(total[i:j][::-1])[::-1]  # the largest press from each step on
                settled = np.flatnonzero(ahead - total[i:j] <= cfg.settle_tol)
                if len(settled):
                    t = t0 + i + int(settled[0])
                    if best is None or t < best[0]:
                        best = (t, k)
                    break
        return best

    def squeeze_end(self, t0: int, root: np.ndarray) -> int | None:
        """The first step from t0 on where the squeeze no longer keeps (the hands part), or None."""
        k = self.held[0]
        for i in range(len(root)):
            sq = squeeze_of(self.tcp[t0 + i], self.openings(t0 + i), self.shapes[k], root[i, k], self.cfg)
            if not sq.keeps(self.cfg):
                return t0 + i
        return None

    def falls(self, root: np.ndarray) -> dict[int, int]:
        """{rider: first step (from the segment's start) its support tilts beyond the limit}."""
        fall = {}
        for j, (k, _, n) in self.carried.items():
            if n is None:  # attached: never falls off
                continue
            over = tilt_of(root[:, k, :3, :3], n) > self.tilt_limit
            if over.any():
                fall[j] = int(np.argmax(over))
        return fall

    # ---- the walk -------------------------------------------------------------------------------
    def run(self):
        """-> (held [T, 2], grasp [T, 2, 4, 4], object poses [T, N, 4, 4], carrier [T, N],
        carry [T, N, 4, 4])."""
        T, N, tcp = len(self.tcp), len(self.names), self.tcp
        self.start_holds()
        H = np.full((T, 2), -1, dtype=int)
        G = np.tile(np.eye(4), (T, 2, 1, 1))
        P = np.zeros((T, N, 4, 4))
        C = np.full((T, N), -1, dtype=int)
        Rel = np.tile(np.eye(4), (T, N, 1, 1))
        closed = self.closed
        bounds = [*(np.flatnonzero(np.any(closed[1:] != closed[:-1], axis=1)) + 1), T]
        t0, acted = 0, 0
        pending: tuple | None = None  # ("squeeze", step, object) | ("slip", step) inside a segment
        while t0 < T:
            t1 = next(b for b in bounds if b > t0)
            if t0 > acted:
                acted = t0
                self.act(t0)
            if pending is not None and pending[1] == t0:
                if pending[0] == "squeeze":
                    self.begin_squeeze(t0, pending[2])
                else:
                    self.end_squeeze(t0)
                pending = None
            elif pending is not None and pending[1] < t1:
                t1 = pending[1]
            if pending is None and self.held == [-1, -1]:
                found = self.squeeze_onset(t0, t1)
                if found is not None:
                    pending = ("squeeze", *found)
                    if found[0] == t0:
                        continue  # this step again: the squeeze begins here
                    t1 = found[0]
            root = np.repeat(self.pose[None], t1 - t0, axis=0)  # [n, N, 4, 4] held objects follow their TCP
            for a in (1, 0):  # a bimanual hold: the object follows the left TCP
                if self.held[a] >= 0:
                    root[:, self.held[a]] = tcp[t0:t1, a] @ self.grasp[a]
            if self.squeezing and pending is None:
                s = self.squeeze_end(t0, root)
                if s is not None:
                    pending = ("slip", s)
                    if s == t0:
                        continue
                    t1, root = s, root[: s - t0]
            fall = self.falls(root)
            if fall:
                s = min(fall.values())
                if s == 0:
                    for j in [j for j, s_j in fall.items() if s_j == 0]:
                        log.info("%s falls off at step %d (its support tilts > %.1f deg)", self.names[j], t0,
                                 np.degrees(self.tilt_limit))
                        self.put_down(j, t0, "fell_off")
                    continue  # this step again, without them (the grippers have acted already)
                t1, root = t0 + s, root[:s]
            sl = slice(t0, t1)
            P[sl] = root
            for j, (k, rel, _) in self.carried.items():
                P[sl, j] = root[:, k] @ rel
                C[sl, j] = k
                Rel[sl, j] = rel
            H[sl] = self.held
            G[sl, 0], G[sl, 1] = self.grasp
            self.pose = P[t1 - 1].copy()
            t0 = t1
        return H, G, P, C, Rel


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of the runs of True in a 1-D mask."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def schedule_with(model: DualArmModel, traj: JointTrajectory, scene: Scene | None, cfg,
                  tcp: np.ndarray | None = None, approach_shrink: float = 0.0) -> GraspSchedule:
    """:func:`grasp_schedule` with the tolerances of a ``CheckConfig`` (``approach_shrink``: the
    allowed-touch window this much shorter than the config's)."""
    return grasp_schedule(model, traj, scene, cfg.grasp_threshold, cfg.grasp_slack, tcp, cfg.contact_tol,
                          cfg.carry_tilt_limit, max(0.0, cfg.grasp_approach_distance - approach_shrink))


def approach_steps(events: list, names: tuple, held: np.ndarray, tcp: np.ndarray, distance: float,
                   is_open: np.ndarray | None = None, at_start: dict | None = None) -> np.ndarray:
    """[T, 2] the object each arm's hand may touch (-1: none) while the arm holds nothing and
    its TCP is within ``distance`` [m] of where it was at the grasp, release or start:

    * the steps just before a grasp event, the gripper open (the approach);
    * the steps just after a release event, the gripper open (the retreat: the open fingers
      leave what they let go);
    * for a squeeze (events with ``"hold": "squeeze"``), the steps before it begins and after the
      hands part (``"slip"``), whatever the grippers' state: the fingertips press the object;
    * from step 0 while the gripper keeps its start state, ``at_start`` (``{arm index: object
      index}``): an object between the fingers at the start that the arm does not hold (a
      grasp the world refused, the fingers still around the object).

    ``is_open``: [T, 2] bool (default: all open).
    """
    A = np.full(held.shape, -1, dtype=int)
    if distance <= 0:
        return A
    T = len(held)
    is_open = np.ones(held.shape, bool) if is_open is None else np.asarray(is_open, bool)
    free = (held < 0) & is_open

    def mark(a: int, k: int, t0: int, step: int, ref: int, ok: np.ndarray) -> None:
        """From step t0 on in direction ``step`` while ``ok`` and within ``distance`` of the TCP at ``ref``."""
        p = tcp[ref, a, :3, 3]
        t = t0
        while 0 <= t < T and ok[t] and np.linalg.norm(tcp[t, a, :3, 3] - p) <= distance:
            A[t, a] = k
            t += step

    for e in events:
        if e["arm"] is None or e["event"] not in ("grasp", "release", "slip"):
            continue
        a, k, t = ARMS.index(e["arm"]), names.index(e["object"]), int(e["step"])
        # a squeeze's hands press the object with their grippers in any state
        ok = (held[:, a] < 0) if e.get("hold") == "squeeze" else free[:, a]
        if e["event"] == "grasp":
            mark(a, k, t - 1, -1, t, ok)
        else:
            mark(a, k, t, 1, t, ok)
    for a, k in (at_start or {}).items():
        mark(a, k, 0, 1, 0, (held[:, a] < 0) & (is_open[:, a] == is_open[0, a]))
    return A
