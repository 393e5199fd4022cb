"""Release support: letting go of an object in mid-air is refused, placing it is not.

The case: the left TCP (pointing down) holds a box 20 x 50 x 80 mm between its pads, box
centre 30 mm above the TCP; it stays still and opens its gripper at step 3. The box's
bottom is then ``height`` above the table top: the drop height the check must report.
Real model, IK, Coal and the executor.
"""

import math

import numpy as np
import pytest
from hard_cases.helpers import pose, solve, traj

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.checks.context import CheckContext
from rotri_exec.checks.release import ReleaseSupportCheck
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import ConfigError
from rotri_exec.grasping.schedule import GraspPhase, GraspSchedule
from rotri_exec.ik import tcp_poses
from rotri_exec.pipeline import Executor, PlanStatus
from rotri_exec.plan import InfeasibleReason
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn, Scene

SIZE = (0.02, 0.05, 0.08)  # box [m]; y along the closing axis; its bottom 10 mm below the TCP
ABOVE_TCP = 0.03  # box centre above the TCP [m]
T, OPEN_AT = 6, 3


def _box(name, centre, size=SIZE) -> dict:
    return {"name": name, "shape": {"type": "box", "size": list(size)}, "pose": list(centre) + [0, 0, 0, 1]}


def held_box(model, height: float, extra: list | None = None):
    """(q [T, 12], gripper [T, 2], scene, tcp [2, 7]): the left holds the box with its bottom
    ``height`` above the table; the gripper opens at OPEN_AT."""
    z_tcp = model.table_top_z + height + 0.5 * SIZE[2] - ABOVE_TCP
    left = pose([0.40, 0.20, z_tcp])
    right = tcp_poses(model, model.home[None])[0, 1]
    q = solve(model, np.repeat(np.stack([left, right])[None], T, 0))
    g = np.zeros((T, 2))
    g[:, 1] = 1.0
    g[OPEN_AT:, 0] = 1.0
    centre = [0.40, 0.20, z_tcp + ABOVE_TCP]
    scene = Scene.from_dict({"objects": [_box("box", centre)] + (extra or []), "held": {"left": "box"}})
    return q, g, scene, np.stack([left, right])


def still_proposal(q, g, scene, tcp) -> Proposal:
    """The TCPs held at ``tcp`` [2, 7] for T steps with grippers ``g``, from state (q[0], g[0])."""
    path = np.repeat(tcp[None], T, 0)
    return Proposal(RobotStateIn.create(q[0], g[0]), ArmTrajectory.create(path[:, 0], g[:, 0]),
                    ArmTrajectory.create(path[:, 1], g[:, 1]), 0.05, scene=scene)


def release(model, q, g, scene, **cfg):
    return FeasibilityChecker(model, CheckConfig(**cfg)).evaluate(traj(q, g), scene).check("release_support")


@pytest.mark.parametrize("height", [0.10, 0.25])
def test_a_release_in_mid_air_is_a_drop_of_the_known_height(dual_model, height):
    q, g, scene, _ = held_box(dual_model, height)
    c = release(dual_model, q, g, scene)
    assert not c.passed
    assert c.where == {"step": OPEN_AT, "arm": "left", "object": "box"}
    assert c.details["support"] == "table" and c.details["releases"] == 1
    assert c.details["drop_height"] == pytest.approx(height, abs=1e-6)
    assert c.worst == pytest.approx(0.03 - height, abs=1e-6)
    assert np.isnan(c.values[:OPEN_AT]).all() and c.values[OPEN_AT] == pytest.approx(c.worst)


@pytest.mark.parametrize("height,drop,passed", [(0.01, 0.03, True), (0.029, 0.03, True), (0.031, 0.03, False),
                                                (0.01, 0.005, False), (0.30, math.inf, True)])
def test_placing_within_release_drop_passes(dual_model, height, drop, passed):
    q, g, scene, _ = held_box(dual_model, height)
    c = release(dual_model, q, g, scene, release_drop=drop)
    assert c.passed is passed
    if math.isfinite(drop):
        assert c.details["drop_height"] == pytest.approx(height, abs=1e-6)


def test_the_nearest_support_may_be_another_object(dual_model):
    """Released 15 cm above the table but 2 cm above a pillar standing under it."""
    top = dual_model.table_top_z + 0.13
    pillar = _box("pillar", [0.40, 0.20, 0.5 * (dual_model.table_top_z + top)], (0.05, 0.05, 0.13))
    q, g, scene, _ = held_box(dual_model, 0.15, [pillar])
    c = release(dual_model, q, g, scene)
    assert c.passed and c.details["support"] == "pillar"
    assert c.details["drop_height"] == pytest.approx(0.02, abs=1e-6)
    assert not release(dual_model, q, g, scene, release_drop=0.015).passed


@pytest.mark.parametrize("gap", [0.0, 0.01, 0.025])
def test_a_wall_beside_the_object_is_no_support(dual_model, gap):
    """Released 15 cm above the table with a tall wall ``gap`` beside it (and touching it at 0):
    nothing is below it, so it falls the 15 cm onto the table (the wall is not its support)."""
    x_face = 0.40 + 0.5 * SIZE[0] + gap  # the box's +x face is at 0.41
    wall = _box("wall", [x_face + 0.01, 0.20, dual_model.table_top_z + 0.15], (0.02, 0.20, 0.30))
    q, g, scene, _ = held_box(dual_model, 0.15, [wall])
    c = release(dual_model, q, g, scene)
    assert not c.passed and c.details["support"] == "table"
    assert c.details["drop_height"] == pytest.approx(0.15, abs=1e-6)


@pytest.mark.parametrize("edge, supported", [(0.19, False), (0.205, False), (0.215, True)])
def test_a_ledge_holds_it_only_under_its_centre(dual_model, edge, supported):
    """A shelf 2 cm under the released box (15 cm above the table) ends at y = ``edge``; the box
    spans y 0.175-0.225 around its centre at 0.20: over the edge by 1.5 cm with its centre beyond
    it, it would tip off (the world drops it to the table); its centre just over the edge is not
    enough either (the support must reach half-way to the box's sides: to 0.2125); beyond that it rests."""
    top = dual_model.table_top_z + 0.13
    y0 = 0.10
    shelf = _box("shelf", [0.40, 0.5 * (y0 + edge), 0.5 * (dual_model.table_top_z + top)], (0.10, edge - y0, 0.13))
    q, g, scene, _ = held_box(dual_model, 0.15, [shelf])
    c = release(dual_model, q, g, scene)
    assert c.passed is supported and c.details["support"] == ("shelf" if supported else "table")
    assert c.details["drop_height"] == pytest.approx(0.02 if supported else 0.15, abs=1e-6)


def test_a_narrow_bar_under_the_centre_is_no_support(dual_model):
    """A 1 cm bar (a drawer handle, say) 2 cm under the box's centre, across it: the box would tip
    off it; the drop is measured to the table. A 4 cm block there holds it."""
    z_bottom = dual_model.table_top_z + 0.15
    for width, supported in ((0.01, False), (0.04, True)):
        bar = _box("bar", [0.40, 0.20, z_bottom - 0.02 - 0.005], (0.10, width, 0.01))
        q, g, scene, _ = held_box(dual_model, 0.15, [bar])
        c = release(dual_model, q, g, scene)
        assert c.passed is supported and c.details["support"] == ("bar" if supported else "table")


def test_a_thin_support_sunk_into_still_holds_it(dual_model):
    """A 3 mm plate the box has sunk 2 mm into is its support (the column starts at the plate's top)."""
    z_bottom = dual_model.table_top_z + 0.15
    plate = _box("plate", [0.40, 0.20, z_bottom + 0.002 - 0.0015], (0.06, 0.06, 0.003))
    q, g, scene, _ = held_box(dual_model, 0.15, [plate])
    c = release(dual_model, q, g, scene)
    assert c.passed and c.details["support"] == "plate" and c.details["drop_height"] < 0


def test_no_release_nothing_to_check(dual_model):
    q, g, scene, _ = held_box(dual_model, 0.10)
    g[:, 0] = 0.0  # keeps holding
    c = release(dual_model, q, g, scene)
    assert c.passed and c.worst is None and c.details["releases"] == 0


def _schedule(held: np.ndarray, events: list) -> GraspSchedule:
    n = len(held)
    poses = np.tile(pose_to_matrix(np.array([0.4, 0.0, 0.5, 0, 0, 0, 1.0])), (n, 1, 1, 1))
    phase = np.array([GraspPhase.BOTH if (h >= 0).all() else GraspPhase.NONE for h in held])
    return GraspSchedule(("item",), held, np.tile(np.eye(4), (n, 2, 1, 1)), poses, phase, events)


def test_a_handover_release_is_not_a_drop_the_last_hand_letting_go_is():
    """Both hold; the left lets go at step 2 while the right holds (a handover: no drop); the
    right lets go at step 3, nobody holds the item: a drop from its height."""
    held = np.array([[0, 0], [0, 0], [-1, 0], [-1, -1]])
    scene = Scene.from_dict({"objects": [_box("item", [0.4, 0.0, 0.5])]})
    check = ReleaseSupportCheck(CheckConfig())
    left = {"step": 2, "arm": "left", "event": "release", "object": "item"}
    c = check.evaluate(CheckContext(schedule=_schedule(held, [left]), scene=scene, table_z=0.0))
    assert c.passed and c.worst is None and c.details["releases"] == 1
    right = {"step": 3, "arm": "right", "event": "release", "object": "item"}
    c = check.evaluate(CheckContext(schedule=_schedule(held, [left, right]), scene=scene, table_z=0.0))
    assert not c.passed and c.details["releases"] == 2
    assert c.where == {"step": 3, "arm": "right", "object": "item"}
    assert c.details["drop_height"] == pytest.approx(0.5 - 0.5 * SIZE[2])


def test_a_handover_reports_when_the_receiving_hold_began():
    """Held by both from the start: received_at None (a measured hold). The right closing at the
    step the left opens (the schedule lists the left's release first): received_at that step."""
    scene = Scene.from_dict({"objects": [_box("item", [0.4, 0.0, 0.5])]})
    check = ReleaseSupportCheck(CheckConfig())
    left = {"step": 2, "arm": "left", "event": "release", "object": "item"}
    c = check.evaluate(CheckContext(schedule=_schedule(np.array([[0, 0], [0, 0], [-1, 0]]), [left]), scene=scene,
                                    table_z=0.0))
    assert c.details["handovers"] == [{"step": 2, "arm": "left", "object": "item", "received_at": None}]
    right = {"step": 2, "arm": "right", "event": "grasp", "object": "item"}
    c = check.evaluate(CheckContext(schedule=_schedule(np.array([[0, -1], [0, -1], [-1, 0]]), [left, right]),
                                    scene=scene, table_z=0.0))
    assert c.passed and c.details["handovers"] == [{"step": 2, "arm": "left", "object": "item", "received_at": 2}]
    earlier = {"step": 1, "arm": "right", "event": "grasp", "object": "item"}
    c = check.evaluate(CheckContext(schedule=_schedule(np.array([[0, -1], [0, 0], [-1, 0]]), [earlier, left]),
                                    scene=scene, table_z=0.0))
    assert c.details["handovers"][0]["received_at"] == 1


def test_without_a_table_or_other_objects_a_release_is_not_checked():
    held = np.array([[0, -1], [0, -1], [-1, -1]])
    scene = Scene.from_dict({"objects": [_box("item", [0.4, 0.0, 0.5])]})
    c = ReleaseSupportCheck(CheckConfig()).evaluate(CheckContext(
        schedule=_schedule(held, [{"step": 2, "arm": "left", "event": "release", "object": "item"}]), scene=scene,
        table_z=-np.inf))
    assert c.passed and c.worst is None and c.details == {"releases": 1, "unchecked": 1, "handovers": []}


def test_what_rides_on_the_released_object_is_not_its_support(dual_model):
    """A small box rests on the held box's top face (it rides along); releasing the held box
    20 cm above the table is a 20 cm drop, not a 0 mm one onto its own rider."""
    q, g, scene, _ = held_box(dual_model, 0.20)
    held_top = scene.object("box").pose[2] + 0.5 * SIZE[2]
    rider = _box("rider", [0.40, 0.20, held_top + 0.01], (0.02, 0.04, 0.02))
    q, g, scene, _ = held_box(dual_model, 0.20, [rider])
    ch = FeasibilityChecker(dual_model)
    s = ch.schedule(traj(q, g), scene)
    assert s.carrier[0, s.names.index("rider")] == s.names.index("box")  # it rides on the held box
    c = ch.evaluate(traj(q, g), scene).check("release_support")
    assert not c.passed and c.details["support"] == "table"
    assert c.details["drop_height"] == pytest.approx(0.20, abs=1e-6)


def test_the_executor_refuses_the_drop_without_projecting(dual_model):
    q, g, scene, tcp = held_box(dual_model, 0.20)
    ex = Executor(dual_model)
    prop = still_proposal(q, g, scene, tcp)
    plan = ex.plan(prop)
    assert plan.status is PlanStatus.INFEASIBLE and plan.reason_code is InfeasibleReason.UNSUPPORTED_RELEASE
    assert "left gripper lets go of 'box'" in plan.reason and "20.0 cm" in plan.reason
    assert "projection" not in plan.timings_ms
    # placed 1 cm above the table: planned unchanged
    q, g, scene, tcp = held_box(dual_model, 0.01)
    prop = still_proposal(q, g, scene, tcp)
    plan = ex.plan(prop)
    assert plan.feasible, plan.reason
    assert plan.report_before.check("release_support").details["drop_height"] == pytest.approx(0.01, abs=1e-6)


def test_release_drop_validated():
    with pytest.raises(ConfigError, match="`release_drop` must be >= 0"):
        CheckConfig(release_drop=-0.01)
    with pytest.raises(ConfigError, match="`release_drop` must be >= 0"):
        CheckConfig(release_drop=float("nan"))


def test_an_advisory_release_check_reports_but_does_not_refuse(dual_model):
    q, g, scene, tcp = held_box(dual_model, 0.20)
    ex = Executor(dual_model, ExecutorConfig(checks=CheckConfig(advisory=("rotri_prediction", "release_support"))))
    prop = still_proposal(q, g, scene, tcp)
    plan = ex.plan(prop)
    assert plan.feasible, plan.reason
    c = plan.report_before.check("release_support")
    assert not c.passed and c.advisory and c.details["drop_height"] == pytest.approx(0.20, abs=1e-6)
