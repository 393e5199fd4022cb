"""`CheckConfig`: every tolerance of the feasibility checker, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotri_exec.exceptions import ConfigError
from rotri_exec.validation import require

CHECK_NAMES = ("joint_limits", "joint_velocity", "reachability", "collision",
               "rotri_closure", "rotri_prediction", "release_support")


@dataclass(frozen=True)
class CheckConfig:
    """Tolerances of :class:`~rotri_exec.checks.FeasibilityChecker`.

    Attributes:
        swept_resolution: swept checking: the most any point of the robot (or a held object)
            may move between two checked configurations [m] (the same concept, and name, as
            ``ProjectionConfig.swept_resolution`` and ``PlannerConfig.swept_resolution``).
        near_miss_distance: a collision check that passes with a distance below this is a near
            miss [m] (reported, not refused; the distance a stage keeps is its ``clearance``).
        velocity: joint velocity limits [rad/s], one value for all joints or 12 values
            (left first). Default: the xArm6 hardware limit, 180 deg/s.
        limit_tol: joint limit slack accepted as inside [rad].
        reach_pos_tol, reach_rot_tol: reachability: largest TCP position [m] and rotation
            [rad] error of a waypoint against its proposed target.
        closure_pos_tol, closure_rot_tol: RoTri closure: largest drift of a rigid grasp
            (left TCP -> right TCP while both hold, TCP -> object while one holds) [m], [rad].
        prediction_pos_tol, prediction_rot_tol: largest disagreement of a predicted RoTri
            with the executed one [m], [rad].
        contact_tol: a held object may touch what it rests on (table, free objects) down to
            this signed distance without a collision (resting contact at grasp and release) [m].
            It is also how close an object must rest on a grasped object's top face to be
            carried by it (:mod:`.carry`).
        carry_tilt_limit: an object carried on a held object falls off (stops following it)
            when the supporting face tilts beyond this from the vertical [rad]. Default 10 deg,
            the task world's tilt limit.
        grasp_threshold: gripper openness below which a gripper is closed (grasping).
        grasp_slack: an object counts as between the fingers when its signed distance to
            the finger-pad region is at most this [m].
        grasp_approach_depth: allowed touch before a grasp: in the steps just before a
            gripper closes on an object, its hand (link6, gripper body, fingers) may press
            into that object down to this signed distance without a collision [m] (a squeeze
            or pinch presses the open fingers onto the surface before they close; MoveIt's
            allowed touch during a grasp approach, bounded here). 0 turns it off.
        grasp_approach_distance: those steps: the TCP within this distance of where it
            closes on the object [m].
        start_contact_depth: a pair already in collision at the first configuration of a
            trajectory (the measured start: a lid the jar pushed 2 mm into, a finger left in
            a drawer that slipped) no deeper than this is allowed to stay in contact, no deeper
            than at the start plus ``contact_tol``, so that the executor can move out of a shallow
            contact it finds itself in instead of refusing every plan from there [m]. Deeper
            start collisions are collisions. 0 turns it off.
        release_drop: a gripper may let go of an object that the other gripper does not hold
            only where the object rests within this gap of a support, the table or another
            object (:mod:`.release`) [m]. ``math.inf`` turns the check off.
        advisory: checks that are reported (and flagged) but do not make a report
            infeasible. Default: the predicted-RoTri comparison, a diagnostic of the policy.
        max_substeps: most sub-steps per segment before the input is rejected as a jump.
        fast: use the compiled distance kernel when numba is installed (same answers as
            the Coal path, which the tests check).
    """

    swept_resolution: float = 0.005
    near_miss_distance: float = 0.01
    velocity: float | tuple = math.pi
    limit_tol: float = 1e-9
    reach_pos_tol: float = 1e-3
    reach_rot_tol: float = math.radians(0.5)
    closure_pos_tol: float = 0.002
    closure_rot_tol: float = math.radians(1.0)
    prediction_pos_tol: float = 0.01
    prediction_rot_tol: float = math.radians(5.0)
    contact_tol: float = 0.001
    carry_tilt_limit: float = math.radians(10.0)
    grasp_threshold: float = 0.5
    grasp_slack: float = 0.005
    grasp_approach_depth: float = 0.01
    grasp_approach_distance: float = 0.02
    start_contact_depth: float = 0.005
    release_drop: float = 0.03
    advisory: tuple = ("rotri_prediction",)
    max_substeps: int = 10_000
    fast: bool = True

    def __post_init__(self):
        require(self, positive=("swept_resolution", "reach_pos_tol", "reach_rot_tol", "closure_pos_tol",
                                "closure_rot_tol", "prediction_pos_tol", "prediction_rot_tol", "carry_tilt_limit"),
                non_negative=("near_miss_distance", "limit_tol", "grasp_slack", "contact_tol",
                              "grasp_approach_depth", "grasp_approach_distance", "start_contact_depth"),
                unit=("grasp_threshold",), at_least_one=("max_substeps",))
        if not (isinstance(self.release_drop, (int, float)) and self.release_drop >= 0):
            raise ConfigError(f"`release_drop` must be >= 0 (inf: off). Got {self.release_drop}")
        v = np.asarray(self.velocity, float)
        if v.shape not in ((), (12,)) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ConfigError(f"`velocity` must be > 0, one value or 12 (left first). Got {self.velocity}")
        bad = set(self.advisory) - set(CHECK_NAMES)
        if bad:
            raise ConfigError(f"`advisory` has unknown check names {sorted(bad)}; valid: {list(CHECK_NAMES)}")
        if isinstance(self.velocity, list):
            object.__setattr__(self, "velocity", tuple(self.velocity))
        if isinstance(self.advisory, list):
            object.__setattr__(self, "advisory", tuple(self.advisory))

    @property
    def velocity_limits(self) -> np.ndarray:
        """[12] joint velocity limits [rad/s]."""
        return np.broadcast_to(np.asarray(self.velocity, float), (12,)).copy()
