"""XArmPair against a recording stand-in for xarm-python-sdk's XArmAPI.

The SDK and the xArm controllers cannot exist on this machine, so every test here runs
the backend against ``RecordingXArm``, a stand-in written for these tests from the SDK's
documented API (return codes, ``(code, values)`` tuples, 7-value joint lists): it
records every call with the time on a virtual clock, and can be told to fail. The
virtual clock makes the streaming rate exact and checkable without timing flakiness.
"""

import _thread
import signal
import threading

import numpy as np
import pytest

from rotri_exec.backends import BackendError, ExecutionStatus, XArmConfig, XArmPair
from rotri_exec.backends.xarm import MonotonicClock
from rotri_exec.timing import TimeParameterizer, TimingConfig
from rotri_exec.types import JointTrajectory, TimedTrajectory


class VirtualClock:
    """now() / sleep_until(t): time advances only when someone sleeps (or a call costs time)."""

    def __init__(self):
        self.t = 1000.0
        self.lock = threading.Lock()

    def now(self):
        with self.lock:
            return self.t

    def sleep_until(self, t):
        with self.lock:
            self.t = max(self.t, t)

    def advance(self, dt):
        with self.lock:
            self.t += dt


class RecordingXArm:
    """Stand-in for xarm.wrapper.XArmAPI (one arm): records calls, optionally fails."""

    def __init__(self, ip, is_radian=True, *, log, clock, angles, servo_fail=None, error_at=None,
                 on_servo=None, setup_fail=None):
        self.ip, self.log, self.clock = ip, log, clock
        self.is_radian = is_radian
        self.angles = list(angles) + [0.0]  # the SDK reports 7 joint values
        self.servo_fail = servo_fail  # (servo call index, code)
        self.error_at = error_at  # (servo call index, controller error code)
        self.on_servo = on_servo  # callback(index)
        self.setup_fail = setup_fail  # (method name, code)
        self.n_servo = 0
        self._error = 0

    def _rec(self, name, *args, **kw):
        self.log.append((self.ip, name, args, kw, self.clock.now()))
        if self.setup_fail and self.setup_fail[0] == name:
            return self.setup_fail[1]
        return 0

    def motion_enable(self, enable=True):
        return self._rec("motion_enable", enable)

    def set_mode(self, mode=0):
        return self._rec("set_mode", mode)

    def set_state(self, state=0):
        return self._rec("set_state", state)

    def set_gripper_mode(self, mode):
        return self._rec("set_gripper_mode", mode)

    def set_gripper_enable(self, enable):
        return self._rec("set_gripper_enable", enable)

    def set_gripper_speed(self, speed):
        return self._rec("set_gripper_speed", speed)

    def set_gripper_position(self, pos, wait=False):
        return self._rec("set_gripper_position", pos, wait=wait)

    def get_servo_angle(self, is_radian=None):
        self._rec("get_servo_angle")
        return 0, list(self.angles)

    def get_gripper_position(self):
        self._rec("get_gripper_position")
        return 0, 850

    @property
    def error_code(self):
        return self._error

    def set_servo_angle_j(self, angles, is_radian=None):
        i = self.n_servo
        self.n_servo += 1
        if self.on_servo:
            self.on_servo(i)
        if self.error_at and i == self.error_at[0]:
            self._error = self.error_at[1]
        code = self._rec("set_servo_angle_j", list(angles), is_radian=is_radian)
        if self.servo_fail and i == self.servo_fail[0]:
            return self.servo_fail[1]
        self.angles = list(angles) + [0.0]
        return code

    def disconnect(self):
        self._rec("disconnect")


LEFT, RIGHT = "10.0.0.1", "10.0.0.2"


@pytest.fixture(scope="module")
def timed(dual_model):
    d = np.array([0.2, -0.1, 0.1, 0.0, 0.1, 0.0, -0.2, -0.1, 0.1, 0.0, 0.1, 0.0])
    q = dual_model.home + np.linspace(0, 1, 6)[:, None] * d
    g = np.ones((6, 2))
    g[3:, 1] = 0.0  # the right gripper closes at waypoint 3
    res = TimeParameterizer(dual_model, TimingConfig(rate_hz=100.0)).parameterize(JointTrajectory.create(q, g))
    assert res.ok
    return res.timed


def make_pair(dual_model, q_meas, config=None, clock=None, **per_arm):
    """An XArmPair on stand-ins; per_arm: left={...}, right={...} stand-in options."""
    log, clock = [], clock or VirtualClock()
    arms = {}

    def factory(ip, is_radian=True):
        side = "left" if ip == LEFT else "right"
        sl = slice(0, 6) if side == "left" else slice(6, 12)
        arms[side] = RecordingXArm(ip, is_radian, log=log, clock=clock, angles=q_meas[sl],
                                   **per_arm.get(side, {}))
        return arms[side]

    pair = XArmPair(dual_model, LEFT, RIGHT, config, api_factory=factory, clock=clock)
    return pair, log, arms, clock


def calls(log, ip, name):
    return [c for c in log if c[0] == ip and c[1] == name]


def test_setup_sequence_servo_stream_rate_and_gripper_times(dual_model, timed):
    pair, log, _, _ = make_pair(dual_model, timed.q[0])
    with pair:
        setup = [(c[1], c[2]) for c in log if c[0] == LEFT]
        assert setup == [("motion_enable", (True,)), ("set_mode", (1,)), ("set_state", (0,)),
                         ("set_gripper_mode", (0,)), ("set_gripper_enable", (True,)),
                         ("set_gripper_speed", (3000,))]
        rep = pair.execute(timed)
    assert rep.status is ExecutionStatus.COMPLETED and rep.steps_sent == len(timed.t)
    N = len(timed.t)
    for ip, sl in ((LEFT, slice(0, 6)), (RIGHT, slice(6, 12))):
        servo = calls(log, ip, "set_servo_angle_j")
        assert len(servo) == N
        np.testing.assert_allclose([c[2][0] for c in servo], timed.q[:, sl], atol=0)
        assert all(c[3]["is_radian"] is True for c in servo)
        t = np.array([c[4] for c in servo])
        np.testing.assert_allclose(np.diff(t), 1.0 / timed.rate_hz, atol=1e-9)  # the plan's rate
    # left then right within each period
    servo_all = [c[0] for c in log if c[1] == "set_servo_angle_j"]
    assert servo_all == [LEFT, RIGHT] * N
    # the right gripper closes (0 pulses) once, at the sample where the plan changes it
    k = int(np.nonzero(np.diff(timed.gripper[:, 1]))[0][0]) + 1
    grip, = calls(log, RIGHT, "set_gripper_position")
    assert grip[2] == (0,) and grip[3] == {"wait": False}
    t_servo_k = calls(log, RIGHT, "set_servo_angle_j")[k][4]
    assert grip[4] == t_servo_k
    assert calls(log, LEFT, "set_gripper_position") == []
    assert np.abs(timed.qd[k]).max() < 1e-9  # and the plan is at rest there
    assert not any(c[1] == "set_state" and c[2] == (4,) for c in log)  # no stop on success
    assert calls(log, LEFT, "disconnect") and calls(log, RIGHT, "disconnect")
    np.testing.assert_allclose(rep.q[-1], timed.q[-1])  # measured (stand-in) state


def test_refuses_a_start_far_from_the_measured_state(dual_model, timed):
    q_meas = timed.q[0].copy()
    q_meas[8] += 0.05  # right joint3 is 0.05 rad away
    pair, log, _, _ = make_pair(dual_model, q_meas)
    with pair:
        rep = pair.execute(timed)
    assert rep.status is ExecutionStatus.REFUSED_START
    assert "right joint3" in rep.reason
    assert [c for c in log if c[1] in ("set_servo_angle_j", "set_gripper_position")] == []


def test_accepts_a_start_within_tolerance(dual_model, timed):
    q_meas = timed.q[0] + 0.005
    pair, _, _, _ = make_pair(dual_model, q_meas)
    with pair:
        assert pair.execute(timed).ok


def test_stops_both_arms_when_one_returns_an_error_code(dual_model, timed):
    pair, log, _, _ = make_pair(dual_model, timed.q[0], right={"servo_fail": (5, 1)})
    with pair:
        rep = pair.execute(timed)
    assert rep.status is ExecutionStatus.ABORTED_ERROR
    assert "right arm" in rep.reason and "code 1" in rep.reason
    for ip in (LEFT, RIGHT):
        assert len(calls(log, ip, "set_servo_angle_j")) == 6  # samples 0..5, then nothing
        stops = [c for c in calls(log, ip, "set_state") if c[2] == (4,)]
        assert len(stops) == 1
        assert stops[0][4] >= calls(log, RIGHT, "set_servo_angle_j")[-1][4]
    assert rep.steps_sent == 5 and rep.events_of("error")[0].arm == "right"


def test_stops_both_arms_on_a_controller_error(dual_model, timed):
    pair, log, _, _ = make_pair(dual_model, timed.q[0], left={"error_at": (3, 22)})
    with pair:
        rep = pair.execute(timed)
    assert rep.status is ExecutionStatus.ABORTED_ERROR and "error code 22" in rep.reason
    assert all(any(c[2] == (4,) for c in calls(log, ip, "set_state")) for ip in (LEFT, RIGHT))
    assert len(calls(log, RIGHT, "set_servo_angle_j")) == 4  # sample 4 is never sent


def test_stop_request_and_interrupt_stop_both_arms(dual_model, timed):
    holder = {}
    pair, log, _, _ = make_pair(dual_model, timed.q[0], left={"on_servo": lambda i: i == 7 and holder["p"].stop()})
    holder["p"] = pair
    with pair:
        rep = pair.execute(timed)
    assert rep.status is ExecutionStatus.INTERRUPTED and rep.steps_sent == 8
    assert all(any(c[2] == (4,) for c in calls(log, ip, "set_state")) for ip in (LEFT, RIGHT))

    pair, log, _, _ = make_pair(dual_model, timed.q[0], XArmConfig(max_lag=10.0),
                                right={"on_servo": lambda i: i == 3 and _thread.interrupt_main()})
    pair.clock = MonotonicClock()  # real time, so that the main thread is waiting when it comes
    # interrupt_main() does nothing unless SIGINT has Python's default handler, which a library
    # loaded by an earlier test may have replaced (the run then ends COMPLETED): set it
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pair:
            rep = pair.execute(timed)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert rep.status is ExecutionStatus.INTERRUPTED and "keyboard" in rep.reason
    assert all(any(c[2] == (4,) for c in calls(log, ip, "set_state")) for ip in (LEFT, RIGHT))
    assert len(calls(log, LEFT, "set_servo_angle_j")) < len(timed.t)


def test_stops_when_streaming_falls_behind(dual_model, timed):
    clock = VirtualClock()
    pair, log, _, _ = make_pair(dual_model, timed.q[0], clock=clock,
                                left={"on_servo": lambda i: i == 4 and clock.advance(0.2)})
    with pair:
        rep = pair.execute(timed)
    assert rep.status is ExecutionStatus.ABORTED_ERROR and "behind" in rep.reason
    assert all(any(c[2] == (4,) for c in calls(log, ip, "set_state")) for ip in (LEFT, RIGHT))


def test_real_clock_sends_every_sample_on_an_absolute_schedule(dual_model, timed):
    # a generous lag limit: this shared machine may not schedule the thread in time
    pair, _, _, _ = make_pair(dual_model, timed.q[0], XArmConfig(max_lag=10.0))
    pair.clock = MonotonicClock()
    with pair:
        rep = pair.execute(timed)
    assert rep.ok and rep.steps_sent == len(timed.t)
    assert np.all(rep.t >= np.arange(len(timed.t)) / timed.rate_hz - 1e-9)  # never early


def test_refuses_plans_the_controller_cannot_take(dual_model, timed):
    pair, log, _, _ = make_pair(dual_model, timed.q[0])
    n = 5
    fast = TimedTrajectory(np.arange(n) / 300.0, np.repeat(timed.q[:1], n, 0), np.zeros((n, 12)),
                           np.zeros((n, 12)), np.ones((n, 2)), 300.0)
    jump_q = np.repeat(timed.q[:1], n, 0)
    jump_q[3:, 1] += 0.1  # shoulder 0.1 rad in one sample: the TCP moves ~5 cm
    jump = TimedTrajectory(np.arange(n) / 100.0, jump_q, np.zeros((n, 12)), np.zeros((n, 12)),
                           np.ones((n, 2)), 100.0)
    with pair:
        r1, r2 = pair.execute(fast), pair.execute(jump)
    assert r1.status is ExecutionStatus.REFUSED_PLAN and "250" in r1.reason
    assert r2.status is ExecutionStatus.REFUSED_PLAN and "left TCP moves" in r2.reason
    assert [c for c in log if c[1] == "set_servo_angle_j"] == []


def test_failed_setup_stops_and_disconnects_the_other_arm(dual_model, timed):
    pair, log, _, _ = make_pair(dual_model, timed.q[0], right={"setup_fail": ("set_mode", 9)})
    with pytest.raises(BackendError, match="right arm.*set_mode.*code 9"):
        pair.connect()
    assert not pair.connected
    assert calls(log, LEFT, "disconnect") and any(c[2] == (4,) for c in calls(log, LEFT, "set_state"))


def test_missing_sdk_is_a_clear_error(dual_model):
    try:
        import xarm  # noqa: F401
        pytest.skip("xarm-python-sdk is installed")
    except ImportError:
        pass
    with pytest.raises(BackendError, match="pip install xarm-python-sdk"):
        XArmPair(dual_model, LEFT, RIGHT).connect()


def test_config_validation():
    from rotri_exec.exceptions import ConfigError

    with pytest.raises(ConfigError, match="start_tolerance"):
        XArmConfig(start_tolerance=0.0)
    with pytest.raises(ConfigError, match="gripper_speed"):
        XArmConfig(gripper_speed=100)


def test_first_gripper_command_is_sent_when_the_measured_gripper_differs(dual_model, timed):
    closed = TimedTrajectory(timed.t, timed.q, timed.qd, timed.qdd, np.zeros_like(timed.gripper), timed.rate_hz)
    pair, log, _, _ = make_pair(dual_model, timed.q[0])  # the stand-in reports 850 pulses: open
    with pair:
        rep = pair.execute(closed)
    assert rep.ok
    for ip in (LEFT, RIGHT):
        grip, = calls(log, ip, "set_gripper_position")  # once, at the first sample, then no change
        assert grip[2] == (0,)
        assert grip[4] == calls(log, ip, "set_servo_angle_j")[0][4]
    assert np.abs(timed.qd[0]).max() < 1e-9  # the plan starts at rest
