"""The checks by name: one class per name of :data:`~rotri_exec.checks.config.CHECK_NAMES`.

Every class is built from the checks' config alone and has one signature,
``evaluate(ctx: CheckContext) -> CheckReport``; the checker runs them in ``CHECK_NAMES`` order
and looks their reports up by name.
"""

from __future__ import annotations

from typing import Protocol

from .collision import CollisionCheck
from .config import CHECK_NAMES, CheckConfig
from .context import CheckContext
from .limits import JointLimitCheck, JointVelocityCheck
from .reachability import ReachabilityCheck
from .release import ReleaseSupportCheck
from .report import CheckReport
from .rotri_checks import RotriClosureCheck, RotriPredictionCheck


class Check(Protocol):
    """One check: a stable ``name`` (of ``CHECK_NAMES``) and ``evaluate(ctx) -> CheckReport``."""

    name: str

    def __init__(self, config: CheckConfig) -> None: ...

    def evaluate(self, ctx: CheckContext) -> CheckReport: ...


CHECKS: dict[str, type[Check]] = {c.name: c for c in (
    JointLimitCheck, JointVelocityCheck, ReachabilityCheck, CollisionCheck, RotriClosureCheck,
    RotriPredictionCheck, ReleaseSupportCheck)}


def build_checks(config: CheckConfig) -> dict[str, Check]:
    """One instance of every check, by name, in ``CHECK_NAMES`` order."""
    return {name: CHECKS[name](config) for name in CHECK_NAMES}
