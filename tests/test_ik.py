"""Trajectory IK: accuracy on random reachable targets, continuity, unreachable status."""

import numpy as np
import pytest

from rotri_exec.exceptions import QuaternionError, ShapeError
from rotri_exec.ik import IKConfig, IKStatus, TrajectoryIK, tcp_poses
from rotri_exec.spatial import rotation_angle


@pytest.fixture(scope="module")
def ik(dual_model):
    return TrajectoryIK(dual_model)


@pytest.mark.parametrize("arm,a", [("left", 0), ("right", 1)])
def test_ik_random_reachable_targets(dual_model, ik, arm, a):
    rng = np.random.default_rng(7 + a)
    Q = rng.uniform(dual_model.lower, dual_model.upper, size=(1000, 12))
    targets = tcp_poses(dual_model, Q)[:, a]
    res = ik.solve_poses(arm, targets)
    ok = res.status[:, 0] == IKStatus.SUCCESS
    assert ok.mean() >= 0.995
    # verify the successes independently: FK of the returned joints
    q12 = np.zeros((1000, 12))
    q12[:, 6 * a:6 * a + 6] = res.q[:, :6]
    got = tcp_poses(dual_model, q12)[:, a]
    pos = np.linalg.norm(got[:, :3] - targets[:, :3], axis=1)
    rot = rotation_angle(got[:, 3:], targets[:, 3:])
    assert pos[ok].max() <= 1e-4
    assert rot[ok].max() <= 1e-3
    assert np.all(dual_model.within_limits(q12))
    np.testing.assert_allclose(res.pos_err[:, 0], pos, atol=1e-9)


def test_trajectory_ik_is_continuous_and_accurate(dual_model, ik):
    T = 50
    s = np.linspace(0.0, 1.0, T)
    start = tcp_poses(dual_model, dual_model.home[None])[0]
    targets = np.repeat(start[None], T, 0)
    targets[:, 0, 0] += 0.2 * s
    targets[:, 0, 2] -= 0.15 * s
    targets[:, 1, 1] += 0.1 * s
    res = ik.solve(targets, dual_model.home)
    assert res.ok
    assert res.q.shape == (T, 12)
    steps = np.abs(np.diff(np.vstack([dual_model.home, res.q]), axis=0)).max()
    assert steps < 0.1  # no branch flips between neighbours
    got = tcp_poses(dual_model, res.q)
    assert np.linalg.norm(got[..., :3] - targets[..., :3], axis=-1).max() <= 1e-4


def test_warm_start_from_previous_solution_is_kept(dual_model, ik):
    start = tcp_poses(dual_model, dual_model.home[None])
    res = ik.solve(start, dual_model.home)
    res2 = ik.solve(start, dual_model.home, q_init=res.q)
    np.testing.assert_allclose(res2.q, res.q, atol=1e-12)
    assert res2.iterations <= 1


def test_unreachable_target_reports_status(dual_model, ik):
    start = tcp_poses(dual_model, dual_model.home[None])[0]
    targets = np.repeat(start[None], 3, 0)
    targets[1, 0, :3] = [2.0, 0.3, 0.3]  # 2 m away
    res = ik.solve(targets, dual_model.home)
    assert not res.ok
    assert res.status[1, 0] == IKStatus.UNREACHABLE
    assert res.status[0, 0] == IKStatus.SUCCESS and res.status[2, 0] == IKStatus.SUCCESS
    assert np.all(res.status[:, 1] == IKStatus.SUCCESS)
    assert res.pos_err[1, 0] > 1.0
    assert [tuple(x) for x in res.unreachable] == [(1, 0)]


def test_bad_targets_raise_typed_errors(dual_model, ik):
    start = tcp_poses(dual_model, dual_model.home[None])
    with pytest.raises(ShapeError, match="targets"):
        ik.solve(start[:, :, :6], dual_model.home)
    bad = start.copy()
    bad[0, 0, 3:] = 0.0
    with pytest.raises(QuaternionError, match="targets"):
        ik.solve(bad, dual_model.home)
    bad = start.copy()
    bad[0, 1, 0] = np.nan
    with pytest.raises(ValueError, match="targets"):
        ik.solve(bad, dual_model.home)
    with pytest.raises(ShapeError, match="q_start"):
        ik.solve(start, np.zeros(6))


def test_config_validation():
    with pytest.raises(ValueError, match="`pos_tol` must be > 0"):
        IKConfig(pos_tol=-1)


def test_compiled_kernel_matches_the_numpy_iteration(dual_model):
    rng = np.random.default_rng(3)
    Q = rng.uniform(dual_model.lower, dual_model.upper, size=(200, 12))
    targets = tcp_poses(dual_model, Q)[:, 0]
    fast = TrajectoryIK(dual_model, IKConfig(compiled=True)).solve_poses("left", targets)
    ref = TrajectoryIK(dual_model, IKConfig(compiled=False)).solve_poses("left", targets)
    np.testing.assert_array_equal(fast.status, ref.status)
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(fast.pos_err, ref.pos_err, atol=1e-12)
