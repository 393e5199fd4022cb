"""What runs in a planning process of the service (one Executor per process).

:func:`worker_main` is the process's whole life: build the Executor (its constructor loads
the compiled kernels) and plan the bundled proposal once, so that no request pays for a
first use; say ``ready``; then answer one job at a time over the pipe until the pipe
closes, the server says stop, or the server process is gone. A job carries its own budget:
the Executor plans with what is left of the request's budget.

This module loads the planning stack at import; the server process never imports it (the pool
names it to the spawned process, :data:`rotri_exec.service.pool.WORKER_MODULE`).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import signal
import threading
import time
from importlib import resources

from rotri_exec.boundary import check_object_names, loc_of
from rotri_exec.budget import Deadline
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import BudgetExceeded, RotriError
from rotri_exec.formats import dumps, loads, proposal_from_dict
from rotri_exec.pipeline import Executor, default_scene

log = logging.getLogger(__name__)
_EXECUTOR = None
_CONFIG = None
_MAX_STEPS = 2000


def init_worker(config_path: str | None, max_steps: int, warm: bool = True) -> None:
    """Build this process's Executor (and, with ``warm``, plan the bundled proposal once)."""
    global _EXECUTOR, _CONFIG, _MAX_STEPS
    cfg = ExecutorConfig.from_yaml(config_path) if config_path else ExecutorConfig()
    # the service's step limit is the executor's (one limit: the boundary and Executor agree)
    _CONFIG = dataclasses.replace(cfg, max_steps=max_steps)
    _EXECUTOR = Executor(config=_CONFIG)
    _MAX_STEPS = max_steps
    if warm:
        text = resources.files("rotri_exec.data").joinpath("proposal_tray_lift.json").read_text()
        _EXECUTOR.plan(proposal_from_dict(loads(text)))


def _error(exc: RotriError) -> dict:
    errors = getattr(exc, "errors", None)
    if not errors:
        field = getattr(exc, "field", None) or "body"
        msg = getattr(exc, "message", None) or str(exc)
        errors = [{"loc": loc_of(field), "field": field, "msg": msg}]
    return {"error": True, "errors": errors}


def _proposal(payload: dict):
    p = proposal_from_dict(payload, max_steps=_MAX_STEPS, what="body")
    check_object_names(p, p.scene if p.scene is not None else default_scene(_EXECUTOR.model))
    return p


def _deadline(budget_s: float | None):
    """This job's deadline: what is left of the request's budget (default the config's)."""
    return Deadline(_CONFIG.budget_s if budget_s is None else max(0.0, float(budget_s)))


def plan_job(payload: dict, budget_s: float | None = None) -> dict:
    """A spent budget is in the plan itself (infeasible, budget_exceeded)."""
    try:
        deadline = _deadline(budget_s)
        plan = _EXECUTOR.plan(_proposal(payload), deadline=deadline)
    except RotriError as exc:
        return _error(exc)
    return {"text": dumps(plan.to_dict())}


def check_job(payload: dict, budget_s: float | None = None) -> dict:
    """A spent budget is ``{"budget": reason}`` (the server answers a report with budget_exceeded)."""
    try:
        deadline = _deadline(budget_s)
        report = _EXECUTOR.check(_proposal(payload), deadline=deadline)
    except BudgetExceeded as exc:
        return {"budget": str(exc)}
    except RotriError as exc:
        return _error(exc)
    return {"text": dumps(report.to_dict())}


JOBS = {"plan": plan_job, "check": check_job}


def _orphan_watch(parent_pid: int) -> None:
    """End this process when the server process is gone (even in the middle of a plan)."""
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(0)


def worker_main(conn, config_path: str | None, max_steps: int, parent_pid: int, warm: bool = True) -> None:
    """The planning process: init, ``("ready", pid)``, then ``(kind, payload, budget_s)`` ->
    result dict, one at a time; ``None`` or a closed pipe ends it."""
    # Ctrl-C reaches the whole process group: the server ends its workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_orphan_watch, args=(parent_pid,), daemon=True).start()
    try:
        init_worker(config_path, max_steps, warm)
    except Exception as exc:  # noqa: BLE001 - reported to the server, which refuses to start
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", os.getpid()))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        kind, payload, budget_s = msg
        try:
            result = JOBS[kind](payload, budget_s)
        except MemoryError:
            result = {"memory": True}
        except Exception as exc:  # a bug: the server answers 500 with it, the worker goes on
            log.exception("planning job failed")
            result = {"internal": f"{type(exc).__name__}: {exc}"}
        try:
            conn.send(result)
        except (OSError, ValueError):
            return
