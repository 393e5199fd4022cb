"""The keypose heuristic on hand-built sequences with known answers, and its scoring."""

import numpy as np
import pytest

from rotri_exec.exceptions import ShapeError
from rotri_exec.tasks.keyposes import KeyposeConfig, discover_keyposes, match_keyposes


def moving(T, speed=1.0):
    return np.full((T, 12), speed)


def test_gripper_toggle_stop_and_last_step():
    T = 30
    qd = moving(T)
    g = np.ones((T, 2))
    g[10:, 0] = 0.0  # left closes at step 10
    qd[20] = 0.0  # both arms stop at step 20 (only there)
    assert discover_keyposes(qd, g).tolist() == [10, 20, 29]


def test_one_arm_stopped_is_not_a_stop():
    T = 20
    qd = moving(T)
    qd[8, :6] = 0.0  # the left arm stops, the right still moves
    assert discover_keyposes(qd, np.ones((T, 2))).tolist() == [19]
    qd[8, 6:] = 0.05  # now both are within 0.1 rad/s
    assert discover_keyposes(qd, np.ones((T, 2))).tolist() == [8, 19]


def test_a_stop_next_to_a_gripper_change_is_not_a_stop_and_cooldown_applies():
    T = 40
    qd = moving(T)
    g = np.ones((T, 2))
    qd[9:12] = 0.0
    g[10:, 1] = 0.0  # right closes at 10: stops at 9..11 are masked by the gripper-unchanged rule
    qd[20:30] = 0.0  # a long stop: first at 20, then again only after the 4-step cooldown
    k = discover_keyposes(qd, g).tolist()
    assert k == [10, 20, 25, 39]
    assert discover_keyposes(qd, g, KeyposeConfig(cooldown=10)).tolist() == [10, 20, 39]


def test_adjacent_last_keyposes_drop_the_second_to_last():
    T = 10
    qd = moving(T)
    g = np.ones((T, 2))
    g[9:, 0] = 0.0  # a toggle at the last step, and the step before is a stop
    qd[8] = 0.0
    # step 8 is T-2: never a stop; toggle at 9 == last: one keypose
    assert discover_keyposes(qd, g).tolist() == [9]
    g = np.ones((T, 2))
    g[8:, 0] = 0.0  # toggle at 8, last at 9 -> 8 is dropped
    assert discover_keyposes(moving(T), g).tolist() == [9]


def test_shape_mismatch_is_a_typed_error():
    with pytest.raises(ShapeError):
        discover_keyposes(np.zeros((5, 12)), np.ones((4, 2)))


def test_match_counts_one_to_one_within_tolerance():
    m = match_keyposes([10, 11, 30], [10, 31], tol=1)
    assert (m.matched, m.precision, m.recall) == (2, pytest.approx(2 / 3), 1.0)
    m0 = match_keyposes([10, 11, 30], [10, 31], tol=0)
    assert (m0.matched, m0.recall) == (1, 0.5)
