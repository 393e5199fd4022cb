"""Work done in the service's planning processes (one Executor per process)."""

from __future__ import annotations

import logging

from rotri_exec.exceptions import RotriError

log = logging.getLogger(__name__)
_EXECUTOR = None
_MAX_STEPS = 2000


def init_worker(config_path: str | None, max_steps: int) -> None:
    global _EXECUTOR, _MAX_STEPS
    from rotri_exec.config import ExecutorConfig
    from rotri_exec.pipeline import Executor

    cfg = ExecutorConfig.from_yaml(config_path) if config_path else ExecutorConfig()
    _EXECUTOR = Executor(config=cfg)
    _MAX_STEPS = max_steps


def _proposal(payload: dict):
    from rotri_exec.exceptions import InvalidInput
    from rotri_exec.formats import proposal_from_dict

    p = proposal_from_dict(payload)
    if p.T > _MAX_STEPS:
        raise InvalidInput("dense", f"{p.T} steps exceed the service limit of {_MAX_STEPS}")
    return p


def plan_job(payload: dict) -> dict:
    from rotri_exec.formats import dumps

    try:
        plan = _EXECUTOR.plan(_proposal(payload))
    except RotriError as exc:
        return {"error": True, "field": getattr(exc, "field", "body"), "message": str(exc)}
    return {"text": dumps(plan.to_dict())}


def check_job(payload: dict | None) -> dict:
    from rotri_exec.formats import dumps

    if payload is None:  # warm-up
        return {"body": None}
    try:
        report = _EXECUTOR.check(_proposal(payload))
    except RotriError as exc:
        return {"error": True, "field": getattr(exc, "field", "body"), "message": str(exc)}
    return {"text": dumps(report.to_dict())}
