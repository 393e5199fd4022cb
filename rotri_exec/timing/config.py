"""Configuration of the time-parameterization stage, validated on construction."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots import xarm6_description as xd
from rotri_exec.exceptions import ConfigError
from rotri_exec.types import NQ
from rotri_exec.validation import require

SOLVERS = ("compiled", "toppra")
MAX_RATE_HZ = 250.0  # the xArm controller drops servo commands that come faster


def _per_joint(name: str, value, cap: float) -> np.ndarray:
    """A scalar or [12] limit -> [12] array in (0, cap]."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (NQ,)).copy() if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if arr.shape != (NQ,):
        raise ConfigError(f"`{name}` must be a scalar or have 12 values (left joint1..6, right "
                          f"joint1..6). Got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ConfigError(f"`{name}` must be > 0. Got {arr.tolist()}")
    if np.any(arr > cap):
        raise ConfigError(f"`{name}` must be <= {cap:g} (the xArm6's limit). Got {arr.max():g}")
    return arr


@dataclass(frozen=True)
class TimingConfig:
    """Limits and numerics of :class:`~rotri_exec.timing.TimeParameterizer`.

    Attributes:
        velocity: joint velocity limit [rad/s], scalar or [12]; at most the hardware's
            3.14 rad/s. Default: the vendor's planning value 2.14.
        acceleration: joint acceleration limit [rad/s^2], scalar or [12]; at most the
            SDK's 20 rad/s^2. Default 10.
        rate_hz: controller rate of the sampled trajectory [Hz], in (0, 250].
        tcp_speed: optional limit on the linear speed of each TCP [m/s] (<= 1.0).
        solver: ``"compiled"`` (default: :mod:`rotri_exec.timing.reach`, TOPP-RA on the same
            discretized problem that toppra is handed, compiled with numba, several times
            faster) or ``"toppra"`` (toppra's TOPPRA with the seidel solver wrapper). Whichever
            solves, every sample of the result is verified against the limits.
            tests/test_timing_parity.py times the hard-case suite with both: the same statuses,
            durations within 0.1 %, every limit met at every sample (benchmarks/bench_timing.py
            measures both).
        gridpoints_per_interval: TOPPRA gridpoints per waypoint interval of the path
            spline (the gridpoints include every waypoint).
        min_gridpoints: fewest TOPPRA stages of a segment.
        corrections: re-solves with locally tightened limits after measuring TOPPRA's
            overshoot between gridpoints; what is left is removed by a uniform slow-down.
        slowdown_threshold: an overshoot that a uniform slow-down of at most this
            fraction of the duration removes is removed that way, without a re-solve.
        limit_headroom: the corrections aim at ``(1 - limit_headroom)`` of each limit (a
            fraction of each limit left unused).
        limit_tolerance: the sampled trajectory passes when every sample is within
            ``(1 + limit_tolerance)`` of the velocity, acceleration and TCP limits.
        merge_tolerance: consecutive waypoints closer than this (inf-norm) [rad] are merged.
        corner_angle: the robot stops at a waypoint where the path turns by more than
            this angle [rad] (sharp corners that a spline would round off).
        path_tolerance: largest joint deviation [rad] (inf-norm) of the timed path from
            the piecewise-linear input path that the checker swept; beyond it the segment
            is densified, then refused. 0.01 rad of one joint moves a point at the
            xArm6's 0.7 m reach by 7 mm (inside the checker's 10 mm near-miss distance);
            several joints deviating together can add up, so the sampled trajectory is
            re-checked by the checker (the pipeline's final check).
        gripper_tolerance: a change of gripper openness larger than this is an event.
        gripper_dwell: time at rest for a gripper to open or close fully [s]; a partial
            change waits in proportion, at least ``gripper_settle``.
        gripper_settle: shortest wait at rest around a gripper event [s].
        start_velocity_tolerance: largest component [rad/s] of a start velocity that is
            not along the path's start tangent.
    """

    velocity: float | np.ndarray = xd.PLAN_VELOCITY
    acceleration: float | np.ndarray = xd.PLAN_ACCELERATION
    rate_hz: float = 100.0
    tcp_speed: float | None = None
    solver: str = "compiled"
    gridpoints_per_interval: int = 6
    min_gridpoints: int = 20
    corrections: int = 1
    slowdown_threshold: float = 0.005
    limit_headroom: float = 0.0
    limit_tolerance: float = 0.005
    merge_tolerance: float = 1e-5
    corner_angle: float = float(np.deg2rad(60.0))
    path_tolerance: float = 0.01
    gripper_tolerance: float = 1e-3
    gripper_dwell: float = 0.8
    gripper_settle: float = 0.2
    start_velocity_tolerance: float = 1e-3
    vel: np.ndarray = field(init=False, repr=False, compare=False)  # [12] rad/s
    acc: np.ndarray = field(init=False, repr=False, compare=False)  # [12] rad/s^2

    def __post_init__(self):
        object.__setattr__(self, "vel", _per_joint("velocity", self.velocity, xd.HW_MAX_VELOCITY))
        object.__setattr__(self, "acc", _per_joint("acceleration", self.acceleration,
                                                   xd.SDK_MAX_ACCELERATION))
        if not (np.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= MAX_RATE_HZ):
            raise ConfigError(f"`rate_hz` must be in (0, {MAX_RATE_HZ:g}]. Got {self.rate_hz}")
        if self.tcp_speed is not None and not (0.0 < self.tcp_speed <= 1.0):
            raise ConfigError(f"`tcp_speed` must be in (0, 1.0] m/s or None. Got {self.tcp_speed}")
        if self.solver not in SOLVERS:
            raise ConfigError(f"`solver` must be one of {', '.join(SOLVERS)}. Got {self.solver!r}")
        if int(self.gridpoints_per_interval) != self.gridpoints_per_interval or self.gridpoints_per_interval < 1:
            raise ConfigError(f"`gridpoints_per_interval` must be an integer >= 1. Got {self.gridpoints_per_interval}")
        if int(self.min_gridpoints) != self.min_gridpoints or self.min_gridpoints < 2:
            raise ConfigError(f"`min_gridpoints` must be an integer >= 2. Got {self.min_gridpoints}")
        if int(self.corrections) != self.corrections or self.corrections < 0:
            raise ConfigError(f"`corrections` must be an integer >= 0. Got {self.corrections}")
        if not 0.0 <= self.slowdown_threshold < 0.5:
            raise ConfigError(f"`slowdown_threshold` must be in [0, 0.5). Got {self.slowdown_threshold}")
        if not 0.0 <= self.limit_headroom < 0.1:
            raise ConfigError(f"`limit_headroom` must be in [0, 0.1). Got {self.limit_headroom}")
        require(self, positive=("limit_tolerance", "merge_tolerance", "path_tolerance", "gripper_tolerance",
                                "start_velocity_tolerance", "gripper_settle"))
        if not (np.isfinite(self.gripper_dwell) and self.gripper_dwell >= self.gripper_settle):
            raise ConfigError(f"`gripper_dwell` must be >= `gripper_settle` ({self.gripper_settle}). "
                              f"Got {self.gripper_dwell}")
        if not 0.0 < self.corner_angle <= np.pi:
            raise ConfigError(f"`corner_angle` must be in (0, pi] rad. Got {self.corner_angle}")

    @property
    def dt(self) -> float:
        """Controller period [s]."""
        return 1.0 / self.rate_hz
