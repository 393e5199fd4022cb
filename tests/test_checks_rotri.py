"""Grasp phases and RoTri consistency on a bimanual bar lift (real IK, real model)."""

import numpy as np
import pytest
from hard_cases.helpers import DOWN_X, line, pose, solve, traj

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.exceptions import InvalidInput, ObjectNotFound
from rotri_exec.grasping.schedule import GraspPhase, grasp_schedule
from rotri_exec.rotri import rotri_vector
from rotri_exec.spatial import matrix_to_pose
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn, Scene

BAR = {"name": "bar", "shape": {"type": "box", "size": [0.06, 0.36, 0.04]}, "pose": [0.45, 0.0, 0.02, 0, 0, 0, 1]}
CAN = {"name": "can", "shape": {"type": "cylinder", "radius": 0.03, "length": 0.1}, "pose": [0.3, -0.35, 0.05, 0, 0, 0, 1]}
GRASP = 5  # the step at which both grippers close


def bar_lift(drift=0.0, lift=0.2):
    """Targets [T, 2, 7] and grippers [T, 2]: approach, close on the bar at step 5, lift.

    The right TCP drifts ``drift`` metres towards the left one during the lift.
    """
    tg, gr = [], []
    for z in line(0.12, 0.02, GRASP):
        tg.append([pose([0.45, 0.15, z], DOWN_X), pose([0.45, -0.15, z], DOWN_X)])
        gr.append([1.0, 1.0])
    for _ in range(2):
        tg.append([pose([0.45, 0.15, 0.02], DOWN_X), pose([0.45, -0.15, 0.02], DOWN_X)])
        gr.append([0.0, 0.0])
    for s in np.linspace(0, 1, 11)[1:]:
        z = 0.02 + lift * s
        tg.append([pose([0.45, 0.15, z], DOWN_X), pose([0.45, -0.15 + drift * s, z], DOWN_X)])
        gr.append([0.0, 0.0])
    return np.array(tg), np.array(gr)


def make_proposal(targets, grippers, rotri=None, scene=None):
    return Proposal(RobotStateIn.create(np.zeros(12)), ArmTrajectory.create(targets[:, 0], grippers[:, 0]),
                    ArmTrajectory.create(targets[:, 1], grippers[:, 1]), dt=0.1, scene=scene, object="bar",
                    rotri=rotri)


@pytest.fixture(scope="module")
def rigid(dual_model):
    tg, gr = bar_lift()
    return tg, gr, solve(dual_model, tg)


@pytest.fixture(scope="module")
def drifting(dual_model):
    tg, gr = bar_lift(drift=0.005)
    return tg, gr, solve(dual_model, tg)


def scene():
    return Scene.from_dict({"objects": [BAR, CAN]})


def test_grasp_schedule_phases_and_object_follows(dual_model, rigid):
    _, gr, q = rigid
    sched = grasp_schedule(dual_model, traj(q, gr), scene())
    assert sched.names == ("bar", "can")
    assert [(e["step"], e["arm"], e["event"], e["object"]) for e in sched.events] == [
        (GRASP, "left", "grasp", "bar"), (GRASP, "right", "grasp", "bar")]
    assert np.all(sched.phase[:GRASP] == GraspPhase.NONE) and np.all(sched.phase[GRASP:] == GraspPhase.BOTH)
    assert np.all(sched.held[GRASP:] == 0) and np.all(sched.held[:GRASP] == -1)
    # the bar rises with the TCPs (0.2 m) and keeps its grasp-time pose relative to the left TCP
    np.testing.assert_allclose(sched.object_poses[-1, 0, :3, 3], [0.45, 0.0, 0.22], atol=2e-4)
    np.testing.assert_allclose(sched.object_poses[:GRASP + 1, 0, 2, 3], 0.02, atol=1e-12)
    # the can is never touched
    np.testing.assert_allclose(sched.object_poses[:, 1, :3, 3], np.tile(CAN["pose"][:3], (len(q), 1)))
    assert sched.intervals()[0][:3] == (0, GRASP - 1, GraspPhase.NONE)
    assert sched.intervals()[1][:3] == (GRASP, len(q) - 1, GraspPhase.BOTH)


def test_release_and_single_hold(dual_model, rigid):
    _, gr, q = rigid
    gr = gr.copy()
    gr[-3:, 1] = 1.0  # the right gripper opens for the last 3 steps
    sched = grasp_schedule(dual_model, traj(q, gr), scene())
    assert sched.events[-1] == {"step": len(q) - 3, "arm": "right", "event": "release", "object": "bar"}
    assert np.all(sched.phase[-3:] == GraspPhase.LEFT)


def test_rigid_bimanual_hold_passes(dual_model, rigid):
    tg, gr, q = rigid
    rep = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), scene(), make_proposal(tg, gr))
    c = rep.check("rotri_closure")
    assert c.passed and c.details["max_drift_mm"] < 0.5  # the IK tolerance, not a drift
    assert rep.feasible, rep.summary()
    # resting contact of the grasped bar on the table is not a collision
    coll = rep.check("collision")
    assert abs(coll.details["groups"]["held_support"]["worst"]) < 1e-6
    assert coll.passed


def test_bimanual_hold_with_5mm_drift_is_flagged(dual_model, drifting):
    _, gr, q = drifting
    rep = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), scene())
    c = rep.check("rotri_closure")
    assert not c.passed and not rep.feasible
    assert c.details["max_drift_mm"] == pytest.approx(5.0, abs=0.2)
    assert c.where == {"step": len(q) - 1, "arm": "right"}
    # worst = 1 - drift / tol with tol = 2 mm
    assert c.worst == pytest.approx(1.0 - 5.0 / 2.0, abs=0.1)
    assert np.all(np.isnan(c.values[:GRASP]))  # nothing held before the grasp


def test_predicted_rotri_agrees_and_disagrees(dual_model, rigid):
    tg, gr, q = rigid
    sched = grasp_schedule(dual_model, traj(q, gr), scene())
    bar = matrix_to_pose(sched.object_poses[:, 0])
    good = rotri_vector(tg[:, 0], tg[:, 1], bar)
    rep = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), scene(), make_proposal(tg, gr, good))
    pc = rep.check("rotri_prediction")
    assert pc.passed and pc.details["max_pos_error_mm"] < 0.5
    bad = good.copy()
    bad[:, 7] += 0.02  # the object 2 cm off in the left TCP frame
    cfg = CheckConfig(advisory=())
    rep = FeasibilityChecker(dual_model, cfg).evaluate(traj(q, gr, 0.1), scene(), make_proposal(tg, gr, bad))
    pc = rep.check("rotri_prediction")
    assert not pc.passed and not rep.feasible
    assert pc.details["max_pos_error_mm"] == pytest.approx(20.0, abs=0.5)
    assert pc.details["worst_part"] == "left->object"
    # advisory by default: reported, but the report stays feasible
    rep = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), scene(), make_proposal(tg, gr, bad))
    assert not rep.check("rotri_prediction").passed and rep.feasible


def test_held_object_is_checked_against_the_other_arm_not_its_fingers(dual_model):
    """Left holds a 0.5 m stick reaching towards the right arm; the right arm turns into it."""
    from rotri_exec.ik import tcp_poses

    q0 = dual_model.home.copy()
    q1 = q0.copy()
    q1[6] = 0.3  # right joint 1: its gripper swings 0.1 m towards +y
    tcp = tcp_poses(dual_model, q0[None])[0, 0]
    centre = tcp[:3] + [0.0, -0.25, 0.0]  # from the left TCP (y = 0.3) to y = -0.2
    stick = {"name": "stick", "shape": {"type": "box", "size": [0.04, 0.5, 0.04]}, "pose": list(centre) + [0, 0, 0, 1]}
    sc = Scene.from_dict({"objects": [stick], "held": {"left": "stick", "right": None}})
    gr = np.array([[0.0, 1.0], [0.0, 1.0]])
    rep = FeasibilityChecker(dual_model).evaluate(traj([q0, q1], gr), sc)
    c = rep.check("collision")
    assert not c.passed and c.where["group"] == "held"
    assert "stick" in c.where["pair"] and any(n.startswith("right_") for n in c.where["pair"])
    # at the start the stick sits in the left fingers (overlapping them): no collision with its own
    # gripper. At the stick's height the right arm's nearest part is a finger, whose outer face is
    # 0.0505 + 0.0075 = 0.058 m from the right TCP (y = -0.3): it ends at y = -0.242, the stick at -0.2
    rep0 = FeasibilityChecker(dual_model).evaluate(traj([q0], gr[:1]), sc)
    c0 = rep0.check("collision")
    assert c0.passed
    assert c0.details["groups"]["held"]["worst"] == pytest.approx(0.042, abs=1e-6)
    # the same stick free on the table would collide with the left fingers
    free = Scene.from_dict({"objects": [stick]})
    assert not FeasibilityChecker(dual_model).evaluate(traj([q0], [[1.0, 1.0]]), free).check("collision").passed


def test_bad_grasp_inputs_raise(dual_model, rigid):
    _, gr, q = rigid
    with pytest.raises(ObjectNotFound, match="unknown object 'mug'"):
        grasp_schedule(dual_model, traj(q, gr), Scene((), {"left": "mug", "right": None}))
    sc = Scene.from_dict({"objects": [BAR], "held": {"left": "bar"}})
    with pytest.raises(InvalidInput, match="gripper is open"):
        grasp_schedule(dual_model, traj(q, gr), sc)  # says held, but the left gripper is open at step 0


def test_single_arm_hold_drift_from_measured_object_poses(dual_model, rigid):
    """With recorded object poses (an episode), a slipping grasp shows as TCP -> object drift."""
    _, gr, q = rigid
    gr = gr.copy()
    gr[:, 1] = 1.0  # only the left gripper closes
    sc = scene()
    checker = FeasibilityChecker(dual_model)
    sched = checker.schedule(traj(q, gr), sc)
    assert np.all(sched.phase[GRASP:] == GraspPhase.LEFT)
    measured = sched.object_poses.copy()
    ok = checker.evaluate(traj(q, gr), sc, object_poses=measured).check("rotri_closure")
    assert ok.passed and ok.details["max_drift_mm"] < 1e-6
    slip = np.linspace(0.0, 0.004, len(q) - GRASP)  # the bar slides 4 mm along x in the fingers
    measured[GRASP:, 0, 0, 3] += slip
    bad = checker.evaluate(traj(q, gr), sc, object_poses=measured).check("rotri_closure")
    assert not bad.passed and bad.where == {"step": len(q) - 1, "arm": "left"}
    assert bad.details["max_drift_mm"] == pytest.approx(4.0, abs=1e-6)
    # let go at the last step, where the recording already has the bar settled 1 cm lower: not a
    # drift (the measured object after a release is where it came to rest, not where the hand is)
    gr2, measured = gr.copy(), sched.object_poses.copy()
    gr2[-1, 0] = 1.0
    measured[-1, 0, 2, 3] -= 0.01
    let_go = checker.evaluate(traj(q, gr2), sc, object_poses=measured).check("rotri_closure")
    assert let_go.passed and let_go.details["max_drift_mm"] < 1e-6


def test_the_motion_into_a_release_step_is_part_of_the_hold(dual_model, rigid):
    """A gripper acts at rest at the step whose command changes (TOPP-RA's segments end there, and
    the world steps the same way), so the hands move into the release step still holding: the
    right TCP 3 cm off the hold there, then opening, is a 30 mm drift. (Before, the hold's run
    ended one step early and this passed: the policy's one-step gripper blips reached the final
    check of the timed trajectory, 47-69 mm there, instead of the projection.)"""
    tg, gr, _ = rigid
    tg, gr = tg.copy(), gr.copy()
    T = len(tg)
    tg[-1, 1, 1] += 0.03  # the right TCP's last target: 3 cm along y, off the bar
    gr[-1, 1] = 1.0  # where the right gripper opens
    q = solve(dual_model, tg)
    sched = grasp_schedule(dual_model, traj(q, gr), scene())
    assert sched.events[-1] == {"step": T - 1, "arm": "right", "event": "release", "object": "bar"}
    assert sched.phase[-1] == GraspPhase.LEFT  # the hold's run ends at T - 2
    c = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), scene()).check("rotri_closure")
    assert not c.passed and c.where == {"step": T - 1, "arm": "right"}
    assert c.details["max_drift_mm"] == pytest.approx(30.0, abs=0.5)
    # the same release without the motion keeps the hold's pose there: it passes
    tg2, gr2 = bar_lift()
    gr2[-1, 1] = 1.0
    c2 = FeasibilityChecker(dual_model).evaluate(traj(solve(dual_model, tg2), gr2, 0.1), scene()).check("rotri_closure")
    assert c2.passed and c2.details["max_drift_mm"] < 0.5
    # a one-step blip: closed at one step, open at the next, 3 cm away: the motion between is held
    tg3, gr3 = bar_lift()
    gr3[:, 1] = 1.0
    gr3[GRASP + 1, 1] = 0.0  # the right closes on the bar at GRASP + 1 (the left holds it since GRASP)
    tg3[GRASP + 2, 1, 1] += 0.03
    c3 = FeasibilityChecker(dual_model).evaluate(traj(solve(dual_model, tg3), gr3, 0.1), scene()).check("rotri_closure")
    assert not c3.passed and c3.where["step"] == GRASP + 2
    assert c3.details["max_drift_mm"] == pytest.approx(30.0, abs=1.0)


def test_the_projection_keeps_the_hold_up_to_the_release_step(dual_model, rigid):
    """The projection's closure equalities cover the release step too (the check measures it):
    the right TCP 3 cm off at the step where it opens is pulled back onto the hold."""
    from rotri_exec.projection import Projector

    tg, gr, _ = rigid
    tg, gr = tg.copy(), gr.copy()
    tg[-1, 1, 1] += 0.03
    gr[-1, 1] = 1.0
    checker = FeasibilityChecker(dual_model)
    res = Projector(dual_model, checker=checker).project(traj(solve(dual_model, tg), gr, 0.1), scene=scene(),
                                                          budget_s=20.0, proposal=make_proposal(tg, gr, scene=scene()))
    assert res.status.name == "PROJECTED", res.reason
    c = checker.evaluate(res.traj, scene()).check("rotri_closure")
    assert c.passed and c.details["max_drift_mm"] < 2.0
    (run,) = [r for r in c.details["runs"] if r["phase"] == "both"]
    assert run["checked_last"] == run["last"] + 1 == len(tg) - 1
