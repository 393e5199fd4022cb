"""Feasibility checks of a dual-arm joint trajectory.

Joint limits, joint velocity, reachability against a proposal's targets, swept
collisions (self, inter-arm, table, scene and held objects) and RoTri consistency
(rigid grasps, predicted RoTri), aggregated in a ``rotri-report/1`` report::

    checker = FeasibilityChecker(model, CheckConfig(resolution=0.005, margin=0.01))
    report = checker.evaluate(traj, scene, proposal)
    print(report.summary())

Sign convention of every check: positive = safe.
"""

from .checker import FeasibilityChecker, validate_trajectory
from .collision import CollisionCheck
from .config import CHECK_NAMES, CheckConfig
from .limits import JointLimitCheck, JointVelocityCheck
from .reachability import ReachabilityCheck
from .report import REPORT_FORMAT, CheckReport, FeasibilityReport, NearMiss
from .rotri_checks import RotriClosureCheck, RotriPredictionCheck

__all__ = ["CHECK_NAMES", "REPORT_FORMAT", "CheckConfig", "CheckReport", "CollisionCheck",
           "FeasibilityChecker", "FeasibilityReport", "JointLimitCheck", "JointVelocityCheck", "NearMiss",
           "ReachabilityCheck", "RotriClosureCheck", "RotriPredictionCheck", "validate_trajectory"]
