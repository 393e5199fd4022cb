"""The OMPL fallback: RRTConnect in joint space where the projection meets a local minimum.

* Free motion: plan in the 12-D joint space (a box around start and goal within the
  limits) with a validity checker on the collision world (a clearance);
  OMPL's longest valid segment is set explicitly (``segment_resolution`` in rad), the
  path is simplified within the budget, interpolated and re-checked at the swept
  resolution; a path that fails the re-check is discarded and planning is retried
  with a larger clearance.
* Bimanual hold: plan the left arm's 6 joints and derive the right arm through the
  closure (``T_right = T_left T_lr0``) and IK inside the validity checker, so that every
  planned state satisfies the closure. OMPL's constrained state spaces would be the
  textbook tool, but from Python their states can be neither read nor written
  (anchors.md), and projecting a 12-D sample onto the closure costs an IK solve anyway.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.exceptions import BudgetExceeded, InvalidInput
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.model import DualArmModel
from rotri_exec.planning.config import PlannerConfig
from rotri_exec.planning.recheck import interpolate, swept_min_distance
from rotri_exec.planning.result import PlanningResult, PlanningStatus
from rotri_exec.planning.validity import HoldClosure, StateValidity
from rotri_exec.projection.proximity import WorldProximity
from rotri_exec.spatial import matrix_to_pose, pose_to_matrix
from rotri_exec.types import ARMS, NQ, JointTrajectory, Scene, SceneObject, as_array

log = logging.getLogger(__name__)


_SEEDED = False


def _ompl(seed: int):
    """OMPL's modules; its global seed can be set once per process (before any sampling).
    Imported here: OMPL is an optional heavy dependency, needed only when a plan is made."""
    global _SEEDED
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    if not _SEEDED:
        ou.RNG.setSeed(int(seed))
        _SEEDED = True
    return ob, og, ou


def _bisection_order(n: int) -> np.ndarray:
    """0..n-1 in van der Corput order (midpoint first): collisions are found early."""
    if n <= 0:
        return np.zeros(0, int)
    order, seen = [], set()
    k = 1
    while len(order) < n:
        for i in range(1, k, 2):
            j = int(i * n / k)
            if j not in seen and j < n:
                seen.add(j)
                order.append(j)
        k *= 2
        if k > 4 * n:
            order.extend(j for j in range(n) if j not in seen)
    return np.array(order[:n])


def segment_valid(validity, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    """Every state on a -> b at ``resolution`` (joint 2-norm) is valid (midpoints first)."""
    n = int(np.ceil(np.linalg.norm(b - a) / resolution))
    for k in _bisection_order(n - 1) + 1 if n > 1 else []:
        if not validity(a + (k / n) * (b - a)):
            return False
    return True


def shortcut(path: np.ndarray, valid_segment) -> np.ndarray:
    """Greedy vertex reduction: from each kept vertex jump to the farthest one reachable
    by a valid straight segment (``valid_segment(a, b) -> bool``)."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not valid_segment(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)


def _bimanual(held) -> tuple[str, np.ndarray] | None:
    """(object, T_lr0) when both arms hold the same object, else None."""
    if not held or held.get("left") is None or held.get("right") is None:
        return None
    (nl, gl), (nr, gr) = held["left"], held["right"]
    if nl != nr:
        return None
    return nl, np.asarray(gl, float) @ np.linalg.inv(np.asarray(gr, float))


def attached_to_held(scene, held) -> dict:
    """``{name: (held part, T_part_obj)}`` for the parts attached to a held one (``Scene.attached``),
    from the scene's poses."""
    out = {}
    for h in (held or {}).values():
        if h is None:
            continue
        P = pose_to_matrix(scene.object(h[0]).pose)
        for m in sorted(scene.rigid_group(h[0])):
            if all(x is None or x[0] != m for x in held.values()):
                out.setdefault(m, (h[0], np.linalg.inv(P) @ pose_to_matrix(scene.object(m).pose)))
    return out


class FallbackPlanner:
    """RRTConnect between two configurations, re-checked at the swept resolution.

    Args:
        model: the dual-arm model.
        config: resolutions, clearance, budgets.
        check_config: the checks' config (of the checker made when none is given).
        checker: the feasibility checker that re-checks every path (its collision world is the
            planner's too); False: none, the planner's own certificate sampler re-checks.
    """

    def __init__(self, model: DualArmModel, config: PlannerConfig | None = None, check_config=None,
                 checker=None):
        self.model = model
        self.cfg = config or PlannerConfig()
        self.check_config = check_config
        self._checker = checker

    def _recheck(self, world: CollisionWorld, path: np.ndarray, scene, held, deadline=None) -> tuple[float, int]:
        """Smallest distance along the path at the swept resolution and where.

        The FeasibilityChecker does it (its swept collision check is the project's definition of
        collision-free): held objects are put at the start's TCP through their grasp transforms
        and the holding grippers closed, so that its grasp schedule attaches them as given. With
        the checker switched off (``checker=False``), the certificate sampler of
        :func:`swept_min_distance` on the planner's collision world.
        """
        chk = self._get_checker()
        if chk is None:
            d, seg, _ = swept_min_distance(WorldProximity(world), path, self.cfg.swept_resolution, held)
            return d, seg
        check_scene, grip = self._check_scene(path[0], scene, held, len(path))
        col = chk.evaluate(JointTrajectory(path, grip, None), check_scene, deadline=deadline).check("collision")
        return float(col.worst), int((col.where or {}).get("step", 0))

    def _check_scene(self, q0: np.ndarray, scene, held, n: int):
        grip = np.ones((n, 2))
        if not held or all(held.get(a) is None for a in ARMS):
            return (Scene(scene.objects, {"left": None, "right": None}, dict(scene.attached))
                    if scene is not None else None), grip
        tcp = self.model.tcp_poses(q0)
        objects = {o.name: o for o in (scene.objects if scene is not None else ())}
        names = {"left": None, "right": None}
        for a, arm in enumerate(ARMS):
            h = held.get(arm)
            if h is None:
                continue
            name, T_tcp_obj = h
            if name not in objects:
                raise InvalidInput(f"held.{arm}", f"object {name!r} is not in the scene")
            pose = matrix_to_pose(pose_to_matrix(tcp[a]) @ np.asarray(T_tcp_obj, float))
            objects[name] = SceneObject(name, objects[name].shape, pose)
            names[arm] = name
            grip[:, a] = 0.0
        return Scene(tuple(objects.values()), names, dict(scene.attached) if scene is not None else {}), grip

    def _get_checker(self):
        if self._checker is None:
            cc = self.check_config or CheckConfig(swept_resolution=self.cfg.swept_resolution)
            self._checker = FeasibilityChecker(self.model, cc)
        return self._checker or None

    def _world(self, scene) -> CollisionWorld:
        """The collision world of the scene: the checker's own (the one its re-check asks), or
        one of the planner's config when the checker is switched off."""
        chk = self._get_checker()
        if chk is not None:
            return chk.world(scene)
        return CollisionWorld(self.model, scene, self.check_config)

    def plan(self, q_from, q_to, scene=None, held=None, time_budget_s: float = 1.0, carried=None,
             deadline: Deadline | None = None) -> PlanningResult:
        """Plan from ``q_from`` [12] to ``q_to`` [12].

        Args:
            scene: objects to avoid; held: ``{"left": (name, T_tcp_obj) | None, "right": ...}``
                (both the same object: a bimanual hold, planned under the closure).
            carried: ``{name: (carrier, T_carrier_obj)}``: objects moving with a held one (what
                rides on it, the other parts of its body); without it they stay where the scene has them.
            time_budget_s: wall-clock budget for everything, re-check included [s].
            deadline: the caller's :class:`~rotri_exec.budget.Deadline` (a plan's): OMPL gets
                what is left of it when that is less than ``time_budget_s``, and the
                simplification and the swept re-check stop at it (``TIMEOUT``).
        """
        t0 = time.perf_counter()
        q_from = as_array(q_from, "q_from", (NQ,))
        q_to = as_array(q_to, "q_to", (NQ,))
        if not time_budget_s > 0:
            raise InvalidInput("time_budget_s", f"must be > 0. Got {time_budget_s}")
        if deadline is not None:
            time_budget_s = max(1e-3, min(float(time_budget_s), deadline.t_end - t0))
        try:
            return self._plan(q_from, q_to, scene, held, time_budget_s, carried, deadline or NEVER, t0)
        except BudgetExceeded as exc:
            log.info("planner stopped by its deadline: %s", exc)
            return PlanningResult(PlanningStatus.TIMEOUT, time_ms=1e3 * (time.perf_counter() - t0),
                                  reason=f"the planner's time budget ({time_budget_s:.2f} s) is spent")

    def _plan(self, q_from, q_to, scene, held, time_budget_s: float, carried, deadline: Deadline, t0: float):
        cfg = self.cfg
        hold = _bimanual(held)
        if carried is None and scene is not None and scene.attached:
            carried = attached_to_held(scene, held)
        world = self._world(scene)

        def done(status, reason=None, **kw):
            return PlanningResult(status, time_ms=1e3 * (time.perf_counter() - t0), reason=reason, **kw)

        closure = None
        if hold is not None:
            closure = HoldClosure(self.model, hold[1], q_from[6:])
            err = max(self._closure_error(closure, q) for q in (q_from, q_to))
            if err > 1e-3:
                return done(PlanningStatus.CLOSURE_IMPOSSIBLE,
                            f"start or goal violates the closure of the hold by {1e3 * err:.1f} mm")

        floor = getattr(self.check_config, "start_contact_depth", 0.005)  # CheckConfig's default without one

        def validity_for(clearance: float):
            """The state validity, or the status of an end it refuses. A start (goal) within the
            padding or in a shallow contact is where the robot is (must go): those pairs keep
            their distance there instead of the clearance (:meth:`StateValidity.allow_contacts_at`)."""
            v = StateValidity(self.model, clearance, scene, held, carried=carried, world=world)
            # (a goal only within the padding: the re-check allows a contact at the start alone)
            for q, status, deep in ((q_from, PlanningStatus.START_INVALID, floor), (q_to, PlanningStatus.GOAL_INVALID, 0.0)):
                if not v(q) and not (v.allow_contacts_at(q, deep) and v(q)):
                    return status
            return v

        clearance = cfg.clearance
        validity = validity_for(clearance)
        if isinstance(validity, PlanningStatus):
            end = "start" if validity is PlanningStatus.START_INVALID else "goal"
            return done(validity, f"the {end} is in collision or outside the limits")

        # the straight segment may already be free
        if closure is None and segment_valid(validity, q_from, q_to, cfg.segment_resolution):
            straight = interpolate(np.stack([q_from, q_to]), cfg.output_step)
            d, _ = self._recheck(world, straight, scene, held, deadline)
            if d > 0.0:
                return done(PlanningStatus.SOLVED, path=straight, planner="straight", min_distance=d)

        solve_ms = simplify_ms = recheck_ms = 0.0
        attempts = 0
        for attempt in range(cfg.attempts):
            left = time_budget_s - (time.perf_counter() - t0)
            if left <= 0:
                break
            attempts += 1
            validity = validity_for(clearance)
            if isinstance(validity, PlanningStatus):  # (not expected: the ends passed at a smaller clearance)
                break
            ts = time.perf_counter()
            raw, simp_ms = self._rrt(q_from, q_to, validity, closure, left, cfg.seed + attempt, deadline)
            solve_ms += 1e3 * (time.perf_counter() - ts) - simp_ms
            simplify_ms += simp_ms
            if raw is None:
                break
            tr = time.perf_counter()
            path = self._densify(raw, closure)
            if path is not None:
                d, seg = self._recheck(world, path, scene, held, deadline)
                recheck_ms += 1e3 * (time.perf_counter() - tr)
                if d > 0.0:
                    return done(PlanningStatus.SOLVED, path=path, min_distance=d, solve_ms=solve_ms,
                                simplify_ms=simplify_ms, recheck_ms=recheck_ms, attempts=attempts,
                                waypoints=len(raw))
                log.info("planned path collides at segment %d (%.1f mm) on re-check; retrying", seg, 1e3 * d)
            else:
                recheck_ms += 1e3 * (time.perf_counter() - tr)
                log.info("the hold path switches IK branch; retrying")
            clearance *= 1.5
        return done(PlanningStatus.TIMEOUT, f"no path passed the swept re-check within {time_budget_s:.2f} s "
                    f"({attempts} attempts)", solve_ms=solve_ms, simplify_ms=simplify_ms,
                    recheck_ms=recheck_ms, attempts=attempts)

    # ---- parts ------------------------------------------------------------------------
    @staticmethod
    def _closure_error(closure: HoldClosure, q: np.ndarray) -> float:
        qr = closure.right(q[:6], q[6:])
        return np.inf if qr is None else float(np.abs(qr - q[6:]).max())

    def _bounds(self, q_from, q_to, dims: slice):
        lo = np.maximum(np.minimum(q_from, q_to) - self.cfg.padding, self.model.lower)[dims]
        hi = np.minimum(np.maximum(q_from, q_to) + self.cfg.padding, self.model.upper)[dims]
        return lo, hi

    def _rrt(self, q_from, q_to, validity, closure, budget_s: float, seed: int, deadline: Deadline | None = None):
        """Raw (simplified) RRTConnect path [N, 12] or None, and the simplification time [ms]."""
        ob, og, _ = _ompl(seed)
        dims = slice(0, 6) if closure is not None else slice(0, NQ)
        n = dims.stop - dims.start
        lo, hi = self._bounds(q_from, q_to, dims)
        space = ob.RealVectorStateSpace(n)
        b = ob.RealVectorBounds(n)
        for i in range(n):
            b.setLow(i, float(lo[i]))
            b.setHigh(i, float(hi[i]))
        space.setBounds(b)
        ss = og.SimpleSetup(space)
        if closure is None:
            def valid_array(q) -> bool:
                return bool(validity(q))
        else:
            def valid_array(ql) -> bool:
                q = closure.full(ql)
                return bool(q is not None and validity(q))

        def valid(s) -> bool:
            return valid_array(np.array([s[i] for i in range(n)]))
        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(min(0.5, self.cfg.segment_resolution / space.getMaximumExtent()))
        planner = og.RRTConnect(si)
        if self.cfg.range > 0:
            planner.setRange(self.cfg.range)
        ss.setPlanner(planner)
        start, goal = space.allocState(), space.allocState()
        for i in range(n):
            start[i] = float(q_from[dims][i])
            goal[i] = float(q_to[dims][i])
        ss.setStartAndGoalStates(start, goal)
        status = ss.solve(float(budget_s))
        if not ss.haveExactSolutionPath():
            log.info("RRTConnect: %s", status.asString() if hasattr(status, "asString") else status)
            return None, 0.0
        p = ss.getSolutionPath()
        raw = np.array([[p.getState(k)[i] for i in range(n)] for k in range(p.getStateCount())])
        simp_ms = 0.0
        if self.cfg.simplify and len(raw) > 2:
            ts = time.perf_counter()
            res = self.cfg.segment_resolution

            def valid_segment(a, b) -> bool:
                if deadline is not None:
                    deadline.check("planning")
                return segment_valid(valid_array, a, b, res)
            raw = shortcut(raw, valid_segment)
            simp_ms = 1e3 * (time.perf_counter() - ts)
        if closure is not None:
            raw = np.hstack([raw, np.zeros((len(raw), 6))])
        return raw, simp_ms

    def _densify(self, raw: np.ndarray, closure: HoldClosure | None) -> np.ndarray | None:
        """Interpolate to ``output_step``; for a hold, derive the right arm step by step."""
        if closure is None:
            return interpolate(raw, self.cfg.output_step)
        left = interpolate(raw[:, :6], self.cfg.output_step)
        seed = closure.seed
        out = np.empty((len(left), NQ))
        for k, ql in enumerate(left):
            qr = closure.right(ql, seed)
            if qr is None or np.abs(qr - seed).max() > self.cfg.hold_ik_jump:
                return None
            out[k, :6], out[k, 6:] = ql, qr
            seed = qr
        return out
