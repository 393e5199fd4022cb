"""RoTri consistency: rigid grasps stay rigid, and the predicted RoTri matches the executed one.

Closure (the paper's triadic constraint): while both grippers hold the same object the
relative pose left TCP -> right TCP must stay what it was at the grasp (a rigid closed
chain); while one holds it, TCP -> object must stay constant. Drift is measured against
the pose at the start of each holding run, in mm and degrees.
"""

from __future__ import annotations

import time

import numpy as np

from rotri_exec.exceptions import ObjectNotFound, ShapeError
from rotri_exec.grasping.schedule import GraspPhase
from rotri_exec.rotri import normalize_rotri, rotri_distance, rotri_vector
from rotri_exec.spatial import matrix_to_pose, matrix_to_quat, rotation_angle
from rotri_exec.types import ARMS

from .config import CheckConfig
from .context import CheckContext
from .report import CheckReport


def _drift(M: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and rotation [rad] drift of placements M [N, 4, 4] from ref [4, 4]."""
    dp = np.linalg.norm(M[:, :3, 3] - ref[:3, 3], axis=-1)
    dr = rotation_angle(matrix_to_quat(M[:, :3, :3]), matrix_to_quat(ref[:3, :3])[None])
    return dp, dr


class RotriClosureCheck:
    """Rigid-grasp drift; ``worst`` = ``1 - max(drift_pos / tol_pos, drift_rot / tol_rot)``."""

    name = "rotri_closure"

    def __init__(self, config: CheckConfig):
        self.cfg = config

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.schedule``, ``ctx.tcp`` and the optional measured ``ctx.object_poses``.

        Without measured object poses, a single-arm hold cannot drift (the object follows
        its TCP by construction); a bimanual hold's right TCP can.
        """
        t0 = time.perf_counter()
        schedule, tcp, object_poses = ctx.schedule, ctx.tcp, ctx.object_poses
        T = len(tcp)
        if object_poses is not None and schedule is not None and np.shape(object_poses) != (T, len(schedule.names), 4, 4):
            raise ShapeError("object_poses", f"[{T}, {len(schedule.names)}, 4, 4]", np.shape(object_poses))
        dpos = np.full(T, np.nan)
        drot = np.full(T, np.nan)
        arm_of = np.full(T, -1)
        score_at = np.full(T, -np.inf)  # normalised drift of the run that sets each step's values
        runs = []
        for first, last, phase, (il, ir) in ([] if schedule is None else schedule.intervals()):
            if phase == GraspPhase.NONE:
                continue
            # the two TCPs' relative pose through the step after the run (GraspSchedule.acting_end);
            # not the measured object's: at that step it may already have settled where it was let go
            end = schedule.acting_end(last)
            sl, n, pad = slice(first, end + 1), end - first + 1, end - last
            cand = []
            if phase == GraspPhase.BOTH:
                rel = np.linalg.inv(tcp[sl, 0]) @ tcp[sl, 1]  # right TCP in the left TCP frame
                cand.append((1, *_drift(rel, rel[0])))
            if object_poses is not None:
                own = slice(first, last + 1)
                for a, k in enumerate((il, ir)):
                    if k >= 0:
                        rel = np.linalg.inv(tcp[own, a]) @ object_poses[own, k]
                        cand.append((a, *(np.pad(x, (0, pad)) for x in _drift(rel, rel[0]))))
            if not cand:
                cand.append((0 if il >= 0 else 1, np.zeros(n), np.zeros(n)))
            dp = np.max([c[1] for c in cand], axis=0)
            dr = np.max([c[2] for c in cand], axis=0)
            # the arm responsible at each step: the candidate with the largest normalised drift
            score = np.stack([np.maximum(c[1] / self.cfg.closure_pos_tol, c[2] / self.cfg.closure_rot_tol) for c in cand])
            arm = np.array([c[0] for c in cand])[np.argmax(score, axis=0)]
            run_score = score.max(axis=0)
            steps = np.arange(first, end + 1)
            take = run_score > score_at[steps]  # a step covered by two runs (the one after a run) keeps the worse
            idx = steps[take]
            dpos[idx], drot[idx], arm_of[idx], score_at[idx] = dp[take], dr[take], arm[take], run_score[take]
            runs.append({"first": first, "last": last, "checked_last": end, "phase": phase.name.lower(),
                         "max_drift_mm": float(1e3 * dp.max()), "max_drift_deg": float(np.degrees(dr.max()))})
        held = np.isfinite(dpos)
        if not held.any():
            return CheckReport(self.name, True, None, "1", {}, 0.0, None, {"skipped": "nothing held"},
                               time_ms=1e3 * (time.perf_counter() - t0))
        head = np.full(T, np.nan)
        head[held] = 1.0 - np.maximum(dpos[held] / self.cfg.closure_pos_tol, drot[held] / self.cfg.closure_rot_tol)
        t = int(np.nanargmin(head))
        worst = float(head[t])
        details = {"max_drift_mm": float(1e3 * np.nanmax(dpos)), "max_drift_deg": float(np.degrees(np.nanmax(drot))),
                   "tol_mm": 1e3 * self.cfg.closure_pos_tol, "tol_deg": float(np.degrees(self.cfg.closure_rot_tol)),
                   "drift_mm": (1e3 * dpos).tolist(), "drift_deg": np.degrees(drot).tolist(), "runs": runs}
        return CheckReport(self.name, worst >= 0.0, worst, "1", {"step": t, "arm": ARMS[int(arm_of[t])]}, 0.0,
                           head, details, time_ms=1e3 * (time.perf_counter() - t0))


class RotriPredictionCheck:
    """Disagreement of the proposal's predicted RoTri with the RoTri of the executed kinematics.

    Per step: the largest position [m] and rotation [rad] difference over the three relative
    poses; ``worst`` = ``1 - max(dpos / tol_pos, drot / tol_rot)``.
    """

    name = "rotri_prediction"

    def __init__(self, config: CheckConfig):
        self.cfg = config

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.proposal`` (its ``rotri``; none: skipped), ``ctx.schedule`` and ``ctx.tcp``."""
        t0 = time.perf_counter()
        proposal, schedule, tcp = ctx.proposal, ctx.schedule, ctx.tcp

        def skip(why: str) -> CheckReport:
            return CheckReport(self.name, True, None, "1", {}, 0.0, None, {"skipped": why}, advisory=True,
                               time_ms=1e3 * (time.perf_counter() - t0))

        if proposal is None or proposal.rotri is None:
            return skip("no predicted RoTri")
        names = () if schedule is None else schedule.names
        obj = proposal.object
        if obj is None:
            held = {int(k) for k in np.unique(schedule.held) if k >= 0} if schedule is not None else set()
            if len(held) == 1:
                obj = names[held.pop()]
            elif len(names) == 1:
                obj = names[0]
            else:
                return skip("no object named for the RoTri (proposal.object) and no single candidate")
        if obj not in names:
            raise ObjectNotFound(obj, names)
        T = len(tcp)
        pred = normalize_rotri(proposal.rotri, "proposal.rotri")
        if pred.shape != (T, 21):
            raise ShapeError("proposal.rotri", f"[{T}, 21]", pred.shape)
        k = names.index(obj)
        L, R = matrix_to_pose(tcp[:, 0]), matrix_to_pose(tcp[:, 1])
        O = matrix_to_pose(schedule.object_poses[:, k])
        got = rotri_vector(L, R, O)
        dp, dr = rotri_distance(pred, got)  # [T, 3]
        e_pos, e_rot = dp.max(axis=1), dr.max(axis=1)
        head = 1.0 - np.maximum(e_pos / self.cfg.prediction_pos_tol, e_rot / self.cfg.prediction_rot_tol)
        t = int(np.argmin(head))
        parts = ("left->right", "left->object", "right->object")
        details = {"object": obj, "max_pos_error_mm": float(1e3 * e_pos.max()),
                   "max_rot_error_deg": float(np.degrees(e_rot.max())),
                   "worst_part": parts[int(np.argmax(np.maximum(dp[t] / self.cfg.prediction_pos_tol,
                                                                dr[t] / self.cfg.prediction_rot_tol)))],
                   "pos_error_mm": (1e3 * e_pos).tolist(), "rot_error_deg": np.degrees(e_rot).tolist()}
        return CheckReport(self.name, float(head[t]) >= 0.0, float(head[t]), "1", {"step": t}, 0.0, head, details,
                           advisory=self.name in self.cfg.advisory, time_ms=1e3 * (time.perf_counter() - t0))
