"""The projection on hand-built cases with known answers, and its output contract."""

import numpy as np
import pytest

from rotri_exec.checks import FeasibilityChecker
from rotri_exec.ik import tcp_poses
from rotri_exec.projection import (
    Hold,
    ProjectionConfig,
    ProjectionFailure,
    ProjectionStatus,
    Projector,
)
from rotri_exec.projection.cases import graze_case, hold_case
from rotri_exec.rotri import relative_pose
from rotri_exec.types import JointTrajectory


@pytest.fixture(scope="module")
def checker(dual_model):
    return FeasibilityChecker(dual_model)


def test_feasible_proposal_passes_through_unchanged(dual_model):
    case = graze_case(dual_model, penetration=-0.03)  # 15 mm apart at the closest step
    res = Projector(dual_model).project(case.traj, case.proposal)
    assert res.status is ProjectionStatus.UNCHANGED
    assert np.abs(res.traj.q - case.traj.q).max() <= 1e-6
    assert res.report.feasible and res.iterations == 0


def test_graze_is_fixed_with_the_geometric_minimum_deviation(dual_model, checker):
    """Gripper bodies 5 mm into each other, margin 2 mm: each TCP must move (5 + 2) / 2 mm
    along y (parallel boxes, symmetric problem); rotation made expensive so that the
    minimum is a translation."""
    margin, pen = 0.002, 0.005
    case = graze_case(dual_model, T=9, penetration=pen)
    assert not checker.evaluate(case.traj).feasible
    cfg = ProjectionConfig(clearance=margin, w_rotation=10.0)
    res = Projector(dual_model, cfg).project(case.traj, case.proposal)
    assert res.status is ProjectionStatus.PROJECTED, res.reason
    after = checker.evaluate(res.traj)
    assert after.feasible
    assert after.check("collision").worst >= margin - 2e-4
    need = 0.5 * (pen + margin)
    assert need * 0.97 <= res.max_ee_deviation <= need * 1.05 + 1e-4
    c = case.info["contact_step"]
    assert res.where == c
    dy = tcp_poses(dual_model, res.traj.q)[c, :, 1] - case.proposal.targets()[c, :, 1]
    assert dy[0] > 0.9 * need and dy[1] < -0.9 * need  # left moves +y, right -y
    # steps far from the contact keep the proposal (smoothness of the correction decays)
    assert np.abs(res.traj.q[0] - case.traj.q[0]).max() < 1e-3


def test_bimanual_hold_with_drift_comes_out_rigid_on_the_midpoint(dual_model, checker):
    """The right target drifts 5 mm along x during a hold of a bar: the output keeps the
    grasp-time relative pose (<= 0.5 mm) and follows the midpoint of the two targets."""
    case = hold_case(dual_model, drift=0.005)
    before = checker.evaluate(case.traj, case.scene)
    assert not before.check("rotri_closure").passed
    res = Projector(dual_model).project(case.traj, case.proposal, case.scene)
    assert res.status is ProjectionStatus.PROJECTED, res.reason
    assert checker.evaluate(res.traj, case.scene).feasible
    tcp = tcp_poses(dual_model, res.traj.q)  # [T, 2, 7]
    rel = relative_pose(tcp[:, 0], tcp[:, 1])
    drift = np.linalg.norm(rel[:, :3] - rel[0, :3], axis=1)
    assert drift.max() <= 5e-4
    tg = case.proposal.targets()
    mid_out = 0.5 * (tcp[:, 0, :3] + tcp[:, 1, :3])
    mid_tg = 0.5 * (tg[:, 0, :3] + tg[:, 1, :3])
    assert np.linalg.norm(mid_out - mid_tg, axis=1).max() <= 3e-4
    assert res.max_ee_deviation == pytest.approx(0.0025, abs=3e-4)  # half the drift each


def test_explicit_hold_gives_the_same_answer(dual_model):
    case = hold_case(dual_model, drift=0.005)
    T = len(case.traj)
    tcp0 = dual_model.tcp_poses(case.traj.q[0])
    from rotri_exec.spatial import pose_to_matrix

    T_lr0 = np.linalg.inv(pose_to_matrix(tcp0[0])) @ pose_to_matrix(tcp0[1])
    a = Projector(dual_model, checker=False).project(case.traj, case.proposal, holds=[Hold(0, T - 1, T_lr0)])
    b = Projector(dual_model).project(case.traj, case.proposal, case.scene)
    assert a.status is ProjectionStatus.PROJECTED
    np.testing.assert_allclose(a.traj.q, b.traj.q, atol=1e-5)


def test_closure_impossible_is_reported(dual_model):
    """A hold whose grasp-time relative pose puts the TCPs 2 m apart cannot be met."""
    case = hold_case(dual_model, drift=0.0)
    T_lr0 = np.eye(4)
    T_lr0[1, 3] = 2.0
    res = Projector(dual_model, checker=False).project(case.traj, case.proposal,
                                                        holds=[Hold(0, len(case.traj) - 1, T_lr0)])
    assert res.status is ProjectionStatus.INFEASIBLE
    assert res.failure is ProjectionFailure.CLOSURE_IMPOSSIBLE
    assert "closure" in res.reason


def test_windowed_and_full_qp_agree(dual_model):
    case = graze_case(dual_model, T=21, penetration=0.005)
    cfg = ProjectionConfig(clearance=0.002, w_rotation=10.0)
    a = Projector(dual_model, cfg).project(case.traj, case.proposal)
    b = Projector(dual_model, ProjectionConfig(clearance=0.002, w_rotation=10.0, window=None)).project(
        case.traj, case.proposal)
    assert a.status is b.status is ProjectionStatus.PROJECTED
    assert a.max_ee_deviation == pytest.approx(b.max_ee_deviation, rel=0.02)


def test_bad_input_is_rejected(dual_model):
    from rotri_exec.exceptions import InvalidInput, RotriError

    case = graze_case(dual_model)
    with pytest.raises(InvalidInput):
        Projector(dual_model).project(case.traj.q)
    short = JointTrajectory.create(case.traj.q[:3], dt=0.05)
    with pytest.raises(RotriError):
        Projector(dual_model).project(short, case.proposal)
    with pytest.raises(RotriError):
        Projector(dual_model).project(case.traj, holds=[Hold(0, 99, np.eye(4))])


def test_velocity_rows_leave_a_result_the_strict_velocity_check_accepts(dual_model, checker):
    """A hold whose steps are faster than the joint speed limit at dt = 4 ms: the rows are
    active at the solution, where the QP meets them only to its tolerance; they aim a hair
    inside the limit so that the checker (strict) accepts the projection."""
    case = hold_case(dual_model, dt=0.004)
    v_raw = np.abs(np.diff(case.traj.q, axis=0)).max() / 0.004
    assert v_raw > ProjectionConfig().velocity  # the input breaks the limit
    res = Projector(dual_model).project(case.traj, case.proposal, case.scene)
    assert res.status is ProjectionStatus.PROJECTED
    vel = checker.evaluate(res.traj, case.scene).check("joint_velocity")
    assert vel.passed and 0.0 <= vel.worst
    v = np.abs(np.diff(res.traj.q, axis=0)).max() / 0.004
    assert v == pytest.approx(ProjectionConfig().velocity, rel=1e-3)  # at the limit, not far inside it


def test_a_spent_time_budget_stops_the_projection(dual_model):
    case = graze_case(dual_model, T=9, penetration=0.005)
    assert Projector(dual_model).project(case.traj, case.proposal).status is ProjectionStatus.PROJECTED
    res = Projector(dual_model).project(case.traj, case.proposal, budget_s=0.0)
    assert res.status is ProjectionStatus.INFEASIBLE and res.failure is ProjectionFailure.BUDGET_EXHAUSTED
    assert "time budget" in res.reason and res.iterations == 0
