"""Feasibility checks of a dual-arm joint trajectory.

Joint limits, joint velocity, reachability against a proposal's targets, swept collisions
(self, inter-arm, table, scene and held objects), RoTri consistency (rigid grasps, predicted
RoTri) and release support, aggregated in a ``rotri-report/1`` report::

    checker = FeasibilityChecker(model, CheckConfig(swept_resolution=0.005, near_miss_distance=0.01))
    report = checker.evaluate(traj, scene, proposal)
    print(report.summary())

One class per check (:data:`CHECKS`, by the names of :data:`CHECK_NAMES`), each with one
signature, ``evaluate(ctx: CheckContext) -> CheckReport``. Sign convention of every check:
positive = safe.
"""

from .checker import FeasibilityChecker, validate_trajectory
from .collision import CollisionCheck
from .config import CHECK_NAMES, CheckConfig
from .context import CheckContext
from .limits import JointLimitCheck, JointVelocityCheck
from .reachability import ReachabilityCheck
from .registry import CHECKS, Check, build_checks
from .release import ReleaseSupportCheck
from .report import REPORT_FORMAT, CheckReport, FeasibilityReport, NearMiss
from .rotri_checks import RotriClosureCheck, RotriPredictionCheck

__all__ = ["CHECKS", "CHECK_NAMES", "REPORT_FORMAT", "Check", "CheckConfig", "CheckContext", "CheckReport",
           "CollisionCheck", "FeasibilityChecker", "FeasibilityReport", "JointLimitCheck", "JointVelocityCheck",
           "NearMiss", "ReachabilityCheck", "ReleaseSupportCheck", "RotriClosureCheck", "RotriPredictionCheck",
           "build_checks", "validate_trajectory"]
