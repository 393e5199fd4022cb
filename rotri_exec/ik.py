"""Trajectory IK: TCP targets of both arms over T waypoints -> joint trajectory q[T, 12].

All 2T problems (T waypoints x 2 arms) are solved together by a batched damped
Newton (Levenberg-Marquardt) iteration on the analytic 6x6 TCP Jacobian, with joint
limits enforced by projection. Every waypoint starts from the measured state (or from
a given initial trajectory); a waypoint whose solution jumps away from its neighbour
(a branch flip) is solved again from the neighbour's solution, so the result is
continuous. Problems that do not converge are restarted from random in-limit
configurations; what still fails is reported ``UNREACHABLE``, never returned as a
silent best effort.
"""

from __future__ import annotations

import enum
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from rotri_exec import ik_kernel
from rotri_exec.exceptions import ConfigError, ShapeError
from rotri_exec.kinematics import ArmKinematics
from rotri_exec.model import DualArmModel
from rotri_exec.spatial import matrix_to_quat, pose_to_matrix
from rotri_exec.types import as_array, as_poses
from rotri_exec.validation import require

log = logging.getLogger(__name__)


class IKStatus(enum.IntEnum):
    SUCCESS = 0
    UNREACHABLE = 1  # no in-limit configuration reaches the target within tolerance
    DISCONTINUOUS = 2  # solved, but only on another IK branch than the neighbouring waypoint


@dataclass(frozen=True)
class IKConfig:
    """Tolerances and budgets of the trajectory IK.

    Attributes:
        pos_tol: position error accepted as success [m].
        rot_tol: rotation error accepted as success [rad].
        max_iter: Newton iterations per attempt.
        restarts: random restarts for problems that did not converge.
        damping: Levenberg-Marquardt damping floor (lambda^2).
        max_step: largest joint step per iteration [rad] (2-norm).
        max_jump: largest joint change between neighbouring waypoints before the
            waypoint is solved again from its neighbour [rad] (inf-norm).
        seed: seed of the random restarts.
        compiled: run the Newton loop in the compiled kernel (numba) instead of numpy;
            both compute the same iteration.
    """

    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    max_iter: int = 40
    restarts: int = 40
    damping: float = 1e-10
    max_step: float = 0.6
    max_jump: float = 0.5
    seed: int = 0
    compiled: bool = True

    def __post_init__(self):
        require(self, positive=("pos_tol", "rot_tol", "max_step", "max_jump"))
        if self.max_iter < 1 or self.restarts < 0:
            raise ConfigError(f"`max_iter` must be >= 1 and `restarts` >= 0. Got {self.max_iter}, {self.restarts}")


@dataclass
class IKResult:
    """Joint trajectory and per-waypoint, per-arm residuals and statuses."""

    q: np.ndarray  # [T, 12]
    status: np.ndarray  # [T, 2] IKStatus
    pos_err: np.ndarray  # [T, 2] m
    rot_err: np.ndarray  # [T, 2] rad
    iterations: int = 0
    time_ms: float = 0.0
    restarts_used: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return bool(np.all(self.status == IKStatus.SUCCESS))

    @property
    def unreachable(self) -> np.ndarray:
        """[K, 2] (waypoint, arm) indices that are unreachable."""
        return np.argwhere(self.status == IKStatus.UNREACHABLE)

    def summary(self) -> str:
        n = self.status.size
        bad = int(np.sum(self.status != IKStatus.SUCCESS))
        return (f"IK: {n - bad}/{n} arm-waypoints solved, max position error "
                f"{1e3 * self.pos_err.max():.4f} mm, max rotation error {self.rot_err.max():.2e} rad, "
                f"{self.iterations} iterations, {self.time_ms:.2f} ms")


def _rot_error(Rt: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World-frame rotation vector of Rt R^T, batched [B, 3, 3] -> [B, 3]."""
    E = Rt @ R.transpose(0, 2, 1)
    v = 0.5 * np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], -1)
    s = np.linalg.norm(v, axis=-1)
    c = 0.5 * (E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2] - 1.0)
    th = np.arctan2(s, c)
    k = np.where(s > 1e-9, th / np.maximum(s, 1e-300), 1.0)
    # near pi the skew part vanishes: push along the axis of largest diagonal
    flip = (c < -0.99) & (s < 1e-6)
    if np.any(flip):
        d = np.argmax(np.stack([E[:, 0, 0], E[:, 1, 1], E[:, 2, 2]], -1), -1)
        v[flip] = np.eye(3)[d[flip]]
        k[flip] = np.pi
    return v * k[:, None]


class BatchIK:
    """Batched damped-Newton IK for one xArm6 kinematic chain (targets in its base frame)."""

    def __init__(self, config: IKConfig = IKConfig()):
        self.cfg = config
        self.kin = ArmKinematics()
        self.lower = self.kin.lower
        self.upper = self.kin.upper
        self._oR = np.ascontiguousarray(self.kin.origins[:, :3, :3])
        self._ot = np.ascontiguousarray(self.kin.origins[:, :3, 3])

    def errors(self, q, Rt, pt):
        R, p, J = self.kin.jacobian_fast(q)
        e = np.concatenate([pt - p, _rot_error(Rt, R)], axis=-1)
        return e, J

    def iterate(self, q: np.ndarray, Rt: np.ndarray, pt: np.ndarray, max_iter: int):
        """Newton steps on all problems until each converges (tolerances / 20).

        Returns q [B, 6], the iterations run, and the residuals (position [m], rotation
        [rad]) at the returned q, so no extra FK pass is needed. Runs the compiled kernel
        (rotri_exec.ik_kernel) when numba is available, else :meth:`iterate_numpy`.
        """
        if ik_kernel.iterate is not None and self.cfg.compiled:
            k = self.kin
            q_out, its, ep, er = ik_kernel.iterate(
                np.ascontiguousarray(q, float), np.ascontiguousarray(Rt, float), np.ascontiguousarray(pt, float),
                self.lower, self.upper, self._oR, self._ot, float(k.tool[2, 3]), int(max_iter),
                0.05 * self.cfg.pos_tol, 0.05 * self.cfg.rot_tol, float(self.cfg.damping), float(self.cfg.max_step))
            return q_out, int(its), ep, er
        return self.iterate_numpy(q, Rt, pt, max_iter)

    def iterate_numpy(self, q: np.ndarray, Rt: np.ndarray, pt: np.ndarray, max_iter: int):
        """The same iteration in numpy, batched over problems (reference and fallback)."""
        cfg = self.cfg
        q = q.copy()
        B = len(q)
        ep_all = np.empty(B)
        er_all = np.empty(B)
        active = np.arange(B)
        eye = np.eye(6)
        tight_p, tight_r = 0.05 * cfg.pos_tol, 0.05 * cfg.rot_tol
        its = 0
        for its in range(1, max_iter + 2):
            e, J = self.errors(q[active], Rt[active], pt[active])
            ep = np.sqrt(np.einsum("ij,ij->i", e[:, :3], e[:, :3]))
            er = np.sqrt(np.einsum("ij,ij->i", e[:, 3:], e[:, 3:]))
            ep_all[active] = ep
            er_all[active] = er
            done = (ep < tight_p) & (er < tight_r)
            if its > max_iter or done.all():
                break
            if done.any():
                keep = ~done
                active, e, J = active[keep], e[keep], J[keep]
            Jt = J.transpose(0, 2, 1)
            lam = cfg.damping + 1e-3 * np.einsum("ij,ij->i", e, e)
            A = J @ Jt
            A += lam[:, None, None] * eye
            dq = (Jt @ np.linalg.solve(A, e[:, :, None]))[:, :, 0]
            n = np.sqrt(np.einsum("ij,ij->i", dq, dq))
            if n.max() > cfg.max_step:
                dq *= np.minimum(1.0, cfg.max_step / np.maximum(n, 1e-300))[:, None]
            q[active] = np.clip(q[active] + dq, self.lower, self.upper)
        return q, its - 1, ep_all, er_all

    def residuals(self, q, Rt, pt):
        R, p, _ = self.kin.jacobian_fast(q)
        return np.linalg.norm(pt - p, axis=-1), np.linalg.norm(_rot_error(Rt, R), axis=-1)

    def solve(self, q0: np.ndarray, Rt: np.ndarray, pt: np.ndarray, rng: np.random.Generator, deadline=None):
        """Solve with restarts. Returns q [B, 6], success [B], pos_err, rot_err, iterations, restarts.
        ``deadline`` (a :class:`~rotri_exec.budget.Deadline`) is checked before each restart."""
        cfg = self.cfg
        q, its, ep, er = self.iterate(q0, Rt, pt, cfg.max_iter)
        ok = (ep <= cfg.pos_tol) & (er <= cfg.rot_tol)
        restarts = 0
        # random restarts within +-pi on the multi-turn joints (avoids far branches)
        lo = np.maximum(self.lower, -np.pi)
        hi = np.minimum(self.upper, np.pi)
        while not np.all(ok) and restarts < cfg.restarts:
            if deadline is not None:
                deadline.check("ik")
            restarts += 1
            bad = np.flatnonzero(~ok)
            qr = rng.uniform(lo, hi, size=(len(bad), 6))
            qn, k, epn, ern = self.iterate(qr, Rt[bad], pt[bad], cfg.max_iter)
            its += k
            okn = (epn <= cfg.pos_tol) & (ern <= cfg.rot_tol)
            better = okn | ((epn + 0.1 * ern) < (ep[bad] + 0.1 * er[bad]))
            idx = bad[better]
            q[idx], ep[idx], er[idx] = qn[better], epn[better], ern[better]
            ok[bad[okn]] = True
        return q, ok, ep, er, its, restarts


class TrajectoryIK:
    """IK for TCP targets of both arms over a trajectory, continuous and limit-respecting.

    Args:
        model: the dual-arm model (base placements, limits).
        config: tolerances and budgets.
    """

    def __init__(self, model: DualArmModel, config: IKConfig = IKConfig()):
        self.model = model
        self.cfg = config
        self.batch = BatchIK(config)
        self.base_inv = {arm: np.linalg.inv(model.base_placements[arm]) for arm in ("left", "right")}

    def _local_targets(self, targets: np.ndarray):
        """World TCP targets [T, 2, 7] -> per-problem base-frame R [2T, 3, 3], p [2T, 3]."""
        M = pose_to_matrix(targets)  # [T, 2, 4, 4]
        loc = np.stack([self.base_inv["left"] @ M[:, 0], self.base_inv["right"] @ M[:, 1]], axis=0)
        loc = loc.reshape(-1, 4, 4)  # arm-major: [left T..., right T...]
        return loc[:, :3, :3].copy(), loc[:, :3, 3].copy()

    def solve(self, targets, q_start, q_init=None, deadline=None) -> IKResult:
        """Solve IK along a trajectory.

        Args:
            targets: [T, 2, 7] world TCP poses (left, right) per waypoint.
            q_start: [12] current joint state (warm start, and reference for continuity).
            q_init: optional [T, 12] initial guess (e.g. the previous plan).
            deadline: optional :class:`~rotri_exec.budget.Deadline`, checked before each random
                restart (raises :class:`~rotri_exec.exceptions.BudgetExceeded`, stage ``ik``).

        Returns:
            IKResult with q [T, 12] and per-waypoint statuses and residuals.
        """
        t0 = time.perf_counter()
        targets = np.asarray(targets, float)
        if targets.ndim != 3 or targets.shape[1:] != (2, 7):
            raise ShapeError("targets", "[T, 2, 7]", targets.shape)
        T = targets.shape[0]
        as_poses(targets.reshape(-1, 7), "targets")
        q_start = as_array(q_start, "q_start", (12,))
        Rt, pt = self._local_targets(targets)
        if q_init is None:
            q0 = self._predict(q_start, Rt, pt, T)
        else:
            qi = as_array(q_init, "q_init", (T, 12))
            q0 = np.concatenate([qi[:, :6], qi[:, 6:]])
        q0 = np.clip(q0, self.batch.lower, self.batch.upper)
        rng = np.random.default_rng(self.cfg.seed)
        q, ok, ep, er, its, restarts = self.batch.solve(q0, Rt, pt, rng, deadline)
        status = np.where(ok, int(IKStatus.SUCCESS), int(IKStatus.UNREACHABLE))
        q, status, ep, er, extra = self._make_continuous(q, status, ep, er, Rt, pt, q_start, T)
        res = IKResult(
            q=np.concatenate([q[:T], q[T:]], axis=1),
            status=np.stack([status[:T], status[T:]], axis=1),
            pos_err=np.stack([ep[:T], ep[T:]], axis=1),
            rot_err=np.stack([er[:T], er[T:]], axis=1),
            iterations=its + extra, restarts_used=restarts,
            time_ms=1e3 * (time.perf_counter() - t0),
        )
        if not res.ok:
            log.info("trajectory IK: %s", res.summary())
        return res

    def _predict(self, q_start: np.ndarray, Rt: np.ndarray, pt: np.ndarray, T: int) -> np.ndarray:
        """First-order warm start: q_t = q_start + J(q_start)^+ e_t for every waypoint.

        One FK and one Jacobian per arm (at the measured state) predict all waypoints;
        the batched Newton iterations then start close to the branch of the start.
        """
        qs = np.stack([q_start[:6], q_start[6:]])  # [2, 6]
        R, p, J = self.batch.kin.jacobian_fast(qs)
        idx = np.repeat([0, 1], T)
        e = np.concatenate([pt - p[idx], _rot_error(Rt, R[idx])], axis=-1)  # [2T, 6]
        lam = self.cfg.damping + 1e-3 * np.sum(e * e, axis=-1)
        out = np.empty((2 * T, 6))
        for a in range(2):
            Ja = J[a]
            sl = slice(a * T, (a + 1) * T)
            A = Ja @ Ja.T
            y = np.linalg.solve(A[None] + lam[sl, None, None] * np.eye(6), e[sl, :, None])[:, :, 0]
            dq = y @ Ja  # rows: J^T y
            n = np.linalg.norm(dq, axis=-1, keepdims=True)
            dq *= np.minimum(1.0, self.cfg.max_step / np.maximum(n, 1e-300))
            out[sl] = qs[a] + dq
        return out

    def _make_continuous(self, q, status, ep, er, Rt, pt, q_start, T):
        """Re-solve waypoints that jump away from their predecessor, from the predecessor."""
        extra = 0
        unreachable = int(IKStatus.UNREACHABLE)
        for arm in range(2):
            o = arm * T
            qa = q[o:o + T]
            prev_all = np.vstack([q_start[None, 6 * arm:6 * arm + 6], qa[:-1]])
            jumps = np.max(np.abs(qa - prev_all), axis=1) > self.cfg.max_jump
            if not np.any(jumps):
                continue
            first = int(np.argmax(jumps))
            prev = prev_all[first]
            for t in range(first, T):  # sequential from the first jump on
                i = o + t
                if status[i] == unreachable:
                    continue
                if np.max(np.abs(q[i] - prev)) > self.cfg.max_jump:
                    qn, k, epn, ern = self.batch.iterate(prev[None], Rt[i:i + 1], pt[i:i + 1],
                                                         self.cfg.max_iter)
                    extra += k
                    if epn[0] <= self.cfg.pos_tol and ern[0] <= self.cfg.rot_tol:
                        q[i], ep[i], er[i] = qn[0], epn[0], ern[0]
                    if np.max(np.abs(q[i] - prev)) > self.cfg.max_jump and t > 0:
                        status[i] = int(IKStatus.DISCONTINUOUS)
                prev = q[i]
        return q, status, ep, er, extra

    def solve_poses(self, arm: str, poses, q0=None) -> IKResult:
        """Independent IK problems for one arm (no continuity): poses [N, 7] -> IKResult.

        The result's q holds the arm's 6 joints in q[:, :6] and its statuses in column 0.
        """
        sl = self.model.arm_slice(arm)
        P = as_poses(poses, "poses")
        M = self.base_inv[arm] @ pose_to_matrix(P)
        q0 = self.model.home[sl] if q0 is None else as_array(q0, "q0", (6,))
        rng = np.random.default_rng(self.cfg.seed)
        t0 = time.perf_counter()
        q, ok, ep, er, its, restarts = self.batch.solve(
            np.repeat(q0[None], len(P), 0), M[:, :3, :3].copy(), M[:, :3, 3].copy(), rng)
        st = np.where(ok, int(IKStatus.SUCCESS), int(IKStatus.UNREACHABLE))
        return IKResult(q=np.concatenate([q, np.zeros_like(q)], 1), status=np.stack([st, st * 0], 1),
                        pos_err=np.stack([ep, ep * 0], 1), rot_err=np.stack([er, er * 0], 1),
                        iterations=its, restarts_used=restarts, time_ms=1e3 * (time.perf_counter() - t0))

    def solve_pose(self, arm: str, pose, q0=None) -> tuple[np.ndarray, IKStatus, float, float]:
        """Single-arm IK for one world TCP pose. Returns (q [6], status, pos_err, rot_err)."""
        sl = self.model.arm_slice(arm)
        p = as_poses([pose], "pose")[0]
        M = self.base_inv[arm] @ pose_to_matrix(p)
        q0 = self.model.home[sl] if q0 is None else as_array(q0, "q0", (6,))
        rng = np.random.default_rng(self.cfg.seed)
        q, ok, ep, er, _, _ = self.batch.solve(q0[None].copy(), M[None, :3, :3], M[None, :3, 3], rng)
        return q[0], IKStatus.SUCCESS if ok[0] else IKStatus.UNREACHABLE, float(ep[0]), float(er[0])


def tcp_poses(model: DualArmModel, q: np.ndarray) -> np.ndarray:
    """World TCP poses [T, 2, 7] of joint trajectories q [T, 12] (batched numpy FK)."""
    q = np.atleast_2d(np.asarray(q, float))
    kin = ArmKinematics()
    out = []
    for arm, sl in (("left", slice(0, 6)), ("right", slice(6, 12))):
        R, p, _ = kin.jacobian_fast(q[:, sl])
        B = model.base_placements[arm]
        Rw = B[:3, :3] @ R
        pw = p @ B[:3, :3].T + B[:3, 3]
        out.append(np.concatenate([pw, matrix_to_quat(Rw)], -1))
    return np.stack(out, axis=1)
