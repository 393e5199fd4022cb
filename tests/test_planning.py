"""The OMPL fallback: the go-around case, statuses, the hold under the closure, path tools."""

import numpy as np
import pytest

from rotri_exec.checks import FeasibilityChecker
from rotri_exec.geometry.world import geometry_placements
from rotri_exec.ik import tcp_poses
from rotri_exec.planning import (
    FallbackPlanner,
    PlannerConfig,
    PlanningStatus,
    StateValidity,
    interpolate,
)
from rotri_exec.planning.planner import segment_valid, shortcut
from rotri_exec.projection.cases import go_around_case, hold_case
from rotri_exec.rotri import relative_pose
from rotri_exec.types import JointTrajectory


@pytest.fixture(scope="module")
def around(dual_model):
    return go_around_case(dual_model)


@pytest.fixture(scope="module")
def checker(dual_model):
    return FeasibilityChecker(dual_model)


def test_go_around_is_solved_and_passes_every_check(dual_model, around, checker):
    q0, q1 = around.traj.q[0], around.traj.q[-1]
    straight = JointTrajectory.create(interpolate(np.stack([q0, q1]), 0.05))
    assert not checker.evaluate(straight).check("collision").passed  # the premise: a local minimum
    res = FallbackPlanner(dual_model).plan(q0, q1, time_budget_s=5.0)
    assert res.status is PlanningStatus.SOLVED, res.reason
    assert res.planner == "RRTConnect"
    np.testing.assert_allclose(res.path[0], q0, atol=1e-9)
    np.testing.assert_allclose(res.path[-1], q1, atol=1e-9)
    assert np.abs(np.diff(res.path, axis=0)).max() <= 0.05 + 1e-9
    report = checker.evaluate(JointTrajectory.create(res.path), None)  # swept at 5 mm
    assert report.feasible, report.summary()
    assert report.check("collision").worst == pytest.approx(res.min_distance, abs=0.03) or res.min_distance >= 0.03


def test_straight_segment_when_free(dual_model, around):
    q0 = around.traj.q[0]
    q1 = q0.copy()
    q1[:6] += 0.05
    res = FallbackPlanner(dual_model).plan(q0, q1, time_budget_s=1.0)
    assert res.status is PlanningStatus.SOLVED and res.planner == "straight"


def test_start_and_goal_invalid(dual_model, around):
    bad = around.traj.q[5]  # the grippers overlap here
    planner = FallbackPlanner(dual_model)
    assert planner.plan(bad, around.traj.q[-1]).status is PlanningStatus.START_INVALID
    assert planner.plan(around.traj.q[0], bad).status is PlanningStatus.GOAL_INVALID
    outside = around.traj.q[0].copy()
    outside[2] = dual_model.upper[2] + 0.1
    assert planner.plan(outside, around.traj.q[-1]).status is PlanningStatus.START_INVALID


def test_tiny_budget_times_out(dual_model, around):
    res = FallbackPlanner(dual_model).plan(around.traj.q[0], around.traj.q[-1], time_budget_s=1e-4)
    assert res.status is PlanningStatus.TIMEOUT
    assert len(res.path) == 0 and res.reason


def test_bimanual_hold_is_planned_under_the_closure(dual_model):
    """Both arms hold the bar: every state of the path keeps the grasp-time relative pose."""
    case = hold_case(dual_model, drift=0.0, travel=0.08)
    q0, q1 = case.traj.q[0], case.traj.q[-1]
    tcp = tcp_poses(dual_model, np.stack([q0, q1]))
    from rotri_exec.spatial import pose_to_matrix

    T_l, T_r = pose_to_matrix(tcp[0, 0]), pose_to_matrix(tcp[0, 1])
    bar = pose_to_matrix(case.scene.object("bar").pose)
    held = {"left": ("bar", np.linalg.inv(T_l) @ bar), "right": ("bar", np.linalg.inv(T_r) @ bar)}
    res = FallbackPlanner(dual_model).plan(q0, q1, scene=case.scene, held=held, time_budget_s=10.0)
    assert res.status is PlanningStatus.SOLVED, res.reason
    out = tcp_poses(dual_model, res.path)
    rel = relative_pose(out[:, 0], out[:, 1])
    ref = relative_pose(tcp[0, 0], tcp[0, 1])
    assert np.linalg.norm(rel[:, :3] - ref[:3], axis=1).max() <= 2e-4  # the IK tolerance
    np.testing.assert_allclose(res.path[-1], q1, atol=2e-3)
    # a goal that breaks the closure is reported as such
    broken = q1.copy()
    broken[6] += 0.1
    res = FallbackPlanner(dual_model).plan(q0, broken, scene=case.scene, held=held, time_budget_s=1.0)
    assert res.status is PlanningStatus.CLOSURE_IMPOSSIBLE


def test_shortcut_and_segment_check(dual_model, around):
    validity = StateValidity(dual_model, 0.01)
    q0 = around.traj.q[0]
    mid = q0.copy()
    mid[0] += 0.02
    q1 = q0.copy()
    q1[0] += 0.04
    path = np.stack([q0, mid, q1])
    out = shortcut(path, lambda a, b: segment_valid(validity, a, b, 0.01))
    assert len(out) == 2  # collinear free vertices collapse
    assert not segment_valid(validity, around.traj.q[0], around.traj.q[-1], 0.01)
    dense = interpolate(np.stack([q0, q1]), 0.005)
    assert len(dense) == 9 and np.abs(np.diff(dense, axis=0)).max() <= 0.005 + 1e-12


def test_config_validation():
    from rotri_exec.exceptions import ConfigError

    with pytest.raises(ConfigError, match="segment_resolution"):
        PlannerConfig(segment_resolution=0.0)
    with pytest.raises(ConfigError, match="attempts"):
        PlannerConfig(attempts=0)


def test_projection_hands_the_go_around_to_the_fallback(dual_model, around, checker):
    """The QP cannot pass one gripper through the other: it says so (collision remains),
    and the planner solves the stretch between the trajectory's free ends."""
    from rotri_exec.projection import ProjectionFailure, ProjectionStatus, Projector

    res = Projector(dual_model).project(around.traj, around.proposal)
    assert res.status is ProjectionStatus.INFEASIBLE
    assert res.failure is ProjectionFailure.COLLISION_REMAINS
    plan = FallbackPlanner(dual_model).plan(around.traj.q[0], around.traj.q[-1], time_budget_s=5.0)
    assert plan.status is PlanningStatus.SOLVED
    assert checker.evaluate(JointTrajectory.create(plan.path)).feasible


def test_a_start_within_the_padding_is_planned_from_and_not_approached(dual_model):
    """The left fingers 4 mm above the table (inside the planner's 10 mm margin, a state the checker
    accepts): the start is where the robot is, so the planner plans from it, no closer to the table."""
    from hard_cases.helpers import DOWN, pose, solve

    from rotri_exec.geometry.world import CollisionWorld

    world = CollisionWorld(dual_model)
    right = tcp_poses(dual_model, dual_model.home[None])[0, 1]

    def at(z):
        q = solve(dual_model, np.stack([pose([0.40, 0.20, z], DOWN), right])[None])[0]
        return q, float(world.min_distances(q[None], groups=("table",))[0])

    lo, hi = dual_model.table_top_z, dual_model.table_top_z + 0.1
    for _ in range(40):  # bisection on the TCP height: table distance 4 mm
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if at(mid)[1] < 0.004 else (lo, mid)
    q0, d0 = at(hi)
    assert 0.0039 < d0 < 0.0041
    validity = StateValidity(dual_model, PlannerConfig().clearance)
    assert not validity(q0)  # the premise: inside the margin
    q1 = at(dual_model.table_top_z + 0.15)[0]
    res = FallbackPlanner(dual_model).plan(q0, q1, time_budget_s=5.0)
    assert res.status is PlanningStatus.SOLVED, res.reason
    np.testing.assert_allclose(res.path[0], q0, atol=1e-9)
    d = world.min_distances(interpolate(res.path, 0.01), groups=("table",))
    assert d.min() >= d0 - 2e-4
    # a start deeper in collision than CheckConfig.start_contact_depth (5 mm) stays invalid
    assert validity.allow_contacts_at(at(dual_model.table_top_z)[0], 0.005) is False


def test_attached_parts_move_with_the_held_one_in_the_planner(dual_model):
    """A fin attached to a held bar: the planner's geometry carries it on the holder's joint (not left
    standing where the scene had it), and bar and fin, one body, are no pair."""
    from rotri_exec.planning.planner import attached_to_held
    from rotri_exec.spatial import pose_to_matrix
    from rotri_exec.types import Scene

    box = lambda name, x: {"name": name, "shape": {"type": "box", "size": [0.02, 0.3, 0.04]},
                           "pose": [x, 0.0, 0.3, 0, 0, 0, 1]}
    scene = Scene.from_dict({"objects": [box("bar", 0.45), box("fin", 0.40)], "attached": {"fin": "bar"}})
    tcp = pose_to_matrix(tcp_poses(dual_model, dual_model.home[None])[0, 0])
    T_tcp_bar = np.linalg.inv(tcp) @ pose_to_matrix(scene.object("bar").pose)
    held = {"left": ("bar", T_tcp_bar), "right": None}
    carried = attached_to_held(scene, held)
    assert set(carried) == {"fin"} and carried["fin"][0] == "bar"
    np.testing.assert_allclose(carried["fin"][1][:3, 3], [-0.05, 0.0, 0.0], atol=1e-12)
    v = StateValidity(dual_model, 0.01, scene, held, carried=carried)
    lay, names = v.layout, v.world.geometry.names
    joint = dual_model.model.frames[dual_model.tcp_frame_ids[0]].parentJoint
    assert lay.joint[names.index("fin")] == joint
    assert lay.joint[names.index("bar")] == joint
    pairs = {frozenset((names[a], names[b])) for a, b in lay.pairs}
    assert frozenset(("bar", "fin")) not in pairs
    assert any("fin" in p and any(n.startswith("right_") for n in p) for p in pairs)  # checked against the arms
    # placed where the held bar's transform puts it: the fin at the left TCP, 5 cm along -x of the bar
    W = geometry_placements(v.world.fk.joints(dual_model.home[None]), lay)[0]
    np.testing.assert_allclose(W[names.index("fin"), :, 3], (tcp @ T_tcp_bar @ carried["fin"][1])[:3, 3],
                               atol=1e-9)
