"""Hard cases for the timing (like TOPPRA's problem suite): random walks with duplicates,
stalls, reversals, tiny steps, sharp turns and gripper toggles. Each one is either timed
within every limit, exactly from the first to the last waypoint, or reported with a
status; none raises. The continuous trajectory is also checked between the controller's
samples, on a 2 kHz clock."""

import numpy as np
import pytest

from rotri_exec.timing import TimeParameterizer, TimingConfig, TimingStatus
from rotri_exec.timing.sampling import sample
from rotri_exec.types import JointTrajectory

V, A = 2.14, 10.0


def hard_path(home, seed):
    rng = np.random.default_rng(seed)
    T = int(rng.integers(2, 40))
    steps = rng.normal(scale=rng.choice([1e-6, 1e-3, 0.02, 0.1]), size=(T - 1, 12))
    kind = seed % 5
    if kind == 1:  # duplicates and stalls
        steps[rng.random(T - 1) < 0.4] = 0.0
    elif kind == 2:  # reversals: sharp corners
        steps[1::2] *= -1.0
    elif kind == 3:  # one joint only, then another: right-angle corners
        steps[:] = 0.0
        for i in range(T - 1):
            steps[i, i % 12] = 0.05
    q = home + np.concatenate([np.zeros((1, 12)), np.cumsum(steps, axis=0)])
    g = np.ones((T, 2))
    if kind == 4 and T > 3:  # gripper toggles, some at duplicated waypoints
        for k in rng.integers(1, T, size=3):
            g[k:, int(rng.integers(0, 2))] = float(rng.random() < 0.5)
            q[k] = q[k - 1]
    return JointTrajectory.create(q, g)


@pytest.mark.parametrize("seed", range(40))
def test_hard_case_is_timed_within_limits_or_reported(dual_model, seed):
    path = hard_path(dual_model.home, seed)
    timer = TimeParameterizer(dual_model)
    res = timer.parameterize(path)
    if not res.ok:
        assert res.status in (TimingStatus.PATH_DEVIATION, TimingStatus.JOINT_LIMITS), res.reason
        return
    tt = res.timed
    # exact ends, up to the merge tolerance when the whole path is within it of its start
    tol = TimingConfig().merge_tolerance
    np.testing.assert_allclose(tt.q[0], path.q[0], atol=1e-12)
    np.testing.assert_allclose(tt.q[-1], path.q[-1], atol=tol)
    if np.abs(path.q - path.q[0]).max() > tol:
        np.testing.assert_allclose(tt.q[-1], path.q[-1], atol=1e-12)
    assert np.abs(tt.qd).max() <= V * 1.005 and np.abs(tt.qdd).max() <= A * 1.005
    assert np.abs(tt.qd[[0, -1]]).max() < 1e-9
    np.testing.assert_array_equal(tt.gripper[0], path.gripper[0])
    np.testing.assert_array_equal(tt.gripper[-1], path.gripper[-1])
    # between the controller's samples: the same pieces on a 2 kHz clock
    pieces, _, _ = timer._time_segments(path.q, path.gripper, None)
    fine = sample(pieces, 2000.0)
    assert np.abs(fine.qd).max() <= V * 1.005 and np.abs(fine.qdd).max() <= A * 1.005
    assert res.max_acc_ratio <= 1.005 and res.max_vel_ratio <= 1.005


@pytest.mark.parametrize("rate", [10.0, 50.0, 250.0])
def test_any_controller_rate_keeps_the_gripper_at_rest(dual_model, rate):
    path = hard_path(dual_model.home, 4)
    res = TimeParameterizer(dual_model, TimingConfig(rate_hz=rate)).parameterize(path)
    assert res.ok
    tt = res.timed
    change = np.nonzero(np.abs(np.diff(tt.gripper, axis=0)).max(axis=1) > 0)[0]
    for k in change:
        assert np.abs(tt.qd[k:k + 2]).max() < 1e-9
        np.testing.assert_array_equal(tt.q[k], tt.q[k + 1])
