"""Kinematic simulation: grasp geometry with known answers, a tray carried by both
grippers, dropped when one gripper opens and when the closure drifts."""

import numpy as np
import pytest

from rotri_exec.backends import ExecutionStatus, KinematicSim, create_backend
from rotri_exec.backends.base import Backend, BackendError, backend_class, register_backend
from rotri_exec.exceptions import InvalidInput
from rotri_exec.grasping.fingers import between_fingers, half_height, line_interval
from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.spatial import matrix_to_quat, pose_inv, pose_mul, pose_to_matrix, rotation_angle
from rotri_exec.timing import TimeParameterizer
from rotri_exec.types import JointTrajectory, Scene, SceneObject, Shape

TRAY = Shape("box", (0.30, 0.20, 0.03))
Z = 0.25  # tray height in the air [m]
# side grasps of the tray's long edges: TCP z toward the tray centre, y (closing) vertical
Q_LEFT = matrix_to_quat(np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float))
Q_RIGHT = matrix_to_quat(np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float))


def targets(dz, dy_right=None, y_edge=0.085):
    """[T, 2, 7] TCP targets: both TCPs 15 mm inside the tray's edges, lifted by dz."""
    dz = np.asarray(dz, float)
    dy = np.zeros_like(dz) if dy_right is None else np.asarray(dy_right, float)
    tg = np.zeros((len(dz), 2, 7))
    tg[:, 0, :3] = np.c_[np.full(len(dz), 0.45), np.full(len(dz), y_edge), Z + dz]
    tg[:, 1, :3] = np.c_[np.full(len(dz), 0.45), -y_edge - dy, Z + dz]
    tg[:, 0, 3:], tg[:, 1, 3:] = Q_LEFT, Q_RIGHT
    return tg


@pytest.fixture(scope="module")
def ik(dual_model):
    return TrajectoryIK(dual_model)


@pytest.fixture(scope="module")
def q_grasp(dual_model, ik):
    res = ik.solve(targets([0.0]), dual_model.home)
    assert res.ok
    return res.q[0]


def tray_scene(held=("tray", "tray")):
    tray = SceneObject("tray", TRAY, np.array([0.45, 0.0, Z, 0, 0, 0, 1.0]))
    return Scene((tray,), {"left": held[0], "right": held[1]})


def timed_path(dual_model, ik, q_start, tg, gripper):
    res = ik.solve(tg, q_start)
    assert res.ok
    t = TimeParameterizer(dual_model).parameterize(JointTrajectory.create(res.q, gripper))
    assert t.ok, t.reason
    return t.timed


# ---- geometry -------------------------------------------------------------------------
def test_line_interval_known_answers():
    box = Shape("box", (0.2, 0.1, 0.04))
    T = np.eye(4)
    assert line_interval(box, T, np.zeros(3), np.array([0, 1.0, 0])) == pytest.approx((-0.05, 0.05))
    assert line_interval(box, T, np.array([0, 0, 0.01]), np.array([0, 0, 1.0])) == pytest.approx((-0.03, 0.01))
    assert line_interval(box, T, np.array([0.2, 0, 0]), np.array([0, 1.0, 0])) is None  # beside it
    d = np.array([0, 1.0, 1.0]) / np.sqrt(2)  # diagonal through the centre: limited by z
    assert line_interval(box, T, np.zeros(3), d) == pytest.approx((-0.02 * np.sqrt(2), 0.02 * np.sqrt(2)))
    T2 = pose_to_matrix(np.array([1.0, 2.0, 3.0, 0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]))  # yaw 90
    # rotated: world y is the box's -x axis (0.2 long)
    assert line_interval(box, T2, np.array([1.0, 2.0, 3.0]), np.array([0, 1.0, 0])) == pytest.approx((-0.1, 0.1))
    sph = Shape("sphere", (0.05,))
    assert line_interval(sph, T, np.array([0.03, 0, 0]), np.array([0, 1.0, 0])) == pytest.approx((-0.04, 0.04))
    cyl = Shape("cylinder", (0.02, 0.1))
    assert line_interval(cyl, T, np.zeros(3), np.array([1.0, 0, 0])) == pytest.approx((-0.02, 0.02))
    assert line_interval(cyl, T, np.zeros(3), np.array([0, 0, 1.0])) == pytest.approx((-0.05, 0.05))


def test_between_fingers_needs_the_object_inside_the_open_fingers():
    box = Shape("box", (0.3, 0.2, 0.03))
    T_obj = np.eye(4)
    T_tcp = np.eye(4)  # TCP at the centre, fingers closing along world y: the 0.2 m side
    assert between_fingers(box, T_obj, T_tcp, 0.086, 0.002) is None  # wider than 86 mm
    T_tcp[:3, :3] = pose_to_matrix(np.r_[0, 0, 0, np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)])[:3, :3]
    assert between_fingers(box, T_obj, T_tcp, 0.086, 0.002) == pytest.approx(0.03)  # y = world z
    assert between_fingers(box, T_obj, T_tcp, 0.02, 0.002) is None  # fingers open only 20 mm


def test_half_height_of_rotated_shapes():
    R = pose_to_matrix(np.r_[0, 0, 0, np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)])[:3, :3]  # roll 90
    assert half_height(TRAY, np.eye(3)) == pytest.approx(0.015)
    assert half_height(TRAY, R) == pytest.approx(0.10)
    assert half_height(Shape("cylinder", (0.02, 0.1)), R) == pytest.approx(0.02)


# ---- carrying and dropping --------------------------------------------------------------
def test_carry_tray_held_by_both_grippers(dual_model, ik, q_grasp):
    dz = np.linspace(0.0, 0.10, 20)
    timed = timed_path(dual_model, ik, q_grasp, targets(dz), np.zeros((20, 2)))
    with KinematicSim(dual_model, tray_scene()) as sim:
        rep = sim.execute(timed)
    assert rep.status is ExecutionStatus.COMPLETED
    assert rep.events_of("drop") == [] and rep.events_of("release") == []
    tray = rep.objects["tray"]
    np.testing.assert_allclose(tray[-1, :3], [0.45, 0.0, Z + 0.10], atol=1e-4)  # IK tolerance 0.1 mm
    assert rotation_angle(tray[-1, 3:], np.array([0, 0, 0, 1.0])) < 2e-3
    assert np.all(rep.held == 0)  # held by both at every sample
    # the tray follows the left TCP rigidly: its pose in the TCP frame is constant
    tcp = tcp_poses(dual_model, timed.q)
    rel = pose_mul(pose_inv(tcp[:, 0]), tray)
    assert np.abs(rel[:, :3] - rel[0, :3]).max() < 1e-9
    # the fingers stop on the 30 mm tray although closed to 0
    np.testing.assert_allclose(rep.gripper, 0.03 / 0.086, atol=1e-9)
    assert rep.final_object_poses["tray"] == pytest.approx(tray[-1])


def test_grippers_closing_on_the_tray_grasp_it(dual_model, ik, q_grasp):
    T = 12
    dz = np.r_[0.0, np.linspace(0.0, 0.08, T - 1)]
    g = np.zeros((T, 2))
    g[0] = 1.0  # open at the start, closed from waypoint 1 on (at rest, before lifting)
    timed = timed_path(dual_model, ik, q_grasp, targets(dz), g)
    with KinematicSim(dual_model, tray_scene((None, None))) as sim:
        rep = sim.execute(timed)
    grasps = rep.events_of("grasp")
    assert {e.arm for e in grasps} == {"left", "right", None}  # None: the bimanual hold
    assert all(np.abs(timed.qd[e.step]).max() < 1e-9 for e in grasps)  # at rest
    assert rep.final_object_poses["tray"][2] == pytest.approx(Z + 0.08, abs=1e-4)


def test_grippers_closing_beside_the_tray_grasp_nothing(dual_model, ik):
    q0 = ik.solve(targets([0.0], y_edge=0.16), dual_model.home).q[0]  # 6 cm outside the edges
    timed = timed_path(dual_model, ik, q0, targets([0.0, 0.0, 0.05], y_edge=0.16),
                       np.array([[1, 1], [0, 0], [0, 0]], float))
    scene = tray_scene((None, None))
    with KinematicSim(dual_model, scene) as sim:
        rep = sim.execute(timed)
    assert rep.events_of("grasp") == []
    # never held: it stays on its (unmodelled) support where the scene puts it
    np.testing.assert_array_equal(rep.final_object_poses["tray"], scene.object("tray").pose)
    assert rep.events_of("land") == []


def test_tray_stays_in_the_other_gripper_when_one_opens(dual_model, ik, q_grasp):
    """A pinch holds on its own (the one hold model: the grasp schedule and the task worlds agree)."""
    T = 16
    dz = np.r_[np.linspace(0.0, 0.05, 8), np.linspace(0.05, 0.10, 8)]
    g = np.zeros((T, 2))
    g[8:, 0] = 1.0  # the left gripper opens at waypoint 8 (robot at rest there)
    timed = timed_path(dual_model, ik, q_grasp, targets(dz), g)
    with KinematicSim(dual_model, tray_scene()) as sim:
        rep = sim.execute(timed)
    rel, = rep.events_of("release")
    assert rel.arm == "left"
    assert rep.events_of("drop") == []
    assert rep.final_object_poses["tray"][2] == pytest.approx(Z + 0.10, abs=2e-4)
    assert np.all(rep.held[-1] == [-1, 0])


def test_tray_drops_when_the_closure_drifts(dual_model, ik, q_grasp):
    T = 20
    dz = np.linspace(0.0, 0.10, T)
    dy = np.linspace(0.0, 0.005, T)  # the right TCP moves 5 mm away from the left
    timed = timed_path(dual_model, ik, q_grasp, targets(dz, dy), np.zeros((T, 2)))
    with KinematicSim(dual_model, tray_scene()) as sim:
        rep = sim.execute(timed)
    drop, = rep.events_of("drop")
    assert "closure drifted" in drop.detail
    # independent computation: the first sample whose TCP-to-TCP position moved > 2 mm
    tcp = tcp_poses(dual_model, timed.q)
    rel = pose_mul(pose_inv(tcp[:, 0]), tcp[:, 1])
    drift = np.linalg.norm(rel[:, :3] - rel[0, :3], axis=1)
    assert drop.step == int(np.argmax(drift > 0.002))
    assert rep.final_object_poses["tray"][2] == pytest.approx(0.015, abs=1e-4)  # on the table
    assert rep.events_of("release") == []  # nobody opened: it slipped


def test_rigid_hold_with_one_millimetre_of_drift_is_kept(dual_model, ik, q_grasp):
    T = 20
    timed = timed_path(dual_model, ik, q_grasp, targets(np.linspace(0, 0.1, T), np.linspace(0, 0.001, T)),
                       np.zeros((T, 2)))
    with KinematicSim(dual_model, tray_scene()) as sim:
        rep = sim.execute(timed)
    assert rep.events_of("drop") == []


# ---- interface ----------------------------------------------------------------------------
def test_refuses_a_plan_far_from_the_simulated_state(dual_model, ik, q_grasp):
    timed = timed_path(dual_model, ik, q_grasp, targets([0.0, 0.02]), np.zeros((2, 2)))
    with KinematicSim(dual_model, tray_scene(), q0=dual_model.home) as sim:
        rep = sim.execute(timed)
        assert rep.status is ExecutionStatus.REFUSED_START and rep.steps_sent == 0
        assert "rad from the simulated state" in rep.reason
        np.testing.assert_array_equal(sim.current_state().q, dual_model.home)


def test_state_carries_over_and_observers_see_every_step(dual_model, ik, q_grasp):
    timed = timed_path(dual_model, ik, q_grasp, targets([0.0, 0.03]), np.zeros((2, 2)))
    seen = []
    sim = create_backend("sim", dual_model, tray_scene())
    sim.add_observer(lambda k, t, q, g, poses: seen.append((k, poses["tray"][2, 3])))
    with pytest.raises(BackendError, match="not connected"):
        sim.execute(timed)
    with sim:
        rep = sim.execute(timed)
        assert [k for k, _ in seen] == list(range(len(timed.t)))
        np.testing.assert_allclose(sim.current_state().q, timed.q[-1])
        assert seen[-1][1] == pytest.approx(Z + 0.03, abs=1e-4)
    assert not sim.connected
    assert rep.ok


def test_registry_resolves_lazily_and_rejects_unknown_names(dual_model):
    assert backend_class("sim") is KinematicSim
    with pytest.raises(KeyError, match="valid: .*sim"):
        backend_class("nope")

    class Null(Backend):
        name = "null"

        def _connect(self): pass

        def _disconnect(self): pass

        def current_state(self): ...

        def execute(self, timed, scene=None): ...

    register_backend("null", Null)
    assert isinstance(create_backend("null"), Null)
    register_backend("broken", "rotri_exec.no_such_module:Thing")
    with pytest.raises(BackendError, match="not available"):
        backend_class("broken")


def test_bad_trajectory_is_a_typed_error(dual_model):
    with KinematicSim(dual_model) as sim, pytest.raises(InvalidInput):
        sim.execute(np.zeros((3, 12)))
