"""``rotri-exec warmup``: compile the numba kernels once, where the install happens.

The executor's inner loops (IK, exact distances, path splines, the compiled TOPP-RA) and
the policy's point sampling are numba functions cached on disk. A fresh install compiles
them on first use, which takes tens of seconds on a small machine. ``make`` runs this
command right after installing, so the first ``rotri-exec demo``, ``plan`` or ``serve``
request loads the cache instead. An :class:`~rotri_exec.pipeline.Executor` also loads (or
builds) its kernels when it is constructed, so compilation is never charged to a plan's
``budget_s`` even without this step.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import time

log = logging.getLogger(__name__)

# The policy's kernels are warmed when the policy package is installed; the executor library
# itself never imports it (the CLI is the application layer, as in rotri_exec.cli).
POLICY_WARMUP = "policy.warmup"


def add_parser(sub):
    return sub.add_parser("warmup", help="compile the numba kernels once (make runs it after installing)",
                          description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                          epilog="example:\n  rotri-exec warmup")


def run(args) -> int:
    # CLI start-up: the executor stack loads when the command runs, not for --help
    from rotri_exec.pipeline import Executor
    from rotri_exec.warmup import warm_all

    t0 = time.perf_counter()
    executor = Executor()  # builds (or loads) the kernels of its own stages
    parts = {"executor": time.perf_counter() - t0, **warm_all(executor)}
    try:
        policy = importlib.import_module(POLICY_WARMUP)
    except ImportError as exc:  # torch missing: the executor alone is installed
        log.info("policy kernels not warmed: %s", exc)
    else:
        parts.update(policy.warm())
    each = ", ".join(f"{k} {v:.1f} s" for k, v in parts.items())
    print(f"rotri-exec warmup: kernels ready in {time.perf_counter() - t0:.1f} s ({each})")
    return 0
