"""Quantities the audit computes itself: joint acceleration, closure drift, distance series.

- Joint acceleration at the episode's rate, central second differences
  ``qdd[t] = (q[t+1] - 2 q[t] + q[t-1]) / dt^2`` for t = 1..T-2, against the xArm6
  limits (10 rad/s^2 planned, 20 rad/s^2 the SDK's clamp; ../shared/xarm6.md).
- Closure drift from the episode's own ``held`` labels: in each run of steps where both
  grippers hold the same object, the drift of the relative pose left TCP -> right TCP
  from its value at the run's first step (mm and degrees), with batched FK. The dataset
  metric prefers the checker's drift (grasps it detects, single holds against the
  recorded object poses) and falls back to this one.
- The per-step minimum inter-arm distance (Pinocchio + Coal, waypoints only, inter-arm
  pairs only) for the time plots of the worst episodes.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rotri_exec.audit.findings import Finding, Severity
from rotri_exec.ik import tcp_poses
from rotri_exec.rotri import relative_pose
from rotri_exec.spatial import rotation_angle

ACCEL_PLANNED = 10.0  # [rad/s^2] vendor motion-planning default
ACCEL_SDK = 20.0  # [rad/s^2] the SDK's clamp
JOINT_NAMES = tuple(f"{arm}_joint{i}" for arm in ("left", "right") for i in range(1, 7))


def joint_acceleration(q: np.ndarray, dt: float) -> np.ndarray:
    """[T-2, 12] central-difference joint accelerations [rad/s^2] at steps 1..T-2."""
    q = np.asarray(q, float)
    return (q[2:] - 2.0 * q[1:-1] + q[:-2]) / (dt * dt)


def acceleration_finding(q: np.ndarray, dt: float, planned: float = ACCEL_PLANNED,
                         limit: float = ACCEL_SDK) -> tuple[Finding, float | None]:
    """The ``joint_acceleration`` finding: worst margin ``limit - max |qdd|`` [rad/s^2].

    Passed when max |qdd| <= limit; a warning (still passed) above ``planned``.
    Returns the finding and max |qdd| (None for fewer than 3 steps).
    """
    if len(q) < 3:
        return Finding("joint_acceleration", True, Severity.PASS, None, "rad/s^2", source="audit",
                       message="fewer than 3 steps: no acceleration to check"), None
    a = np.abs(joint_acceleration(q, dt))
    i, j = np.unravel_index(int(np.argmax(a)), a.shape)
    amax = float(a[i, j])
    passed = amax <= limit
    sev = Severity.ERROR if not passed else (Severity.WARNING if amax > planned else Severity.PASS)
    arm = "left" if j < 6 else "right"
    msg = (f"max |joint acceleration| {amax:.3g} rad/s^2 at step {i + 1} ({JOINT_NAMES[j]}); "
           f"limits {planned:g} planned, {limit:g} SDK")
    return Finding("joint_acceleration", passed, sev, worst=limit - amax, unit="rad/s^2", step=int(i + 1),
                   where={"arm": arm, "joint": JOINT_NAMES[j]}, limit=limit,
                   details={"max_abs": amax, "planned": planned, "sdk": limit}, message=msg, source="audit"), amax


def closure_drift(model, q: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step drift of left TCP -> right TCP during bimanual holds of the same object.

    Args:
        q: [T, 12] joint path; held: [T, 2] object indices (-1 none).
    Returns:
        (drift_mm [T], drift_deg [T]); NaN where both do not hold the same object.
    """
    T = len(q)
    mm = np.full(T, np.nan)
    deg = np.full(T, np.nan)
    both = (held[:, 0] >= 0) & (held[:, 0] == held[:, 1])
    if not np.any(both):
        return mm, deg
    tcp = tcp_poses(model, q)
    rel = relative_pose(tcp[:, 0], tcp[:, 1])  # [T, 7]
    t = 0
    while t < T:
        if not both[t]:
            t += 1
            continue
        s = t
        while t < T and both[t] and held[t, 0] == held[s, 0]:
            t += 1
        seg = slice(s, t)
        mm[seg] = 1e3 * np.linalg.norm(rel[seg, :3] - rel[s, :3], axis=-1)
        deg[seg] = np.degrees(rotation_angle(rel[seg, 3:], np.broadcast_to(rel[s, 3:], rel[seg, 3:].shape)))
    return mm, deg


def _check(report, name: str):
    for c in report.checks:
        if c.name == name:
            return c
    return None


def _group_worst(report, group: str) -> float | None:
    c = _check(report, "collision")
    if c is None:
        return None
    g = (c.details or {}).get("groups", {}).get(group)
    if not g or g.get("worst") is None:
        return None
    return float(g["worst"])


def episode_metrics(model, q: np.ndarray, ep, report) -> dict:
    """Scalars for the dataset histograms and the per-episode table."""
    out: dict = {}
    out["min_inter_arm_distance"] = _group_worst(report, "inter_arm")
    c = _check(report, "collision")
    out["min_distance"] = None if c is None else c.worst
    if len(q) >= 2:
        v = np.abs(np.diff(q, axis=0)) / ep.dt
        out["max_joint_velocity"] = float(v.max())
    if len(q) >= 3:
        out["max_joint_acceleration"] = float(np.abs(joint_acceleration(q, ep.dt)).max())
    # closure drift: the checker's (grasps detected from the grippers and the geometry),
    # else the drift of bimanual holds by the episode's own `held` labels
    c = _check(report, "rotri_closure")
    d = (c.details or {}) if c is not None else {}
    if d.get("max_drift_mm") is not None:
        out["max_closure_drift_mm"] = float(d["max_drift_mm"])
        out["max_closure_drift_deg"] = float(d.get("max_drift_deg") or 0.0)
    else:
        mm, deg = closure_drift(model, q, ep.held)
        out["max_closure_drift_mm"] = float(np.nanmax(mm)) if np.any(np.isfinite(mm)) else None
        out["max_closure_drift_deg"] = float(np.nanmax(deg)) if np.any(np.isfinite(deg)) else None
    return out


class InterArmDistance:
    """Minimum inter-arm distance per configuration (Pinocchio computeDistances, inter-arm pairs only)."""

    def __init__(self, model):
        self.model = model
        self.data = model.model.createData()
        self.geom_data = pin.GeometryData(model.geom_model)
        self.geom_data.deactivateAllCollisionPairs()
        for k in model.groups["inter_arm"].pairs:
            self.geom_data.activateCollisionPair(int(k))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """[T, 12] -> [T] minimum signed distance between the arms [m] (positive = free)."""
        m, gm, gd = self.model.model, self.model.geom_model, self.geom_data
        out = np.empty(len(q))
        for t, qt in enumerate(np.asarray(q, float)):
            pin.updateGeometryPlacements(m, self.data, gm, gd, qt)
            k = pin.computeDistances(gm, gd)
            out[t] = gd.distanceResults[k].min_distance
        return out
