"""Compiled kernels are built before planning, never inside a plan's budget.

The executor's inner loops (the IK's damped Newton, the exact distance kernel, the path
spline and the compiled TOPP-RA) are numba functions with ``cache=True``: the first call
in a process either loads the machine code from numba's on-disk cache (tens of
milliseconds) or, on a fresh install, compiles it (tens of seconds on a small machine).

:func:`warm_executor` runs every kernel an :class:`~rotri_exec.pipeline.Executor` calls
once, on a two-step problem with the argument types a plan passes, so the compilation (or
the cache load) happens while the executor is built and a plan's ``budget_s`` measures
planning alone. :func:`warm_all` is what ``rotri-exec warmup`` (run by ``make`` right after
the install) does with the executor it builds: it also compiles the kernels a configuration
may leave off (the compiled TOPP-RA when the executor times with toppra), so that the cache
holds every kernel of the installed tree.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from rotri_exec.ik import tcp_poses
from rotri_exec.timing import TimeParameterizer
from rotri_exec.types import JointTrajectory

log = logging.getLogger(__name__)


def _two_step_path(executor) -> JointTrajectory:
    """The home configuration and a point 0.2 rad further on every joint (free, in limits)."""
    q0 = np.asarray(executor.model.home, float)
    q1 = np.clip(q0 + 0.2, executor.model.lower, executor.model.upper)
    return JointTrajectory(np.stack([q0, q1]), np.ones((2, 2)), 0.1)


def warm_executor(executor) -> dict[str, float]:
    """Call each compiled kernel of ``executor``'s stages once; seconds per stage.

    Uses the executor's own IK, checker and timer, so the argument types (and with them
    the compiled specialisations) are exactly those of a plan.
    """
    seconds: dict[str, float] = {}
    path = _two_step_path(executor)

    t0 = time.perf_counter()
    targets = tcp_poses(executor.model, path.q)
    executor.ik.solve(targets, path.q[0])
    seconds["ik"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    executor.checker.evaluate(path, None, None)
    seconds["checks"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    for timer in (executor.timer, executor.retimer):
        if timer is not None:
            timer.parameterize(path)
    seconds["timing"] = time.perf_counter() - t0
    log.debug("kernels ready: %s", ", ".join(f"{k} {v:.2f} s" for k, v in seconds.items()))
    return seconds


def warm_all(executor) -> dict[str, float]:
    """Every compiled kernel of ``executor`` (an :class:`~rotri_exec.pipeline.Executor`, which
    warmed its own stages when it was built), including those of non-default options.

    Returns seconds per part (the first run of a fresh install compiles; later runs load
    the cache).
    """
    seconds: dict[str, float] = {}
    if executor.config.timing.solver != "compiled":  # the executor's own timer did not build it
        t0 = time.perf_counter()
        compiled = dataclasses.replace(executor.config.timing, solver="compiled")
        TimeParameterizer(executor.model, compiled).parameterize(_two_step_path(executor))
        seconds["compiled_toppra"] = time.perf_counter() - t0
    return seconds
