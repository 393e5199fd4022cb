"""``--plan``: the full executor on an episode, in a child process with a time limit.

The executor (IK, checks, QP projection, OMPL fallback, TOPPRA) runs in C++ solvers
that a Python signal cannot interrupt; one episode on which a solver does not return
must not stop the audit. :class:`PlanProcess` keeps one forked child per auditor that
holds the :class:`~rotri_exec.pipeline.Executor`; a plan that takes longer than the
limit kills the child (a new one starts for the next episode) and is reported as a
``timeout``.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import sys

import numpy as np

from rotri_exec.audit.findings import Finding, Severity
from rotri_exec.config import ExecutorConfig
from rotri_exec.model import DualArmModel
from rotri_exec.pipeline import Executor

log = logging.getLogger(__name__)

OK_STATUSES = ("unchanged", "projected", "replanned")


def plan_summary(plan, q: np.ndarray) -> dict:
    """What the executor did to an episode, as plain JSON data."""
    d = {"status": plan.status.value, "reason": plan.reason,
         "reason_code": plan.reason_code.value if plan.reason_code else None,
         "max_ee_deviation_mm": 1e3 * float(plan.max_ee_deviation), "deviation_step": plan.deviation_step,
         "planner": plan.planner, "duration_s": plan.duration,
         "feasible_after": None if plan.report_after is None else bool(plan.report_after.feasible),
         "timings_ms": {k: float(v) for k, v in plan.timings_ms.items()}}
    if plan.path is not None and plan.path.shape == q.shape:
        dq = np.abs(plan.path - q)
        d["max_joint_change_rad"] = float(dq.max())
        d["max_joint_change_step"] = int(np.unravel_index(np.argmax(dq), dq.shape)[0])
    return d


def _serve(conn, scene) -> None:
    """Child process: build the executor once, then plan what arrives until EOF."""
    # a recorded episode is one trajectory whose grasps the recording made: a handover in it is not
    # deferred (ExecutorConfig.confirm_handover is for executing proposals step by step)
    executor = Executor(DualArmModel.load(scene=scene), ExecutorConfig(confirm_handover=False))
    while True:
        try:
            proposal, q = conn.recv()
        except EOFError:
            return
        try:
            conn.send(plan_summary(executor.plan(proposal, q_init=q), q))
        except Exception as exc:  # reported for this episode; the child goes on
            conn.send({"status": "error", "reason": f"{type(exc).__name__}: {exc}"})


class PlanProcess:
    """One executor in a child process, restarted after a timeout.

    Args:
        scene: the rotri-scene/1 dict of the model (None: default).
        timeout_s: longest plan [s].
    """

    def __init__(self, scene: dict | None, timeout_s: float):
        self.scene = scene
        self.timeout_s = timeout_s
        self.proc = None
        self.conn = None

    def _start(self) -> None:
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else None)
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, self.scene), daemon=True)
        self.proc.start()
        child.close()

    def plan(self, proposal, q: np.ndarray) -> dict:
        if self.proc is None or not self.proc.is_alive():
            self._start()
        self.conn.send((proposal, q))
        if self.conn.poll(self.timeout_s):
            try:
                return self.conn.recv()
            except EOFError:
                self.close()
                return {"status": "error", "reason": "the executor process died"}
        self.close()
        return {"status": "timeout", "reason": f"the executor did not finish within {self.timeout_s:g} s"}

    def detach(self) -> None:
        """Forget the child without touching it (in a process forked from its owner)."""
        self.proc = None
        self.conn = None

    def close(self) -> None:
        if self.proc is not None:
            if self.proc.is_alive():
                self.proc.kill()
            self.proc.join()
            self.proc = None
        if self.conn is not None:
            self.conn.close()
            self.conn = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def plan_finding(d: dict) -> Finding:
    """The ``plan`` finding: passed when the executor produced a plan (as is, projected or replanned)."""
    status = d.get("status")
    passed = status in OK_STATUSES
    sev = Severity.PASS if passed else Severity.WARNING
    msg = f"executor: {status}" + (f" ({d['reason']})" if d.get("reason") else "")
    if d.get("max_ee_deviation_mm"):
        msg += f"; TCP moved up to {d['max_ee_deviation_mm']:.1f} mm at step {d.get('deviation_step')}"
    return Finding("plan", passed, sev, worst=None, unit="", step=d.get("deviation_step"),
                   where={"status": status}, details={k: v for k, v in d.items() if k != "timings_ms"},
                   message=msg, source="plan")
