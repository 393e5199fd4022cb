"""The HTTP service: ``POST /v1/plan``, ``POST /v1/check``, ``GET /v1/health``, ``GET /v1/robot``.

Planning runs in a pool of worker processes (each holds its own Executor), so a slow
plan never blocks health checks or other requests. Bad input is answered 422 with the
failing field; an over-large body 413; a missing or wrong bearer token 401.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import asynccontextmanager
from dataclasses import dataclass

from fastapi import Depends, FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response

from rotri_exec.service import models as M
from rotri_exec.service.worker import check_job, init_worker, plan_job

log = logging.getLogger(__name__)
VERSION = "0.1.0"


@dataclass(frozen=True)
class ServiceConfig:
    """Limits of the service.

    Attributes:
        token: bearer token required on every endpoint but health (None: no auth).
        max_body_bytes: largest accepted request body.
        max_steps: longest accepted dense trajectory.
        plan_budget_s: wall-clock budget per plan request [s]; past it the answer is an
            infeasible plan with reason_code ``budget_exceeded``.
        workers: planning processes.
        config_path: optional YAML of the executor config.
    """

    token: str | None = None
    max_body_bytes: int = 8 * 1024 * 1024
    max_steps: int = 2000
    plan_budget_s: float = 10.0
    workers: int = 2
    config_path: str | None = None

    def __post_init__(self):
        if self.workers < 1:
            raise ValueError(f"`workers` must be >= 1. Got {self.workers}")
        if not self.plan_budget_s > 0:
            raise ValueError(f"`plan_budget_s` must be > 0. Got {self.plan_budget_s}")


def _error(status: int, field: str, msg: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": [{"loc": field.split("."), "msg": msg,
                                                                 "field": field}]})


def create_app(cfg: ServiceConfig | None = None) -> FastAPI:
    cfg = cfg or ServiceConfig()
    state: dict = {"busy": 0}

    def new_pool() -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx, initializer=init_worker,
                                   initargs=(cfg.config_path, cfg.max_steps))

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        pool = new_pool()
        state["pool"] = pool
        # warm the workers (model loading) before serving
        loop = asyncio.get_running_loop()
        await asyncio.gather(*[loop.run_in_executor(pool, check_job, None) for _ in range(cfg.workers)])
        from rotri_exec.model import DualArmModel

        state["model"] = DualArmModel.load()
        yield
        # a worker may be in the middle of a long plan: end it with the server
        pool = state["pool"]
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()

    app = FastAPI(title="rotri-exec", version=VERSION, lifespan=lifespan,
                  description="Keypose-to-trajectory service for dual xArm6: checks, QP projection, "
                              "OMPL fallback and TOPPRA timing of RoTri-Diff proposals.")

    @app.middleware("http")
    async def limit_body(request: Request, call_next):
        n = request.headers.get("content-length")
        if n is not None and n.isdigit() and int(n) > cfg.max_body_bytes:
            return _error(413, "body", f"request body of {n} bytes exceeds {cfg.max_body_bytes}")
        return await call_next(request)

    @app.exception_handler(RequestValidationError)
    async def on_validation(request: Request, exc: RequestValidationError):
        details = []
        for e in exc.errors():
            loc = [str(x) for x in e.get("loc", ()) if x != "body"]
            details.append({"loc": loc, "msg": e.get("msg", "invalid"), "field": ".".join(loc)})
        return JSONResponse(status_code=422, content={"detail": details})

    def auth(request: Request) -> None:
        if cfg.token is None:
            return
        got = request.headers.get("authorization", "")
        if not hmac.compare_digest(got.encode(), f"Bearer {cfg.token}".encode()):
            raise HTTPException(status_code=401, detail="missing or wrong bearer token",
                                headers={"WWW-Authenticate": "Bearer"})

    async def run_job(fn, payload: dict, budget: float | None):
        loop = asyncio.get_running_loop()
        state["busy"] += 1
        try:
            fut = loop.run_in_executor(state["pool"], fn, payload)
            return await (asyncio.wait_for(fut, budget) if budget else fut)
        except BrokenProcessPool:
            # a planning process died (e.g. killed for memory): start a fresh pool and say so
            log.error("a planning worker died; restarting the pool")
            broken = state["pool"]
            state["pool"] = new_pool()
            broken.shutdown(wait=False, cancel_futures=True)
            raise HTTPException(status_code=503, detail="a planning worker died; the pool was restarted: retry",
                                headers={"Retry-After": "1"}) from None
        finally:
            state["busy"] -= 1

    def answer(result: dict):
        if result.get("error"):
            return _error(422, result["field"], result["message"])
        # the worker wrote the JSON text of the wire format: send it as it is (the
        # response_model still documents it in the OpenAPI schema) rather than validating
        # and encoding thousands of floats a second time in the server process
        return Response(content=result["text"], media_type="application/json")

    @app.get("/v1/health", response_model=M.Health)
    async def health():
        return {"status": "ok", "version": VERSION, "busy": state["busy"]}

    @app.get("/v1/robot", response_model=M.RobotInfo, dependencies=[Depends(auth)])
    async def robot():
        m = state["model"]
        return {"name": m.description.name, "joint_names": list(m.description.joint_names),
                "lower": m.lower.tolist(), "upper": m.upper.tolist(), "velocity": m.velocity.tolist(),
                "frames": list(m.frame_names), "tcp_frames": ["left_tcp", "right_tcp"]}

    @app.post("/v1/plan", response_model=M.Plan, dependencies=[Depends(auth)],
              responses={422: {"description": "bad input (the failing field is named)"},
                         413: {"description": "body too large"}, 401: {"description": "bad token"}})
    async def plan(proposal: M.Proposal):
        payload = proposal.model_dump(exclude_none=True)
        try:
            result = await run_job(plan_job, payload, cfg.plan_budget_s)
        except asyncio.TimeoutError:
            return {"format": "rotri-plan/1", "status": "infeasible", "reason_code": "budget_exceeded",
                    "reason": f"planning exceeded the budget of {cfg.plan_budget_s} s",
                    "rate_hz": None, "t": [], "q": [], "qd": [], "qdd": [], "gripper": [],
                    "report_before": None, "report_after": None, "timings_ms": {}}
        return answer(result)

    @app.post("/v1/check", response_model=M.Report, dependencies=[Depends(auth)],
              responses={422: {"description": "bad input (the failing field is named)"}})
    async def check(proposal: M.Proposal):
        payload = proposal.model_dump(exclude_none=True)
        return answer(await run_job(check_job, payload, cfg.plan_budget_s))

    return app


def serve(host: str = "127.0.0.1", port: int = 8000, cfg: ServiceConfig | None = None) -> None:
    """Run the service with uvicorn (blocking)."""
    import uvicorn

    cfg = cfg or ServiceConfig()
    if host not in ("127.0.0.1", "localhost", "::1") and not cfg.token:
        raise ValueError(f"binding to {host} needs a bearer token (--token or ROTRI_TOKEN)")
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    uvicorn.run(create_app(cfg), host=host, port=port, log_level="warning")
