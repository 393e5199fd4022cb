"""The checks by name: one class per name of CHECK_NAMES, one signature, reports in that order.

A bimanual bar lift (real IK, real model): both hands close on the bar, lift it 10 cm, put it
back on the table and open, so that every check has something to measure.
"""

import inspect

import numpy as np
import pytest
from hard_cases.helpers import DOWN_X, line, pose, solve, traj

from rotri_exec.checks import (
    CHECK_NAMES,
    CHECKS,
    CheckConfig,
    CheckContext,
    CheckReport,
    CollisionCheck,
    FeasibilityChecker,
    build_checks,
)
from rotri_exec.geometry.fk import JointFK
from rotri_exec.grasping.schedule import grasp_schedule
from rotri_exec.rotri import rotri_vector
from rotri_exec.spatial import matrix_to_pose
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn, Scene

BAR = {"name": "bar", "shape": {"type": "box", "size": [0.06, 0.36, 0.04]}, "pose": [0.45, 0.0, 0.02, 0, 0, 0, 1]}


@pytest.fixture(scope="module")
def lift(dual_model):
    z = [*line(0.10, 0.02, 4), 0.02, 0.02, *line(0.04, 0.12, 5), *line(0.10, 0.02, 5), 0.02, 0.02]
    closed = np.r_[np.zeros(4), np.ones(len(z) - 6), np.zeros(2)] > 0
    tg = np.array([[pose([0.45, 0.15, h], DOWN_X), pose([0.45, -0.15, h], DOWN_X)] for h in z])
    gr = np.where(closed[:, None], 0.0, 1.0) * np.ones((1, 2))
    q = solve(dual_model, tg)
    tr = traj(q, gr, 0.1)
    scene = Scene.from_dict({"objects": [BAR]})
    tcp = JointFK(dual_model).tcp(q)
    sched = grasp_schedule(dual_model, tr, scene, tcp=tcp)
    rotri = rotri_vector(matrix_to_pose(tcp[:, 0]), matrix_to_pose(tcp[:, 1]), matrix_to_pose(sched.object_poses[:, 0]))
    proposal = Proposal(RobotStateIn.create(q[0]), ArmTrajectory.create(tg[:, 0], gr[:, 0]),
                        ArmTrajectory.create(tg[:, 1], gr[:, 1]), dt=0.1, scene=scene, object="bar", rotri=rotri)
    return tr, scene, proposal, tcp, sched


def test_every_registered_name_has_one_class_with_the_one_signature():
    assert tuple(CHECKS) == CHECK_NAMES
    assert len(set(CHECKS.values())) == len(CHECK_NAMES)  # one class per name
    for name, cls in CHECKS.items():
        assert cls.name == name
        assert list(inspect.signature(cls.evaluate).parameters) == ["self", "ctx"]
        assert list(inspect.signature(cls.__init__).parameters) == ["self", "config"]


def test_every_check_runs_through_the_one_signature_and_agrees_with_the_checker(dual_model, lift):
    tr, scene, proposal, tcp, sched = lift
    checker = FeasibilityChecker(dual_model)
    report = checker.evaluate(tr, scene, proposal)
    ctx = CheckContext(traj=tr, model=dual_model, tcp=tcp, schedule=sched, world=checker.world(scene), scene=scene,
                       proposal=proposal, table_z=dual_model.table_top_z)
    assert [e["event"] for e in sched.events if e["arm"] is not None] == ["grasp", "grasp", "release", "release"]
    checks = build_checks(CheckConfig())
    assert tuple(checks) == CHECK_NAMES
    for name, check in checks.items():
        c = check.evaluate(ctx)
        assert isinstance(c, CheckReport) and c.name == name
        assert "skipped" not in c.details and c.worst is not None, name  # each measured something
        ours = report.check(name)
        assert c.passed == ours.passed and c.worst == pytest.approx(ours.worst, abs=1e-12), name
        assert c.details.keys() == ours.details.keys(), name
    assert report.check("release_support").details["releases"] == 2  # back on the table: supported
    assert report.check("release_support").passed


def test_the_report_lists_the_checks_in_check_names_order(dual_model, lift):
    tr, scene, proposal, _, _ = lift
    report = FeasibilityChecker(dual_model).evaluate(tr, scene, proposal)
    assert report.names == CHECK_NAMES
    assert [c["name"] for c in report.to_dict()["checks"]] == list(CHECK_NAMES)


def test_the_collision_check_keeps_its_report_for_the_same_trajectory_until_forgotten(dual_model, lift):
    tr, scene, _, tcp, sched = lift
    checker = FeasibilityChecker(dual_model)
    ctx = CheckContext(traj=tr, model=dual_model, tcp=tcp, schedule=sched, world=checker.world(scene), scene=scene)
    check = CollisionCheck(CheckConfig())
    first = check.evaluate(ctx)
    assert check.evaluate(ctx) is first  # the same joints and grippers in the same world: kept
    moved = traj(tr.q + 1e-3, tr.gripper, tr.dt)
    other = check.evaluate(CheckContext(traj=moved, model=dual_model, tcp=tcp, schedule=sched, world=ctx.world,
                                        scene=scene))
    assert other is not first and other.worst != first.worst
    check.forget()
    again = check.evaluate(ctx)
    assert again is not first and again.worst == first.worst
