"""Well-formed but pathological ``rotri-proposal/1`` dicts (memory and budget tests, soak tests).

Each generator returns a plain JSON-able dict that passes the input boundary (every
field valid, under the step limit) and yet makes the planner work hard:

==============  ==============================================================
``zigzag``      dense TCP targets of both arms alternating every step between
                two reachable poses ``amplitude`` apart: every step violates the
                velocity limit, the whole trajectory needs projecting (``burst``:
                only a stretch in the middle)
``tiny_dt``     the bundled tray-lift proposal with a nominal dt of ``dt`` (1e-9 s:
                every step is infinitely fast for the projection's velocity rows)
``feasible``    a smooth, slow, collision-free sweep of both TCPs (the good case
                of a memory or time benchmark, T steps)
==============  ==============================================================

The start state is the bundled proposal's (both arms at their home configuration).
"""

from __future__ import annotations

import copy
import json
from importlib import resources

import numpy as np

from rotri_exec.types import ARMS

#: TCP positions of the bundled proposal's first step [m] (left, right), gripper pointing down
HOME_TCP = {"left": [0.35091609426396647, 0.3, 0.29911238781533117],
            "right": [0.35091609426396647, -0.3, 0.29911238781533117]}
DOWN = [1.0, 0.0, 0.0, 0.0]  # xyzw: gripper pointing down
HOME_Q = [0.0, -0.45, -0.96, 0.0, 1.41, 0.0] * 2


def _base(T: int, dt: float) -> dict:
    return {"format": "rotri-proposal/1", "robot": "dual_xarm6",
            "state": {"q": list(HOME_Q), "gripper": {"left": 1.0, "right": 1.0}},
            "dt": float(dt), "dense": {arm: {"pose": [], "gripper": [1.0] * T} for arm in ARMS}}


def zigzag(T: int = 1990, amplitude: float = 0.07, dt: float = 0.05, burst: int | None = None) -> dict:
    """T dense steps alternating between the home TCP pose and the same pose moved by
    ``amplitude`` [m] forward (world +x), both arms, grippers open. ``burst``: only that
    many steps in the middle alternate, the others stay at the home pose (a short stretch
    to project in a long trajectory)."""
    d = _base(T, dt)
    first = 0 if burst is None else max(0, (T - burst) // 2)
    last = T if burst is None else first + burst
    for arm in ARMS:
        p0 = np.array(HOME_TCP[arm] + DOWN)
        p1 = p0.copy()
        p1[0] += amplitude
        d["dense"][arm]["pose"] = [(p1 if first <= t < last and (t - first) % 2 else p0).tolist()
                                   for t in range(T)]
    return d


def feasible(T: int = 500, dt: float = 0.05, reach: float = 0.1) -> dict:
    """T dense steps of a slow sinusoidal sweep of both TCPs (``reach`` [m] forward and
    back, 5 cm up and down): within every limit, collision-free, nothing to project."""
    d = _base(T, dt)
    s = np.sin(np.linspace(0.0, np.pi, T)) if T > 1 else np.zeros(1)
    for arm in ARMS:
        p = np.repeat(np.array(HOME_TCP[arm] + DOWN)[None], T, 0)
        p[:, 0] += reach * s
        p[:, 2] += 0.05 * s
        d["dense"][arm]["pose"] = p.tolist()
    return d


def tiny_dt(dt: float = 1e-3) -> dict:
    """The bundled tray-lift proposal with nominal dt ``dt`` [s] (1 ms, the smallest the input
    boundary accepts)."""
    text = resources.files("rotri_exec.data").joinpath("proposal_tray_lift.json").read_text()
    d = copy.deepcopy(json.loads(text))
    d["dt"] = float(dt)
    return d


CASES = {"zigzag": zigzag, "tiny_dt": tiny_dt, "feasible": feasible}
