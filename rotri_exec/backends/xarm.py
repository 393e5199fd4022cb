"""Two real xArm6 through xarm-python-sdk (optional: ``pip install xarm-python-sdk``).

One ``XArmAPI`` per arm by IP, in servo mode (``motion_enable(True)``, ``set_mode(1)``,
``set_state(0)``); a dedicated thread streams ``set_servo_angle_j`` to both arms at the
plan's rate on a fixed-rate clock (absolute schedule ``t0 + k / rate``, so delays do not
accumulate), and sends the gripper commands at the planned samples. It refuses to start
when the measured joints are farther than a small tolerance from the plan's first sample,
refuses plans that break the controller's limits (rate above 250 Hz, a TCP step above
10 mm per sample, a joint outside its range), and stops both arms (``set_state(4)``) on
any error code, on a controller error, when streaming falls behind, on ``stop()`` or on
an interrupt.

The SDK and the controllers cannot exist on a development machine: the tests run this
class against a recording stand-in for ``XArmAPI`` (``api_factory``) and a virtual clock.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robots import xarm6_description as xd
from rotri_exec.backends.base import (
    Backend,
    BackendError,
    Event,
    ExecutionReport,
    ExecutionStatus,
    validate_timed,
)
from rotri_exec.exceptions import ConfigError
from rotri_exec.kinematics import ArmKinematics
from rotri_exec.model import DualArmModel
from rotri_exec.types import ARMS, RobotStateIn, Scene, TimedTrajectory
from rotri_exec.validation import require

log = logging.getLogger(__name__)

MAX_RATE_HZ = 250.0  # the controller drops servo commands that come faster
STOP_STATE = 4


@dataclass(frozen=True)
class XArmConfig:
    """Safety limits and settings of the real-arm backend.

    Attributes:
        start_tolerance: largest joint difference [rad] between the measured state and the
            plan's first sample.
        max_tcp_step: largest TCP displacement [m] between consecutive samples (the
            vendor's servo-mode guidance: about 10 mm).
        max_lag: the streaming thread stops both arms when it is this late [s].
        gripper_speed: xArm gripper speed [r/min].
        gripper_tolerance: a measured openness this far from the plan's first command gets
            that command sent at the start.
    """

    start_tolerance: float = 0.01
    max_tcp_step: float = 0.010
    max_lag: float = 0.05
    gripper_speed: int = 3000
    gripper_tolerance: float = 0.05

    def __post_init__(self):
        require(self, positive=("start_tolerance", "max_tcp_step", "max_lag", "gripper_tolerance"))
        if not 1000 <= self.gripper_speed <= 5000:
            raise ConfigError(f"`gripper_speed` must be in [1000, 5000] r/min. Got {self.gripper_speed}")


class MonotonicClock:
    """Fixed-rate clock: sleeps until an absolute time, spinning the last millisecond."""

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        remaining = t - time.perf_counter()
        if remaining > 0.002:
            time.sleep(remaining - 0.001)
        while time.perf_counter() < t:
            pass


def _sdk_factory() -> Callable:
    try:
        from xarm.wrapper import XArmAPI  # optional extra (rotri-exec[xarm]): the arms' SDK
    except ImportError as exc:
        raise BackendError("the xArm backend needs xarm-python-sdk: pip install xarm-python-sdk==1.18.4") from exc
    return XArmAPI


def openness_to_pulses(g: float) -> int:
    return round(float(np.clip(g, 0.0, 1.0)) * xd.GRIPPER_PULSES_OPEN)


class XArmPair(Backend):
    """Both real arms, left and right, each an ``XArmAPI`` at its IP address.

    Args:
        model: the dual-arm model (joint limits, TCP kinematics for the step check).
        left_ip, right_ip: controller addresses.
        config: safety limits; default :class:`XArmConfig()`.
        api_factory: ``factory(ip, is_radian=True) -> XArmAPI``; default the SDK's.
        clock: object with ``now()`` and ``sleep_until(t)``; default :class:`MonotonicClock`.
    """

    name = "xarm"

    def __init__(self, model: DualArmModel, left_ip: str, right_ip: str, config: XArmConfig | None = None,
                 api_factory: Callable | None = None, clock=None):
        super().__init__()
        self.model = model
        self.ips = (left_ip, right_ip)
        self.config = config or XArmConfig()
        self._factory = api_factory
        self.clock = clock or MonotonicClock()
        self._apis: list = []
        self._stop = threading.Event()
        self._kin = [ArmKinematics(base=model.base_placements[a]) for a in ARMS]

    # ---- connection ------------------------------------------------------------------
    def _connect(self) -> None:
        factory = self._factory or _sdk_factory()
        self._apis = []
        try:
            for arm, ip in zip(ARMS, self.ips):
                api = factory(ip, is_radian=True)
                self._apis.append(api)
                for call, args in (("motion_enable", (True,)), ("set_mode", (1,)), ("set_state", (0,)),
                                   ("set_gripper_mode", (0,)), ("set_gripper_enable", (True,)),
                                   ("set_gripper_speed", (self.config.gripper_speed,))):
                    code = getattr(api, call)(*args)
                    if code != 0:
                        raise BackendError(f"{arm} arm ({ip}): {call}{args} returned code {code}")
        except Exception:
            self._stop_all("connect failed")
            self._close_all()
            raise

    def _disconnect(self) -> None:
        self._close_all()

    def _close_all(self) -> None:
        for api in self._apis:
            try:
                api.disconnect()
            except Exception as exc:  # noqa: BLE001 - keep closing the other arm
                log.error("disconnect failed: %s", exc)
        self._apis = []

    def _stop_all(self, why: str) -> None:
        """set_state(4) on both arms; an error on one does not keep the other moving."""
        for arm, api in zip(ARMS, self._apis):
            try:
                api.set_state(STOP_STATE)
            except Exception as exc:  # noqa: BLE001
                log.error("%s arm: stop failed: %s", arm, exc)
        log.warning("both arms stopped: %s", why)

    def stop(self) -> None:
        """Ask a running execution to stop both arms (thread-safe)."""
        self._stop.set()

    # ---- state -----------------------------------------------------------------------
    def current_state(self) -> RobotStateIn:
        self._require_connected()
        q, g = np.zeros(12), np.ones(2)
        for a, (arm, api) in enumerate(zip(ARMS, self._apis)):
            code, angles = api.get_servo_angle(is_radian=True)
            if code != 0:
                raise BackendError(f"{arm} arm: get_servo_angle returned code {code}")
            q[6 * a:6 * a + 6] = np.asarray(angles, float)[:6]
            code, pos = api.get_gripper_position()
            if code == 0 and pos is not None:
                g[a] = float(np.clip(pos / xd.GRIPPER_PULSES_OPEN, 0.0, 1.0))
        return RobotStateIn.create(q, g)

    # ---- execution -------------------------------------------------------------------
    def check_plan(self, timed: TimedTrajectory) -> str | None:
        """Why the controller cannot take this plan, or None."""
        if timed.rate_hz > MAX_RATE_HZ:
            return f"rate {timed.rate_hz:g} Hz exceeds the controller's {MAX_RATE_HZ:g} Hz"
        inside = self.model.within_limits(timed.q)
        if not np.all(inside):
            return f"sample {int(np.argmin(inside))} is outside the joint limits"
        if len(timed.q) > 1:
            for a, arm in enumerate(ARMS):
                p = self._kin[a].fk(timed.q[:, self.model.arm_slice(arm)])[:, :3, 3]
                step = np.linalg.norm(np.diff(p, axis=0), axis=1)
                if step.max() > self.config.max_tcp_step:
                    return (f"{arm} TCP moves {step.max() * 1e3:.1f} mm between samples {int(step.argmax())} "
                            f"and {int(step.argmax()) + 1} (limit {self.config.max_tcp_step * 1e3:.0f} mm)")
        return None

    def execute(self, timed: TimedTrajectory, scene: Scene | None = None) -> ExecutionReport:
        """Stream a timed trajectory to both arms. ``scene`` is not used (the world is real)."""
        validate_timed(timed)
        self._require_connected()
        N = len(timed.t)
        why = self.check_plan(timed)
        if why:
            return ExecutionReport(ExecutionStatus.REFUSED_PLAN, self.name, why, steps_planned=N)
        state = self.current_state()
        gap = np.abs(state.q - timed.q[0])
        if gap.max() > self.config.start_tolerance:
            j = int(gap.argmax())
            return ExecutionReport(ExecutionStatus.REFUSED_START, self.name,
                                   f"measured joint {j} ({ARMS[j // 6]} joint{j % 6 + 1}) is {gap.max():.4f} rad "
                                   f"from the plan's start (tolerance {self.config.start_tolerance})",
                                   steps_planned=N)
        self._stop.clear()
        run = _Run(N, state.gripper)
        worker = threading.Thread(target=self._stream, args=(timed, run), name="xarm-stream", daemon=True)
        wall0 = time.perf_counter()
        worker.start()
        try:
            while worker.is_alive():
                worker.join(0.05)
        except KeyboardInterrupt:
            self._stop.set()
            worker.join()
            run.interrupt("keyboard interrupt")
        if run.status is not ExecutionStatus.COMPLETED:
            self._stop_all(run.reason or run.status.value)
            run.events.append(Event(run.last_t, max(run.k - 1, 0), "stop", None, None, "set_state(4) on both arms"))
        n = len(run.t)
        return ExecutionReport(run.status, self.name, run.reason, np.array(run.t), timed.q[:n].copy(),
                               timed.gripper[:n].copy(), np.array(run.q_meas).reshape(n, 12),
                               np.full((n, 2), np.nan), {}, np.full((n, 2), -1, dtype=int), run.events, N,
                               time.perf_counter() - wall0)

    def _stream(self, timed: TimedTrajectory, run: _Run) -> None:
        """The streaming thread: one sample per period on an absolute schedule."""
        dt = 1.0 / timed.rate_hz
        grip_prev = run.gripper_measured.copy()
        first = True
        try:
            t0 = self.clock.now()
            for k in range(len(timed.t)):
                if self._stop.is_set():
                    run.interrupt("stop requested")
                    return
                self.clock.sleep_until(t0 + k * dt)
                lag = self.clock.now() - (t0 + k * dt)
                if lag > self.config.max_lag:
                    run.error(k, None, f"streaming fell {lag * 1e3:.1f} ms behind the {timed.rate_hz:g} Hz schedule")
                    return
                for a, (arm, api) in enumerate(zip(ARMS, self._apis)):
                    err = getattr(api, "error_code", 0)
                    if err:
                        run.error(k, arm, f"controller error code {err}")
                        return
                    code = api.set_servo_angle_j(timed.q[k, 6 * a:6 * a + 6].tolist(), is_radian=True)
                    if code != 0:
                        run.error(k, arm, f"set_servo_angle_j returned code {code}")
                        return
                t_sent = self.clock.now() - t0
                for a, (arm, api) in enumerate(zip(ARMS, self._apis)):
                    g = float(timed.gripper[k, a])
                    changed = g != grip_prev[a] if not first else abs(g - grip_prev[a]) > self.config.gripper_tolerance
                    if changed:
                        code = api.set_gripper_position(openness_to_pulses(g), wait=False)
                        run.events.append(Event(t_sent, k, "gripper", arm, None,
                                                f"set_gripper_position({openness_to_pulses(g)}) -> {code}"))
                        if code != 0:
                            run.error(k, arm, f"set_gripper_position returned code {code}")
                            return
                    grip_prev[a] = g
                first = False
                run.sent(k, t_sent, [getattr(api, "angles", None) for api in self._apis])
            run.status = ExecutionStatus.COMPLETED
        except Exception as exc:  # noqa: BLE001 - any failure must stop both arms
            run.error(run.k, None, f"{type(exc).__name__}: {exc}")


class _Run:
    """What the streaming thread did (written by it, read after it ends)."""

    def __init__(self, n: int, gripper_measured: np.ndarray):
        self.status = ExecutionStatus.INTERRUPTED
        self.reason: str | None = None
        self.t: list[float] = []
        self.q_meas: list[np.ndarray] = []
        self.events: list[Event] = []
        self.k = 0
        self.last_t = 0.0
        self.gripper_measured = np.asarray(gripper_measured, float)

    def sent(self, k: int, t: float, angles: list) -> None:
        self.t.append(t)
        q = np.full(12, np.nan)
        for a, ang in enumerate(angles):
            if ang is not None:
                q[6 * a:6 * a + 6] = np.asarray(ang, float)[:6]
        self.q_meas.append(q)
        self.k, self.last_t = k + 1, t

    def error(self, k: int, arm: str | None, why: str) -> None:
        self.status = ExecutionStatus.ABORTED_ERROR
        self.reason = (f"{arm} arm: " if arm else "") + why + f" at sample {k}"
        self.events.append(Event(self.last_t, k, "error", arm, None, why))

    def interrupt(self, why: str) -> None:
        self.status = ExecutionStatus.INTERRUPTED
        self.reason = why
