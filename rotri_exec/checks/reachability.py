"""Reachability: executed TCP poses (FK of the joint trajectory) against the proposal's targets."""

from __future__ import annotations

import time

import numpy as np

from rotri_exec.exceptions import ShapeError
from rotri_exec.spatial import matrix_to_quat, rotation_angle
from rotri_exec.types import ARMS

from .config import CheckConfig
from .context import CheckContext
from .report import CheckReport


class ReachabilityCheck:
    """Per waypoint and arm: TCP position error [m] and rotation error [rad] against the targets.

    ``worst`` is the smallest normalised headroom ``1 - max(e_pos / pos_tol, e_rot / rot_tol)``
    (unitless, positive = within tolerance); the errors themselves are in ``details``.
    """

    name = "reachability"

    def __init__(self, config: CheckConfig):
        self.cfg = config

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.traj``, ``ctx.proposal`` (none: skipped) and ``ctx.tcp``."""
        t0 = time.perf_counter()
        traj, proposal, tcp = ctx.traj, ctx.proposal, ctx.tcp
        if proposal is None:
            return CheckReport(self.name, True, None, "1", {}, 0.0, None, {"skipped": "no proposal"})
        T = len(traj.q)
        tgt = proposal.targets()  # [T, 2, 7]
        if tgt.shape[0] != T:
            raise ShapeError("proposal.dense", f"[{T}, 2, 7] (one target per trajectory step)", tgt.shape)
        e_pos = np.linalg.norm(tcp[:, :, :3, 3] - tgt[..., :3], axis=-1)  # [T, 2]
        e_rot = rotation_angle(matrix_to_quat(tcp[:, :, :3, :3]), tgt[..., 3:])  # [T, 2]
        head = 1.0 - np.maximum(e_pos / self.cfg.reach_pos_tol, e_rot / self.cfg.reach_rot_tol)
        t, a = np.unravel_index(int(np.argmin(head)), head.shape)
        worst = float(head[t, a])
        details = {"max_pos_error_mm": float(1e3 * e_pos.max()), "max_rot_error_deg": float(np.degrees(e_rot.max())),
                   "pos_tol_mm": 1e3 * self.cfg.reach_pos_tol, "rot_tol_deg": float(np.degrees(self.cfg.reach_rot_tol)),
                   "worst_pos_error_mm": float(1e3 * e_pos[t, a]), "worst_rot_error_deg": float(np.degrees(e_rot[t, a])),
                   "unreachable_steps": int(np.sum(head.min(axis=1) < 0))}
        return CheckReport(self.name, worst >= 0.0, worst, "1", {"step": int(t), "arm": ARMS[a]}, 0.0,
                           head.min(axis=1), details, time_ms=1e3 * (time.perf_counter() - t0))
