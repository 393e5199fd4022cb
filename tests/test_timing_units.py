"""Pieces of the timing stage: config validation, segmenting, merging, path geometry."""

import numpy as np
import pytest

from rotri_exec.exceptions import ConfigError
from rotri_exec.timing import StopReason, TimingConfig
from rotri_exec.timing.path import SegmentPath, densify
from rotri_exec.timing.segments import (
    corner_indices,
    gripper_events,
    merge_duplicates,
    split_segments,
)


@pytest.mark.parametrize("kwargs, match", [
    ({"velocity": 3.2}, "velocity"), ({"velocity": -1.0}, "velocity"), ({"acceleration": 25.0}, "acceleration"),
    ({"rate_hz": 0.0}, "rate_hz"), ({"rate_hz": 300.0}, "rate_hz"), ({"tcp_speed": 1.5}, "tcp_speed"),
    ({"velocity": [1.0] * 5}, "12 values"), ({"gridpoints_per_interval": 0}, "gridpoints"),
    ({"gripper_dwell": 0.1, "gripper_settle": 0.2}, "gripper_dwell"), ({"path_tolerance": 0.0}, "path_tolerance"),
    ({"solver": "qpoases"}, "solver"),
])
def test_config_rejects_out_of_range_values(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TimingConfig(**kwargs)


def test_config_accepts_hardware_maxima_and_per_joint_limits():
    cfg = TimingConfig(velocity=3.14, acceleration=20.0, rate_hz=250.0)
    assert cfg.vel.shape == (12,) and cfg.acc.max() == 20.0
    v = np.linspace(1.0, 3.0, 12)
    np.testing.assert_array_equal(TimingConfig(velocity=v).vel, v)


def test_merge_keeps_first_and_last_and_drops_near_duplicates():
    q = np.zeros((6, 12))
    q[1] = 1e-7
    q[2] = 1.0
    q[3] = 1.0 + 1e-7
    q[4] = 2.0
    q[5] = 2.0 + 1e-6
    keep = merge_duplicates(q, 1e-5)
    np.testing.assert_array_equal(keep, [0, 2, 5])  # the last replaces its near-duplicate


def test_corners_and_gripper_events_are_found():
    e0, e1 = np.eye(12)[0], np.eye(12)[1]
    q = np.array([0 * e0, e0, 2 * e0, 2 * e0 + e1, 3 * e0 + 2 * e1])
    assert corner_indices(q, np.deg2rad(60)).tolist() == [2]  # 90 deg at 2; 45 deg at 3
    assert corner_indices(q, np.deg2rad(30)).tolist() == [2, 3]
    g = np.array([[1, 1], [1, 1], [0.5, 1], [0.5, 1], [0.5, 0]])
    assert gripper_events(g, 1e-3).tolist() == [2, 4]


def test_split_segments_at_events_with_dwell_in_proportion():
    cfg = TimingConfig()
    q = np.linspace(0, 1, 6)[:, None] * np.ones(12)
    g = np.ones((6, 2))
    g[3:, 0] = 0.5  # half a stroke at waypoint 3
    segs = split_segments(q, g, cfg)
    assert [(s.first, s.last, s.stop) for s in segs] == [(0, 3, StopReason.GRIPPER), (3, 5, StopReason.END)]
    assert segs[0].dwell == pytest.approx(0.5 * cfg.gripper_dwell)
    np.testing.assert_array_equal(segs[0].gripper, [1, 1])
    np.testing.assert_array_equal(segs[0].gripper_after, [0.5, 1])
    np.testing.assert_array_equal(segs[1].gripper, [0.5, 1])


def test_spline_passes_through_waypoints_with_chord_length_parameter():
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(scale=0.1, size=(9, 12)), axis=0)
    p = SegmentPath(q, 3)
    np.testing.assert_allclose(p(p.knots), q, atol=1e-12)
    assert p.length == pytest.approx(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
    assert len(p.gridpoints) == 8 * 3 + 1 and np.all(np.isin(p.knots, p.gridpoints))
    # derivatives are those of the spline: finite differences
    s = np.linspace(0.01, p.length - 0.01, 7)
    h = 1e-6
    np.testing.assert_allclose(p.d1(s), (p(s + h) - p(s - h)) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(p.d2(s), (p.d1(s + h) - p.d1(s - h)) / (2 * h), atol=1e-5)


def test_deviation_of_a_line_is_zero_and_of_a_parabola_is_its_sagitta():
    q = np.linspace(0, 1, 4)[:, None] * np.arange(1, 13)
    assert SegmentPath(q).deviation().max() < 1e-12
    # 3 points on a corner: the spline is the parabola through them; its largest distance
    # from the two chords (same parameter) is reached inside the intervals
    e0, e1 = np.eye(12)[0], np.eye(12)[1]
    p = SegmentPath(np.array([0 * e0, e0 + 0.2 * e1, 2 * e0]))
    assert 0 < p.deviation().max() < 0.2
    dq = densify(p.q, p.deviation() > 0.01)
    assert len(dq) == 5  # both intervals split once
    assert SegmentPath(dq).deviation().max() < p.deviation().max()
