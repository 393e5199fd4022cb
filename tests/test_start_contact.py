"""A plan may start in a shallow contact and leave it (collision group ``start_contact``).

The left holds the box of tests/test_checks_release.py 10 cm above the table; a pillar stands
under it with its top ``depth`` into the box's bottom (the measured state: a held jar pushed a
few mm into the lid it carries, a finger left in a drawer that slipped). Real model, IK, Coal,
proxsuite, TOPP-RA: the executor end to end.
"""

import numpy as np
import pytest
from hard_cases.helpers import solve, traj
from test_checks_release import ABOVE_TCP, SIZE, _box, held_box

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import InvalidInput
from rotri_exec.pipeline import Executor, PlanStatus
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn

HEIGHT = 0.10  # box bottom above the table [m]
T = 11


def start_in(model, depth: float, dz: float):
    """(proposal: the left TCP moves ``dz`` along z in T steps, holding the box; its scene; q [T, 12])."""
    top = model.table_top_z + HEIGHT + depth
    pillar = _box("pillar", [0.40, 0.20, 0.5 * (model.table_top_z + top)], (0.05, 0.05, top - model.table_top_z))
    q, g, scene, tcp = held_box(model, HEIGHT, [pillar])
    path = np.repeat(tcp[None], T, 0)
    path[:, 0, 2] += np.linspace(0.0, dz, T)
    g = np.tile([[0.0, 1.0]], (T, 1))
    prop = Proposal(RobotStateIn.create(q[0], g[0]), ArmTrajectory.create(path[:, 0], g[:, 0]),
                    ArmTrajectory.create(path[:, 1], g[:, 1]), 0.05, scene=scene)
    return prop, scene, solve(model, path, q[0])


def test_the_premise_box_and_pillar(dual_model):
    prop, scene, q = start_in(dual_model, 0.002, 0.05)
    assert scene.object("box").pose[2] == pytest.approx(dual_model.table_top_z + HEIGHT + 0.5 * SIZE[2])
    assert scene.object("box").pose[2] - ABOVE_TCP == pytest.approx(prop.left.pose[0, 2])
    off = FeasibilityChecker(dual_model, CheckConfig(start_contact_depth=0.0))
    col = off.evaluate(traj(q[:1], np.array([[0.0, 1.0]])), scene).check("collision")
    assert not col.passed and sorted(col.where["pair"]) == ["box", "pillar"]
    assert col.worst == pytest.approx(-0.002, abs=1e-6)  # 2 mm into it, beyond contact_tol (1 mm)


def test_a_plan_leaves_the_contact_it_starts_in(dual_model):
    prop, _, _ = start_in(dual_model, 0.002, 0.05)  # lift 5 cm off the pillar
    plan = Executor(dual_model).plan(prop)
    assert plan.feasible, plan.reason
    col = plan.report_after.check("collision")
    (c,) = col.details["start_contacts"]
    assert sorted(c["pair"]) == ["box", "pillar"] and c["depth"] == pytest.approx(0.002, abs=1e-6)
    assert col.details["start_contact_allowed"] == pytest.approx(0.003, abs=1e-6)  # depth + contact_tol
    # without the allowance the same measured state is refused before anything is planned
    ex = Executor(dual_model, ExecutorConfig(checks=CheckConfig(start_contact_depth=0.0)))
    with pytest.raises(InvalidInput, match="start configuration is in collision"):
        ex.plan(prop)


def test_a_plan_may_not_press_deeper_than_it_starts(dual_model):
    prop, scene, q = start_in(dual_model, 0.002, -0.01)  # lower the box 1 cm further into the pillar
    ch = FeasibilityChecker(dual_model)
    col = ch.evaluate(traj(q, np.tile([[0.0, 1.0]], (T, 1))), scene).check("collision")
    assert not col.passed and col.where["group"] == "start_contact"
    assert col.worst == pytest.approx(-0.012, abs=1e-4)  # 12 mm deep at the end
    plan = Executor(dual_model).plan(prop)  # projected: never deeper than the start depth plus contact_tol
    assert plan.status is PlanStatus.PROJECTED, plan.reason
    d = ch.evaluate(plan.timed.as_joint_trajectory(), scene).check("collision")
    assert d.passed and d.details["groups"]["start_contact"]["worst"] >= -0.003 - 1e-6


def test_a_deep_start_collision_is_refused(dual_model):
    prop, _, _ = start_in(dual_model, 0.006, 0.05)  # 6 mm > start_contact_depth (5 mm)
    with pytest.raises(InvalidInput, match="start configuration is in collision"):
        Executor(dual_model).plan(prop)
