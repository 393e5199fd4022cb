"""One trajectory, one swept collision check: a repeated evaluation reuses it, anything
else is checked afresh, and the answers are those of a fresh checker."""

import numpy as np
import pytest

from rotri_exec.budget import Deadline
from rotri_exec.checks import FeasibilityChecker
from rotri_exec.exceptions import BudgetExceeded
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor
from rotri_exec.types import JointTrajectory


@pytest.fixture(scope="module")
def demo_path(dual_model):
    ex = Executor(dual_model)
    p = proposal_from_dict(load_file("examples/proposal_tray_lift.json"))
    p2, _, ik = ex.solve_ik(p, p.state)
    return ex, p2, JointTrajectory(ik.q, p2.grippers(), p2.dt)


def _summary(rep):
    c = rep.check("collision")
    return c.passed, c.worst, dict(c.where), np.asarray(c.values).tolist(), c.details["n_configurations"]


def test_a_repeated_evaluation_reuses_the_collision_check(dual_model, demo_path):
    ex, p, path = demo_path
    chk = ex.checker
    chk.forget()
    a = chk.evaluate(path, p.scene, p)
    b = chk.evaluate(path, p.scene, None)  # the projection's question: the same trajectory, no proposal
    assert b.check("collision") is a.check("collision")
    fresh = FeasibilityChecker(dual_model, chk.cfg).evaluate(path, p.scene, None)
    assert _summary(b) == _summary(fresh)
    assert [c.name for c in b.checks] == [c.name for c in fresh.checks]
    assert [c.passed for c in b.checks] == [c.passed for c in fresh.checks]


def test_another_trajectory_or_scene_is_checked_afresh(dual_model, demo_path):
    ex, p, path = demo_path
    chk = ex.checker
    chk.forget()
    first = chk.evaluate(path, p.scene, None)
    q = np.array(path.q)
    t = int(first.check("collision").where["step"])
    q[t, 0] += 0.05  # one joint of the worst step moved
    moved = JointTrajectory(q, path.gripper, path.dt)
    got = chk.evaluate(moved, p.scene, None)
    assert got.check("collision") is not first.check("collision")
    assert _summary(got) == _summary(FeasibilityChecker(dual_model, chk.cfg).evaluate(moved, p.scene, None))
    # a changed gripper command changes the grasp schedule
    g = np.array(path.gripper)
    g[:, 0] = 1.0
    opened = chk.evaluate(JointTrajectory(path.q, g, path.dt), p.scene, None)
    assert opened.check("collision") is not first.check("collision")
    # the same joints in another scene object
    other = chk.evaluate(path, None, None)
    assert other.check("collision") is not first.check("collision")
    # a caller mutating its array in place does not see the old answer
    q2 = np.array(path.q)
    own = JointTrajectory(q2, path.gripper, path.dt)
    r1 = chk.evaluate(own, p.scene, None)
    q2[t, 1] += 0.05
    r2 = chk.evaluate(own, p.scene, None)
    assert r2.check("collision") is not r1.check("collision")


def test_forget_and_a_spent_budget(demo_path):
    ex, p, path = demo_path
    chk = ex.checker
    chk.forget()
    a = chk.evaluate(path, p.scene, None)
    with pytest.raises(BudgetExceeded):
        chk.evaluate(path, p.scene, None, deadline=Deadline(0.0))
    chk.forget()
    assert chk.evaluate(path, p.scene, None).check("collision") is not a.check("collision")
