"""TimeParameterizer: limits at every sample, durations against references with known or
much finer answers, stops at gripper events, and the cases that break TOPPRA."""

import numpy as np
import pytest
import toppra
import toppra.algorithm as talgo
import toppra.constraint as tcon
from timing_paths import wiggly_path

from rotri_exec.exceptions import InvalidInput, ResultUnavailable
from rotri_exec.kinematics import ArmKinematics
from rotri_exec.timing import StopReason, TimeParameterizer, TimingConfig, TimingStatus
from rotri_exec.timing.path import SegmentPath
from rotri_exec.types import JointTrajectory

V, A = 2.14, 10.0


@pytest.fixture(scope="module")
def timer(dual_model):
    return TimeParameterizer(dual_model)


@pytest.fixture(scope="module")
def wiggly(dual_model):
    return JointTrajectory.create(wiggly_path(dual_model.home))


def test_samples_within_limits_at_every_sample(timer, wiggly):
    res = timer.parameterize(wiggly)
    assert res.status is TimingStatus.OK, res.reason
    tt = res.timed
    assert np.all(np.abs(tt.qd) <= V * 1.005)
    assert np.all(np.abs(tt.qdd) <= A * 1.005)
    # what a position-streaming controller sees: finite differences of the samples
    dt = 1.0 / tt.rate_hz
    assert np.all(np.abs(np.diff(tt.q, axis=0)) / dt <= V * 1.005)
    assert np.all(np.abs(tt.q[2:] - 2 * tt.q[1:-1] + tt.q[:-2]) / dt ** 2 <= A * 1.005)
    # the limits are actually used (time-optimal: some joint reaches a limit)
    assert max(res.max_vel_ratio, res.max_acc_ratio) > 0.99
    assert tt.rate_hz == 100.0 and np.allclose(np.diff(tt.t), 0.01)
    np.testing.assert_allclose(tt.q[0], wiggly.q[0], atol=1e-12)
    np.testing.assert_allclose(tt.q[-1], wiggly.q[-1], atol=1e-12)
    assert np.abs(tt.qd[[0, -1]]).max() < 1e-9


def test_limits_hold_between_samples_on_a_fine_clock(dual_model, wiggly):
    """At 250 Hz (the controller's maximum) the same path is still within the limits."""
    res = TimeParameterizer(dual_model, TimingConfig(rate_hz=250.0)).parameterize(wiggly)
    assert res.ok
    assert np.abs(res.timed.qd).max() <= V * 1.005 and np.abs(res.timed.qdd).max() <= A * 1.005


def test_samples_lie_on_the_spline_through_the_waypoints(timer, wiggly):
    res = timer.parameterize(wiggly)
    path = SegmentPath(wiggly.q)
    # every sample is a point of the path: project by searching the chord-length parameter
    s = np.linspace(0, path.length, 20001)
    pts = path(s)
    tt = res.timed
    d = np.array([np.abs(pts - q).max(axis=1).min() for q in tt.q[::7]])
    assert d.max() < 2e-3  # grid resolution of s: length / 20000 ~ 3e-4 rad per joint at most
    assert res.path_deviation <= TimingConfig().path_tolerance


def test_duration_within_one_percent_of_ten_times_the_gridpoints(dual_model, wiggly):
    cfg = TimingConfig()
    res = TimeParameterizer(dual_model, cfg).parameterize(wiggly)
    fine = TimeParameterizer(dual_model, TimingConfig(gridpoints_per_interval=10 * cfg.gridpoints_per_interval))
    ref = fine.parameterize(wiggly)
    assert res.ok and ref.ok
    assert abs(res.duration - ref.duration) / ref.duration < 0.01
    # and against plain TOPPRA (its own constraints, 10x gridpoints, no correction)
    path = SegmentPath(wiggly.q, 10 * cfg.gridpoints_per_interval)
    inst = talgo.TOPPRA([tcon.JointVelocityConstraint(np.full(12, V)),
                         tcon.JointAccelerationConstraint(np.full(12, A))], path,
                        gridpoints=path.gridpoints, solver_wrapper="seidel", parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory()
    assert traj is not None
    assert abs(res.duration - traj.duration) / traj.duration < 0.01


def test_straight_line_is_the_analytic_trapezoid(timer, dual_model):
    """A straight joint-space line is time-optimal as a trapezoid of the slowest joint."""
    d = np.array([0.5, -0.3, 0.2, 0.1, 0.0, 0.05, 0.0, 0.1, -0.2, 0.0, 0.3, 0.0])
    q = dual_model.home + np.linspace(0, 1, 7)[:, None] * d
    res = timer.parameterize(JointTrajectory.create(q))
    L = np.abs(d).max()
    expected = L / V + V / A  # cruise reached: L = 0.5 > V^2 / A = 0.458
    assert res.ok
    assert res.duration == pytest.approx(expected, rel=3e-3)  # the 0.1% margin on the limits
    assert res.duration >= expected


def test_short_line_is_the_analytic_triangle(timer, dual_model):
    d = np.zeros(12)
    d[3] = 0.01  # V^2 / A = 0.458 > 0.01: never reaches the velocity limit
    res = timer.parameterize(JointTrajectory.create(np.stack([dual_model.home, dual_model.home + d])))
    assert res.ok
    assert res.duration == pytest.approx(2 * np.sqrt(0.01 / A), rel=3e-3)


def test_robot_stops_at_gripper_keyposes_and_gripper_acts_at_rest(timer, dual_model):
    q = wiggly_path(dual_model.home, T=30, seed=3)
    g = np.ones((30, 2))
    g[10:, 0] = 0.0  # left closes at waypoint 10
    g[20:, 1] = 0.0  # right closes at waypoint 20
    res = timer.parameterize(JointTrajectory.create(q, g))
    assert res.ok, res.reason
    assert [s.stop for s in res.segments] == [StopReason.GRIPPER, StopReason.GRIPPER, StopReason.END]
    tt = res.timed
    changes = np.nonzero(np.abs(np.diff(tt.gripper, axis=0)).max(axis=1) > 0)[0]
    assert len(changes) == 2
    for k, wp in zip(changes, (10, 20)):
        np.testing.assert_allclose(tt.q[k], q[wp], atol=1e-12)  # at the keypose
        np.testing.assert_allclose(tt.q[k + 1], q[wp], atol=1e-12)
        assert np.abs(tt.qd[k:k + 3]).max() < 1e-9  # at rest before and after the command
        assert np.abs(tt.qdd[k:k + 2]).max() < 1e-9
    # the keypose times are where the dwells start; the motion before reaches them at rest
    for tk, k in zip(res.keypose_times, changes):
        assert tt.t[k] >= tk - 1e-9 and tt.t[k] - tk < 0.01 + 1e-9
    assert tt.gripper[changes[0] + 1, 0] == 0.0 and tt.gripper[changes[0], 0] == 1.0


def test_gripper_only_path_dwells_without_moving(timer, dual_model):
    q = np.repeat(dual_model.home[None], 4, axis=0)
    g = np.array([[1, 1], [1, 1], [0, 1], [0, 0]], float)
    res = timer.parameterize(JointTrajectory.create(q, g))
    assert res.ok
    tt = res.timed
    assert np.abs(tt.qd).max() == 0.0 and np.abs(tt.q - dual_model.home).max() == 0.0
    cfg = TimingConfig()
    assert res.duration == pytest.approx(2 * cfg.gripper_dwell)  # two full strokes
    np.testing.assert_array_equal(tt.gripper[0], [1, 1])
    np.testing.assert_array_equal(tt.gripper[-1], [0, 0])


def test_duplicate_waypoints_are_merged(timer, dual_model, rng):
    base = dual_model.home + np.linspace(0, 1, 6)[:, None] * np.linspace(0.1, 0.4, 12)
    q = np.repeat(base, 4, axis=0) + 1e-7 * rng.normal(size=(24, 12))  # 4 copies, 1e-7 noise
    res = timer.parameterize(JointTrajectory.create(q))
    assert res.ok, res.reason
    assert res.segments[0].waypoints == 6 and res.segments[0].merged == 18
    clean = timer.parameterize(JointTrajectory.create(base))
    assert res.duration == pytest.approx(clean.duration, rel=1e-3)


def test_exact_duplicates_and_a_single_waypoint(timer, dual_model):
    res = timer.parameterize(JointTrajectory.create(np.repeat(dual_model.home[None], 5, axis=0)))
    assert res.ok and res.duration == 0.0 and len(res.timed.t) == 1
    res = timer.parameterize(JointTrajectory.create(dual_model.home[None]))
    assert res.ok and len(res.timed.t) == 1


def test_sharp_corner_stops_at_the_corner(timer, dual_model):
    h = dual_model.home
    e0, e1 = np.eye(12)[0], np.eye(12)[1]
    q = np.array([h, h + 0.3 * e0, h + 0.3 * e0 + 0.3 * e1])  # a 90 degree corner
    res = timer.parameterize(JointTrajectory.create(q))
    assert res.ok
    assert [s.stop for s in res.segments] == [StopReason.CORNER, StopReason.END]
    tt = res.timed
    # the path never leaves the two edges: joint 0 done before joint 1 moves
    moving1 = tt.q[:, 1] > h[1] + 1e-12
    assert np.all(tt.q[moving1, 0] == pytest.approx(h[0] + 0.3, abs=1e-12))
    # each edge is a rest-to-rest line of 0.3 rad: a triangle profile (0.3 < V^2/A)
    assert res.duration == pytest.approx(2 * 2 * np.sqrt(0.3 / A), rel=3e-3)


def test_zigzag_with_corners_below_the_stop_angle_is_timed(timer, dual_model):
    h = dual_model.home
    q = h + np.array([[0.0, 0.0], [0.1, 0.05], [0.2, 0.0], [0.3, 0.05], [0.4, 0.0]]) @ np.eye(12)[:2]
    res = timer.parameterize(JointTrajectory.create(q))
    # 53 degree turns (below the 60 degree stop angle): one segment, whose spline is
    # densified until it stays within the path tolerance of the zigzag
    assert res.ok, res.reason
    assert len(res.segments) == 1 and res.segments[0].waypoints > 5
    assert res.path_deviation <= TimingConfig().path_tolerance
    assert np.abs(res.timed.qdd).max() <= A * 1.005


def test_start_velocity_continues_a_motion(timer, dual_model):
    d = np.linspace(0.1, 0.4, 12)
    q = dual_model.home + np.linspace(0, 1, 8)[:, None] * d
    v0 = 0.5 * V * d / np.abs(d).max()
    res = timer.parameterize(JointTrajectory.create(q), start_velocity=v0)
    assert res.ok, res.reason
    np.testing.assert_allclose(res.timed.qd[0], v0, atol=1e-6)
    rest = timer.parameterize(JointTrajectory.create(q))
    assert res.duration < rest.duration  # starting in motion saves time
    assert np.abs(res.timed.qdd).max() <= A * 1.005


def test_start_velocity_across_the_path_is_reported(timer, dual_model):
    q = dual_model.home + np.linspace(0, 1, 5)[:, None] * np.eye(12)[0] * 0.3
    res = timer.parameterize(JointTrajectory.create(q), start_velocity=np.eye(12)[1] * 0.5)
    assert res.status is TimingStatus.START_VELOCITY_MISMATCH
    res = timer.parameterize(JointTrajectory.create(q), start_velocity=-np.eye(12)[0] * 0.5)
    assert res.status is TimingStatus.START_VELOCITY_MISMATCH


def test_start_too_fast_to_stop_is_reported_with_toppra_code(timer, dual_model):
    q = dual_model.home + np.linspace(0, 1, 3)[:, None] * np.eye(12)[0] * 0.02
    res = timer.parameterize(JointTrajectory.create(q), start_velocity=np.eye(12)[0] * 2.0)
    # stopping from 2 rad/s at 10 rad/s^2 needs 0.2 rad > 0.02 rad
    assert res.status is TimingStatus.START_UNCONTROLLABLE
    assert res.toppra_code == "FailUncontrollable"
    with pytest.raises(ResultUnavailable):
        _ = res.timed


def test_tcp_speed_limit(dual_model):
    d = np.zeros(12)
    d[1], d[7] = 0.5, -0.4  # shoulders: fast TCP motion
    q = dual_model.home + np.linspace(0, 1, 6)[:, None] * d
    res = TimeParameterizer(dual_model, TimingConfig(tcp_speed=0.25)).parameterize(JointTrajectory.create(q))
    assert res.ok
    tt = res.timed
    for a, arm in enumerate(("left", "right")):  # finite differences of FK positions
        kin = ArmKinematics(base=dual_model.base_placements[arm])
        p = kin.fk(tt.q[:, 6 * a:6 * a + 6])[:, :3, 3]
        v = np.linalg.norm(np.diff(p, axis=0), axis=1) * tt.rate_hz
        assert v.max() <= 0.25 * 1.005
    assert res.max_tcp_ratio > 0.98  # the TCP limit binds
    free = TimeParameterizer(dual_model).parameterize(JointTrajectory.create(q))
    assert free.duration < res.duration


def test_vectorised_sampler_matches_toppra_parametrize_const_accel(dual_model, wiggly):
    """The sampler evaluates TOPPRA's constant-acceleration parametrization itself
    (vectorised); it must agree with toppra's ParametrizeConstAccel on the same profile."""
    from rotri_exec.timing.toppra_solve import SegmentLimits, solve_segment

    path = SegmentPath(wiggly.q, 4)
    prof = solve_segment(path, SegmentLimits(np.full(12, V), np.full(12, A), None), 0, 0.0,
                         allow_slowdown=False)
    ref = toppra.parametrizer.ParametrizeConstAccel(path, prof.ss, prof.sd)
    assert ref.duration == pytest.approx(prof.duration, rel=1e-12)
    t = np.linspace(0, ref.duration, 333)
    s, sd, u = prof.eval(t)
    np.testing.assert_allclose(path(s), ref(t), atol=1e-9)
    np.testing.assert_allclose(path.d1(s) * sd[:, None], ref(t, 1), atol=1e-9)
    np.testing.assert_allclose(path.d1(s) * u[:, None] + path.d2(s) * (sd * sd)[:, None], ref(t, 2), atol=1e-8)


def test_failed_result_raises_and_never_returns_none(timer, dual_model):
    far = np.array([dual_model.home, dual_model.home + 0.02 * np.eye(12)[0]])
    res = timer.parameterize(JointTrajectory.create(far), start_velocity=np.eye(12)[0] * 3.0)
    assert not res.ok
    with pytest.raises(ResultUnavailable, match=res.status.value):
        _ = res.timed


def test_joint_limit_overshoot_of_the_spline_is_reported(dual_model):
    """Two consecutive waypoints at joint 2's upper limit with lower neighbours: the spline
    bulges above the limit between them; the result says so instead of handing it on."""
    h = dual_model.home.copy()
    u = dual_model.upper[1]
    q = np.repeat(h[None], 5, axis=0)
    q[:, 1] = [u - 0.3, u - 0.05, u, u, u - 0.3]
    q[:, 0] = np.linspace(0.0, 0.4, 5)  # other joints keep moving: no duplicates
    res = TimeParameterizer(dual_model).parameterize(JointTrajectory.create(q))
    assert res.status is TimingStatus.JOINT_LIMITS
    assert "outside the joint limits" in res.reason


def test_bad_input_is_a_typed_error(timer, dual_model):
    with pytest.raises(InvalidInput):
        timer.parameterize(np.zeros((3, 12)))
    with pytest.raises(InvalidInput):
        timer.parameterize(JointTrajectory(np.full((3, 12), np.nan), np.ones((3, 2))))
    with pytest.raises(InvalidInput):
        timer.parameterize(JointTrajectory.create(np.zeros((3, 12))), start_velocity=np.zeros(5))


@pytest.mark.parametrize("seed, sd0", [(0, 0.0), (1, 0.0), (2, 0.3)])
def test_compiled_solver_agrees_with_toppra_seidel(dual_model, seed, sd0):
    """The compiled TOPP-RA solves the very problem handed to toppra: same path speeds."""
    from rotri_exec.timing.toppra_solve import SegmentLimits, _solve_once

    path = SegmentPath(wiggly_path(dual_model.home, seed=seed), 3)
    gp = path.gridpoints
    ps, pss = path.d1(gp), path.d2(gp)
    xmax = np.min((V / np.maximum(np.abs(ps), 1e-12)) ** 2, axis=1)
    scale = np.linspace(1.0, 1.3, len(gp))  # per-gridpoint tightening, as the corrections use
    lim = SegmentLimits(np.full(12, V), np.full(12, A), None)
    a = _solve_once(path, gp, ps, pss, xmax, lim, scale, sd0, "toppra")
    b = _solve_once(path, gp, ps, pss, xmax, lim, scale, sd0, "compiled")
    assert a.ok and b.ok
    np.testing.assert_allclose(b.sd, a.sd, rtol=0, atol=1e-6 * a.sd.max())
    assert b.duration == pytest.approx(a.duration, rel=1e-6)


def test_both_solvers_report_an_uncontrollable_start(dual_model):
    from rotri_exec.timing.toppra_solve import SegmentLimits, _solve_once

    path = SegmentPath(dual_model.home + np.linspace(0, 1, 3)[:, None] * np.eye(12)[0] * 0.02)
    gp = path.gridpoints
    lim = SegmentLimits(np.full(12, V), np.full(12, A), None)
    codes = {_solve_once(path, gp, path.d1(gp), path.d2(gp), np.full(len(gp), 1e8), lim, np.ones(len(gp)),
                         2.0, solver).code.name for solver in ("toppra", "compiled")}
    assert codes == {"FailUncontrollable"}


def test_default_and_toppra_solver_give_the_same_timing(dual_model, wiggly):
    a = TimeParameterizer(dual_model, TimingConfig(solver="toppra")).parameterize(wiggly)
    b = TimeParameterizer(dual_model).parameterize(wiggly)
    assert a.ok and b.ok
    assert b.duration == pytest.approx(a.duration, rel=1e-6)
    np.testing.assert_allclose(b.timed.q, a.timed.q, atol=1e-6)
