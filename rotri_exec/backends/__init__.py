"""Execution backends behind one small interface (see :mod:`rotri_exec.backends.base`).

``KinematicSim`` is the embedded default; ``XArmPair`` drives two real xArm6 through
xarm-python-sdk (optional); the meshcat playback registers as ``"meshcat"``.
"""

from rotri_exec.backends.base import (
                                      Backend,
                                      BackendError,
                                      Event,
                                      ExecutionReport,
                                      ExecutionStatus,
                                      backend_class,
                                      backend_names,
                                      create_backend,
                                      register_backend,
)
from rotri_exec.backends.sim import KinematicSim, SimConfig
from rotri_exec.backends.xarm import XArmConfig, XArmPair

__all__ = [
                                      "Backend",
                                      "BackendError",
                                      "Event",
                                      "ExecutionReport",
                                      "ExecutionStatus",
                                      "KinematicSim",
                                      "SimConfig",
                                      "XArmConfig",
                                      "XArmPair",
                                      "backend_class",
                                      "backend_names",
                                      "create_backend",
                                      "register_backend",
]
