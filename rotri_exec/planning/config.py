"""Configuration of the OMPL fallback planner (validated on construction, frozen)."""

from __future__ import annotations

from dataclasses import dataclass

from rotri_exec.validation import require


@dataclass(frozen=True)
class PlannerConfig:
    """Resolutions, clearance and budgets of :class:`~rotri_exec.planning.FallbackPlanner`.

    Attributes:
        clearance: states closer than this to a collision are invalid while planning [m]
            (the slack that lets the swept re-check pass between checked states).
        segment_resolution: longest joint-space segment (2-norm) that OMPL's motion
            validator leaves unchecked [rad]; set explicitly as a fraction of the space's
            extent (OMPL's default, 1 % of the extent, is ~0.3 rad here: far too coarse).
            With the ``clearance`` 0.04 rad gave paths that all passed the swept
            re-check on the go-around case, 2-3x faster than 0.01 rad; the re-check, not
            this number, is what guarantees the result.
        swept_resolution: point motion between configurations of the re-check [m] (as
            ``CheckConfig.swept_resolution``).
        padding: the planning box is the hull of start and goal widened by this, within
            the joint limits [rad].
        range: RRTConnect's extension length [rad] (0: OMPL's default, 20 % of the extent).
        simplify: shortcut the path (greedy vertex reduction with segment checks at
            ``segment_resolution``, midpoints first; OMPL's PathSimplifier took ~6x the
            solve time here).
        output_step: the returned path is interpolated so that no joint moves more than
            this between consecutive states [rad].
        attempts: planning attempts within the budget when a re-check fails.
        hold_ik_jump: largest right-arm joint change between consecutive states of a
            bimanual-hold path derived through the closure [rad] (a larger jump is an IK
            branch switch).
        seed: OMPL's random seed (deterministic plans).
    """

    clearance: float = 0.01
    segment_resolution: float = 0.04
    swept_resolution: float = 0.005
    padding: float = 1.2
    range: float = 1.0
    simplify: bool = True
    output_step: float = 0.05
    attempts: int = 3
    hold_ik_jump: float = 0.2
    seed: int = 1

    def __post_init__(self):
        require(self, positive=("segment_resolution", "swept_resolution", "padding", "output_step", "hold_ik_jump"),
                non_negative=("clearance", "range"), at_least_one=("attempts",))
