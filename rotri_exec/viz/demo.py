"""A known plan for tests and the README screenshot, built from the model alone.

Both TCPs start at the home pose and move towards each other above the tray until the
two grippers meet; the ``rotri-plan/1`` dict carries ``report_after`` with that one
colliding pair, found by Pinocchio/Coal distances on the executed trajectory (the pair
with the smallest signed distance at the worst step), and one near miss. It is a plan with a
known collision without running the pipeline: the plan is real kinematics (TrajectoryIK),
the report is assembled here in the ``rotri-report/1`` layout.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.ik import TrajectoryIK
from rotri_exec.model import DualArmModel
from rotri_exec.state import RobotState
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn
from rotri_exec.viz.highlights import pair_distance

RATE_HZ = 50.0


def demo_targets(model: DualArmModel, T: int = 60, gap: float = 0.08) -> np.ndarray:
    """[T, 2, 7] TCP targets: both TCPs from home, 0.1 m forward and down, to ``gap`` [m] apart."""
    home = RobotState(model).tcp_poses()
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, T))  # smooth start and stop
    targets = np.repeat(home[None], T, 0)
    for a, sign in ((0, 1.0), (1, -1.0)):
        y0 = home[a, 1]
        targets[:, a, 0] = home[a, 0] + 0.1 * s
        targets[:, a, 1] = y0 + (sign * 0.5 * gap - y0) * s
        targets[:, a, 2] = home[a, 2] - 0.1 * s
    return targets


def demo_proposal(model: DualArmModel, T: int = 60, gap: float = 0.08) -> Proposal:
    """The demo's proposal: :func:`demo_targets`, keyposes at the start, middle and end."""
    X = demo_targets(model, T, gap)
    idx = np.array([0, T // 2, T - 1])
    kp = Keyposes(*(ArmTrajectory.create(X[idx, a], np.ones(len(idx)), f"keyposes.{arm}")
                    for a, arm in enumerate(("left", "right"))), idx)
    return Proposal(state=RobotStateIn.create(model.home), left=ArmTrajectory.create(X[:, 0], np.ones(T)),
                    right=ArmTrajectory.create(X[:, 1], np.ones(T)), dt=1.0 / RATE_HZ, keyposes=kp,
                    object="tray")


def demo_trajectory(model: DualArmModel, T: int = 60, gap: float = 0.08) -> np.ndarray:
    """[T, 12] joint trajectory: the IK of :func:`demo_targets` from home."""
    res = TrajectoryIK(model).solve(demo_targets(model, T, gap), model.home)
    if not res.ok:
        raise RuntimeError(f"demo trajectory IK failed: {res.summary()}")
    return res.q


def _pair_entry(model, state, k: int, step: int, name: str, passed: bool, margin: float) -> dict:
    cp = model.geom_model.collisionPairs[int(k)]
    g = model.geom_model.geometryObjects
    d, w = pair_distance(g[cp.first].geometry, state.geom_data.oMg[cp.first].homogeneous,
                         g[cp.second].geometry, state.geom_data.oMg[cp.second].homogeneous)
    return {"name": name, "passed": passed, "worst": d, "unit": "m", "margin": margin,
            "where": {"step": step, "pair": list(model.pair_names(k)), "witness": w.tolist()}}


def demo_plan(model: DualArmModel, T: int = 60, gap: float = 0.08, margin: float = 0.01) -> dict:
    """A ``rotri-plan/1`` dict of :func:`demo_trajectory` with a report of its worst pairs.

    Returns the plan; ``plan["report_after"]["checks"]`` holds one failed ``inter_arm``
    check when the grippers collide (the first step with a negative distance), and
    ``near_misses`` the closest other pair that stays within ``margin`` (if any).
    """
    q = demo_trajectory(model, T, gap)
    state = RobotState(model)
    D = np.array([state.update(qi).compute_distances() for qi in q])  # [T, P]
    worst_step = int(np.argmin(D.min(axis=1)))
    colliding = np.flatnonzero(D.min(axis=1) < 0)
    checks = []
    near = []
    if len(colliding):
        step = int(colliding[0])
        k = int(np.argmin(D[step]))
        state.update(q[step])
        checks.append(_pair_entry(model, state, k, step, "collision.inter_arm", False, margin))
        hit_pair = k
    else:
        hit_pair = None
        step = worst_step
    # the closest pair sharing no object with the colliding one, within the margin at that step
    used = set(model.pair_names(hit_pair)) if hit_pair is not None else set()
    order = [int(k) for k in np.argsort(D[step])
             if D[step, int(k)] >= 0 and not used & set(model.pair_names(int(k)))]
    state.update(q[step])
    if order and D[step, order[0]] < margin:
        near.append(_pair_entry(model, state, order[0], step, "collision.near_miss", True, margin))
    t = np.arange(T) / RATE_HZ
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    report = {"format": "rotri-report/1", "feasible": not checks, "checks": checks, "near_misses": near}
    return {"format": "rotri-plan/1", "status": "infeasible" if checks else "unchanged",
            "reason": "the grippers collide" if checks else None, "rate_hz": RATE_HZ,
            "t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(),
            "gripper": np.ones((T, 2)).tolist(), "report_before": report, "report_after": report,
            "timings_ms": {}, "object": "tray"}
