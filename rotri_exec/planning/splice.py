"""The replan splice: the colliding stretch of a joint path replaced by a fallback-planner path.

:func:`splice` finds the stretch the collision check flags, plans from the last collision-free
waypoint before it to the next keypose after it (or the first free waypoint after it; never into
a hand's touch of what it grasps next, which the planner does not allow), puts the planned
segment in its place and checks the result. Its :class:`SpliceResult` carries a
:class:`SpliceStatus`, and the planner's own :class:`~rotri_exec.planning.result.PlanningResult`
where the planner failed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from rotri_exec.budget import Deadline
from rotri_exec.planning.result import PlanningResult, PlanningStatus
from rotri_exec.spatial import matrix_to_pose
from rotri_exec.types import JointTrajectory, Proposal, Scene, SceneObject


class SpliceStatus(enum.Enum):
    SPLICED = "spliced"  # the planned segment is in, and the whole path passes the checks
    NO_COLLISION = "no_collision"  # the path's collision check passes: no stretch to replan
    NO_SEGMENT = "no_segment"  # no free waypoint on either side of the stretch to plan between
    PLANNER_FAILED = "planner_failed"  # see ``planning.status``
    RECHECK_FAILED = "recheck_failed"  # the spliced path fails the checks (``failed`` names them)
    BUDGET_EXCEEDED = "budget_exceeded"  # the plan's deadline passed before a spliced path passed


@dataclass(frozen=True)
class SpliceResult:
    """What :func:`splice` returns.

    Attributes:
        status: :class:`SpliceStatus`.
        path: the spliced joint path (None unless SPLICED).
        planner: the planner's name (SPLICED).
        planning: the planner's result (None when it was not called).
        reason: None when SPLICED, else a sentence.
        failed: the checks the spliced path fails (RECHECK_FAILED).
    """

    status: SpliceStatus
    path: JointTrajectory | None = None
    planner: str | None = None
    planning: PlanningResult | None = None
    reason: str | None = None
    failed: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status is SpliceStatus.SPLICED

    @property
    def outcome(self) -> SpliceStatus | PlanningStatus:
        """What decides the plan's reason code: the planner's status where the planner failed,
        else the splice's own."""
        if self.status is SpliceStatus.PLANNER_FAILED and self.planning is not None:
            return self.planning.status
        return self.status


def scene_at(schedule, scene: Scene, t: int) -> Scene:
    """``scene`` with every object where the grasp schedule has it at step ``t`` (what was
    carried or let go before t has moved) and what is held at t as held."""
    poses = {n: matrix_to_pose(schedule.object_poses[t, i]) for i, n in enumerate(schedule.names)}
    objs = tuple(SceneObject(o.name, o.shape, poses.get(o.name, o.pose)) for o in scene.objects)
    held = {a: (h[0] if h else None) for a, h in schedule.held_at(t).items()}
    return Scene(objs, held, dict(scene.attached))


def _stretch(path: JointTrajectory, col, proposal: Proposal, touching: np.ndarray) -> tuple[int, int]:
    """(a, b): the waypoints to plan between around the colliding stretch that ``col`` flags."""
    values = col.values
    T = len(path)
    bad = (np.flatnonzero(values < 0) if values is not None and len(values) == T
           else np.array([col.where.get("step", 0)]))
    if len(bad) == 0:
        bad = np.array([int(col.where.get("step", 0))])
    first, last = int(bad.min()), int(bad.max())
    a = max(0, first - 1)
    b = min(T - 1, last + 1)
    if proposal.keyposes is not None:
        later = [int(k) for k in proposal.keyposes.index if k > last]
        if later:
            b = min(later)
    # the planner has no allowed touch: end before a hand's touch of what it grasps next
    while b > last + 1 and touching[b]:
        b -= 1
    return a, b


def splice(checker, planner, path: JointTrajectory, scene: Scene, proposal: Proposal,
           deadline: Deadline) -> SpliceResult:
    """Replace the colliding stretch of ``path`` by a ``planner`` path.

    Args:
        checker: the executor's :class:`~rotri_exec.checks.FeasibilityChecker`.
        planner: the executor's :class:`~rotri_exec.planning.FallbackPlanner`; it gets what is
            left of ``deadline``.
        path: the joint path whose collision the projection could not remove.
        scene, proposal: the plan's (the proposal's keyposes are the planner's goals).
        deadline: the plan's deadline.
    """
    result = _splice(checker, planner, path, scene, proposal, deadline)
    if not result.ok and deadline.expired():
        return SpliceResult(SpliceStatus.BUDGET_EXCEEDED, planning=result.planning,
                            reason=f"the plan's deadline passed in the replan ({result.reason})")
    return result


def _splice(checker, planner, path, scene, proposal, deadline) -> SpliceResult:
    col = checker.evaluate(path, scene, proposal, deadline=deadline).check("collision")
    if col is None or col.passed:
        return SpliceResult(SpliceStatus.NO_COLLISION, reason="no collision-free path was found")
    sched = checker.schedule(path, scene)
    a, b = _stretch(path, col, proposal, np.any(sched.approaching >= 0, axis=1))
    if b <= a:
        return SpliceResult(SpliceStatus.NO_SEGMENT, reason="no collision-free waypoint on either side of "
                            f"the colliding stretch (step {a})")
    res = planner.plan(path.q[a], path.q[b], scene=scene_at(sched, scene, a), held=sched.held_at(a),
                       time_budget_s=max(0.05, deadline.left()), carried=sched.carried_at(a), deadline=deadline)
    if not res.ok:
        return SpliceResult(SpliceStatus.PLANNER_FAILED, planning=res,
                            reason=f"fallback planner: {res.status.value}")
    seg = np.asarray(res.path)
    q_new = np.vstack([path.q[:a], seg, path.q[b + 1:]])
    g_new = np.vstack([path.gripper[:a], np.repeat(path.gripper[a][None], len(seg), 0), path.gripper[b + 1:]])
    new = JointTrajectory(q_new, g_new, path.dt)
    check = checker.evaluate(new, scene, None, deadline=deadline)
    if not check.feasible:
        failed = tuple(c.name for c in check.checks if not c.passed)
        return SpliceResult(SpliceStatus.RECHECK_FAILED, planning=res, failed=failed,
                            reason=f"the replanned path fails the checks ({', '.join(failed)})")
    return SpliceResult(SpliceStatus.SPLICED, new, res.planner, res)
