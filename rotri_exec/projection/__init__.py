"""QP projection of a joint trajectory onto what the dual xArm6 can execute.

    from rotri_exec.projection import ProjectionConfig, Projector, ProjectionResult, ProjectionStatus
    res = Projector(model, cfg).project(traj, proposal=None, scene=None, q_ik=None)
"""

from rotri_exec.projection.assembler import QPAssembler, QPProblem, QPSolution, QPStatus
from rotri_exec.projection.closure import ClosureEquality, closure_error, closure_jacobian
from rotri_exec.projection.collision_avoidance import CollisionAvoidance
from rotri_exec.projection.config import ProjectionConfig
from rotri_exec.projection.costs import CorrectionSmoothness, EETracking, IKProximity
from rotri_exec.projection.holds import Hold
from rotri_exec.projection.joint_limit import JointLimitBox
from rotri_exec.projection.linear import BoxBounds, LinearEquality, LinearInequality, QuadraticCost
from rotri_exec.projection.projector import Projector
from rotri_exec.projection.proximity import Proximity, RobotProximity, WorldProximity
from rotri_exec.projection.result import ProjectionFailure, ProjectionResult, ProjectionStatus
from rotri_exec.projection.trajectory_state import TrajectoryState
from rotri_exec.projection.velocity_limit import VelocityLimit

__all__ = [
           "BoxBounds",
           "ClosureEquality",
           "CollisionAvoidance",
           "CorrectionSmoothness",
           "EETracking",
           "Hold",
           "IKProximity",
           "JointLimitBox",
           "LinearEquality",
           "LinearInequality",
           "ProjectionConfig",
           "ProjectionFailure",
           "ProjectionResult",
           "ProjectionStatus",
           "Projector",
           "Proximity",
           "QPAssembler",
           "QPProblem",
           "QPSolution",
           "QPStatus",
           "QuadraticCost",
           "RobotProximity",
           "TrajectoryState",
           "VelocityLimit",
           "WorldProximity",
           "closure_error",
           "closure_jacobian",
]
