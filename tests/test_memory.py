"""Memory is bounded by design: a plan of the longest accepted proposal peaks under 1.5 GB.

Measured in a fresh process (``resource.getrusage(...).ru_maxrss``): a property of the
memory, not of the speed, so it holds on a loaded machine too.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIMIT_MB = 1536.0

CHILD = r"""
import json, resource, sys
from rotri_exec import hostile
from rotri_exec.formats import proposal_from_dict
from rotri_exec.pipeline import Executor

ex = Executor()
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
plan = ex.plan(proposal_from_dict(getattr(hostile, sys.argv[1])(**json.loads(sys.argv[2]))))
print(json.dumps({"base": base, "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "status": plan.status.value, "reason": plan.reason}))
"""


def peak(generator: str, **kw) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, generator, json.dumps(kw)], check=False, cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("kw", [{"T": 1990}, {"T": 1990, "burst": 20}], ids=["zigzag", "burst"])
def test_a_long_zigzag_plan_peaks_under_1_5_gb(kw):
    """The whole zigzag (refused: too many steps to project at once) and a 20-step zigzag in a
    1990-step path (projected: a QP over those steps only, not over all 23880 joint values)."""
    r = peak("zigzag", **kw)
    assert r["peak"] < LIMIT_MB, r
    if "burst" in kw:
        assert r["status"] == "projected", r


@pytest.mark.slow
def test_a_long_slow_zigzag_checked_and_timed_whole_peaks_under_1_5_gb():
    """At dt 0.15 s the zigzag is within the limits: checked whole (swept) and timed whole
    (1990 corners) until the budget stops it."""
    r = peak("zigzag", T=1990, dt=0.15)
    assert r["peak"] < LIMIT_MB, r
    assert r["status"] in ("unchanged", "infeasible"), r
