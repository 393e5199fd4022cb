"""The replan splice: a typed result, the planned segment in place of the colliding stretch."""

import numpy as np
import pytest

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.checks import FeasibilityChecker
from rotri_exec.exceptions import BudgetExceeded
from rotri_exec.planning import FallbackPlanner, PlanningResult, PlanningStatus
from rotri_exec.planning.splice import SpliceResult, SpliceStatus, splice
from rotri_exec.projection.cases import go_around_case, graze_case
from rotri_exec.types import Scene


@pytest.fixture(scope="module")
def parts(dual_model):
    return FeasibilityChecker(dual_model), FallbackPlanner(dual_model)


def test_a_colliding_stretch_is_replaced_by_a_checked_planner_path(dual_model, parts):
    """(The pipeline always passes a scene: the request's or the robot's.)"""
    checker, planner = parts
    case = go_around_case(dual_model)
    assert not checker.evaluate(case.traj, None, case.proposal).check("collision").passed
    res = splice(checker, planner, case.traj, Scene(), case.proposal, Deadline(60.0))
    assert res.status is SpliceStatus.SPLICED and res.ok and res.outcome is SpliceStatus.SPLICED
    assert res.planning.status is PlanningStatus.SOLVED and res.planner == res.planning.planner
    assert checker.evaluate(res.path, None, None).feasible
    np.testing.assert_array_equal(res.path.q[0], case.traj.q[0])  # the ends are the path's own
    np.testing.assert_array_equal(res.path.q[-1], case.traj.q[-1])


def test_nothing_to_splice_and_a_spent_deadline_are_statuses(dual_model, parts):
    checker, planner = parts
    free = graze_case(dual_model, penetration=-0.05)  # 2.5 cm apart at the closest: no collision
    res = splice(checker, planner, free.traj, Scene(), free.proposal, NEVER)
    assert res.status is SpliceStatus.NO_COLLISION and not res.ok and res.path is None
    case = go_around_case(dual_model)
    d = Deadline(60.0)
    d.t_end = d.t_start  # spent
    with pytest.raises(BudgetExceeded):  # the checker meets the deadline first: the plan stops there
        splice(checker, planner, case.traj, Scene(), case.proposal, d)


def test_a_failed_planner_is_the_outcome():
    failed = SpliceResult(SpliceStatus.PLANNER_FAILED, planning=PlanningResult(PlanningStatus.GOAL_INVALID))
    assert failed.outcome is PlanningStatus.GOAL_INVALID
    assert SpliceResult(SpliceStatus.NO_SEGMENT).outcome is SpliceStatus.NO_SEGMENT

