"""Configuration of the QP projection (validated on construction, frozen)."""

from __future__ import annotations

from dataclasses import dataclass

from robots import xarm6_description as xd
from rotri_exec.exceptions import ConfigError
from rotri_exec.validation import require


@dataclass(frozen=True)
class ProjectionConfig:
    """Weights, limits and budgets of the sequential-QP projection.

    Attributes:
        w_position: weight of the TCP position error [1/m^2].
        w_rotation: weight of the TCP rotation error [1/rad^2].
        w_smooth: weight of the second differences of the correction q - q_ik [1/rad^2].
        w_ik: weight of the distance to the IK solution [1/rad^2] (also the regulariser
            that keeps the QP strictly convex).
        clearance: signed distance every collision pair of the robot (and the table) must
            keep after projection [m].
        object_clearance: the same for pairs with scene objects [m]: small, because a grasp
            approaches its object closely (the checker fails penetration, not contact; a
            touch the checker allows counts from its allowed depth), but positive so that the
            linearised rows converge on the free side instead of at 0 +- 1e-6 (which the
            projection's own verification, distance > 0, would keep refusing).
        trigger: pairs closer than this get a collision row [m] (>= clearance).
        damper_gain: velocity-damper gain in (0, 1]: a pair farther than ``clearance`` may
            close at most this fraction of its gap per SQP step (mink/pink's damper).
        max_push: deepest penetration removed in one SQP step [m] (deeper ones take
            several steps, so that the trust region keeps the rows satisfiable).
        velocity: joint speed limit of the per-step rows [rad/s] (default the hardware
            limit, as ``CheckConfig.velocity``). No velocity rows when neither the
            trajectory nor the proposal has a ``dt``.
        limit_clearance: joint limits are tightened by this [rad] (the distance kept from each
            joint limit).
        max_step: trust region: largest joint change per SQP iteration [rad] (inf-norm).
        max_iterations: SQP iteration budget.
        closure_tol: accepted closure drift after projection [m] (rotation: rad/0.1 m).
        anchor_start: the proposal's measured state is the fixed predecessor of step 0
            for the velocity rows (only when the input already meets the limit there).
        swept_resolution: largest point motion between collision samples on flagged
            segments [m] (as ``CheckConfig.swept_resolution``).
        qp_eps_abs: proxsuite absolute accuracy.
        window: only steps within this many steps of a step that needs fixing (a pair
            inside the clearance, a hold, a limit) are variables; the others stay as they
            are (None: every step is a variable). Rows of fixed steps are satisfied and
            stay so; the correction-smoothness term decays within a few steps, so the
            answer is nearly the same and the QP much smaller (bench_projection.py
            measures both).
        max_variables: most QP variables of one projection (200 steps x 12 joints): a
            longer stretch needing projection is reported ``TOO_LARGE`` (before anything is
            linearised) instead of spending the budget and memory on one QP.
    """

    w_position: float = 1.0
    w_rotation: float = 0.1
    w_smooth: float = 1e-2
    w_ik: float = 1e-4
    clearance: float = 0.01
    object_clearance: float = 5e-4
    trigger: float = 0.04
    damper_gain: float = 0.5
    max_push: float = 0.05
    velocity: float = xd.HW_MAX_VELOCITY
    limit_clearance: float = 1e-3
    max_step: float = 0.15
    max_iterations: int = 10
    closure_tol: float = 5e-4
    anchor_start: bool = True
    swept_resolution: float = 0.005
    qp_eps_abs: float = 1e-7
    window: int | None = 6
    max_variables: int = 2400

    def __post_init__(self):
        require(self, positive=("w_position", "w_rotation", "w_smooth", "velocity", "max_push", "max_step",
                                "closure_tol", "swept_resolution", "qp_eps_abs", "trigger", "w_ik"),
                non_negative=("clearance", "limit_clearance", "object_clearance"),
                at_least_one=("max_iterations",))
        if self.trigger < self.clearance:
            raise ConfigError(f"`trigger` must be >= `clearance` ({self.clearance}). Got {self.trigger}")
        if not 0 < self.damper_gain <= 1:
            raise ConfigError(f"`damper_gain` must be in (0, 1]. Got {self.damper_gain}")
        if self.window is not None and not (isinstance(self.window, int) and self.window >= 0):
            raise ConfigError(f"`window` must be None or an int >= 0. Got {self.window}")
