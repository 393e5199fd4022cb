"""The HTTP service: ``POST /v1/plan``, ``POST /v1/check``, ``GET /v1/health``, ``GET /v1/robot``.

Planning runs in a pool of worker processes (:mod:`rotri_exec.service.pool`, each with its
own Executor), so a slow plan never blocks health checks or other requests.

What a request gets:

- 401 before anything is read when a token is set and the ``Authorization`` header is not
  ``Bearer <token>`` (the scheme in any case); every path but ``/v1/health`` needs it,
  ``/docs`` and ``/openapi.json`` included;
- 413 when the body is larger than ``max_body_bytes``: a declared Content-Length is refused
  at once, a streamed (chunked) body as soon as the bytes read pass the limit;
- 422 naming the failing field for anything malformed (:mod:`rotri_exec.boundary`: content
  type, UTF-8, JSON depth and numbers, strict types and ranges, step limit, then the deep
  checks in the worker);
- 503 with ``Retry-After`` when no worker became free within the request's budget, or the
  worker died during the request (it is replaced);
- 200 otherwise: the plan or report, or, when the budget is spent, an infeasible plan (or a
  report) with ``reason_code: budget_exceeded``. A worker still running ``kill_grace_s``
  past the budget is killed and replaced; its late answer is discarded.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import math
import os
import time
from contextlib import asynccontextmanager
from dataclasses import dataclass

from fastapi import FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse, Response

from rotri_exec import boundary
from rotri_exec.boundary import loc_of
from rotri_exec.exceptions import BodyTooLarge, ConfigError, InvalidInput
from rotri_exec.model import DualArmModel
from rotri_exec.service import models as M
from rotri_exec.service.pool import WorkerLost, WorkerPool
from rotri_exec.validation import require

log = logging.getLogger(__name__)
VERSION = "0.1.0"
LOOPBACK = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class ServiceConfig:
    """Limits of the service.

    Attributes:
        token: bearer token required on every endpoint but health (None: no auth).
        max_body_bytes: largest accepted request body.
        max_steps: longest accepted dense trajectory (the executor config's ``max_steps``
            unless set).
        plan_budget_s: wall-clock budget of one request [s], waiting for a worker included;
            the worker plans with what is left of it. Past it the answer is infeasible with
            reason_code ``budget_exceeded``.
        workers: planning processes.
        config_path: optional YAML of the executor config.
        worker_memory_mb: a worker above this resident memory is killed and replaced (None: no limit).
        kill_grace_s: a worker still running this long after the budget is killed and replaced.
        answer_grace_s: how long after the budget a request still waits for its worker's answer.
    """

    token: str | None = None
    max_body_bytes: int = 8 * 1024 * 1024
    max_steps: int = 2000
    plan_budget_s: float = 5.0
    workers: int = 2
    config_path: str | None = None
    worker_memory_mb: int | None = 4096
    kill_grace_s: float = 2.0
    answer_grace_s: float = 0.5

    def __post_init__(self):
        def bad(name, want):
            raise ConfigError(f"`{name}` must be {want}. Got {getattr(self, name)!r}")

        require(self, at_least_one=("workers", "max_body_bytes", "max_steps"),
                positive=("plan_budget_s", "kill_grace_s", "answer_grace_s"))
        if self.worker_memory_mb is not None and not (isinstance(self.worker_memory_mb, int)
                                                      and self.worker_memory_mb >= 1):
            bad("worker_memory_mb", "an integer >= 1 or None")
        if self.token is not None and not self.token:
            bad("token", "a non-empty string or None")

    def check_host(self, host: str) -> None:
        if host not in LOOPBACK and not self.token:
            raise ValueError(f"binding to {host} needs a bearer token (--token or ROTRI_TOKEN)")


def _error(status: int, field: str, msg: str, headers: dict | None = None, errors: list | None = None) -> JSONResponse:
    detail = errors or [{"loc": loc_of(field), "msg": msg, "field": field}]
    return JSONResponse(status_code=status, content={"detail": detail}, headers=headers)


def _invalid(exc: InvalidInput) -> JSONResponse:
    if isinstance(exc, BodyTooLarge):
        return _error(413, exc.field, exc.message)
    return _error(422, exc.field, exc.message, errors=getattr(exc, "errors", None))


def _authorized(header: bytes | None, token: str) -> bool:
    """RFC 7235: the scheme is case-insensitive; the credentials are compared in constant time."""
    if not header:
        return False
    parts = header.decode("latin-1").strip().split(None, 1)
    if len(parts) != 2 or parts[0].lower() != "bearer":
        return False
    return hmac.compare_digest(parts[1].strip().encode("latin-1", "replace"), token.encode())


class Guard:
    """ASGI middleware: the token before anything is read, then the body limit on the bytes
    received (``receive`` raises BodyTooLarge as soon as they pass it)."""

    def __init__(self, app, cfg: ServiceConfig):
        self.app = app
        self.cfg = cfg

    @staticmethod
    async def _refuse(scope, receive, send, status: int, field: str, msg: str, headers: dict | None = None):
        await _error(status, field, msg, headers)(scope, receive, send)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        cfg = self.cfg
        if (cfg.token is not None and scope.get("path") != "/v1/health"
                and not _authorized(headers.get(b"authorization"), cfg.token)):
            return await self._refuse(scope, receive, send, 401, "authorization", "missing or wrong bearer token",
                                      {"WWW-Authenticate": "Bearer"})
        limit = cfg.max_body_bytes
        declared = headers.get(b"content-length")
        if declared is not None and declared.strip().isdigit() and int(declared) > limit:
            return await self._refuse(scope, receive, send, 413, "body", f"request body of {int(declared)} bytes exceeds the "
                                                         f"limit of {limit} bytes")
        seen = 0

        async def limited():
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > limit:
                    raise BodyTooLarge("body", f"request body exceeds the limit of {limit} bytes "
                                               f"(stopped reading at {seen})")
            return msg

        await self.app(scope, limited, send)


def _budget_plan(reason: str) -> dict:
    return {"format": "rotri-plan/1", "status": "infeasible", "reason_code": "budget_exceeded", "reason": reason,
            "rate_hz": None, "t": [], "q": [], "qd": [], "qdd": [], "gripper": [],
            "report_before": None, "report_after": None, "timings_ms": {}}


def _budget_report(reason: str) -> dict:
    return {"format": "rotri-report/1", "feasible": False, "checks": [], "near_misses": [],
            "reason_code": "budget_exceeded", "reason": reason}


ERRORS = {
    401: {"model": M.ErrorBody, "description": "missing or wrong bearer token (`Authorization: Bearer <token>`)"},
    413: {"model": M.ErrorBody, "description": "body larger than the service's limit (counted as read, "
                                               "chunked or not)"},
    422: {"model": M.ErrorBody, "description": "bad input: the body must be a JSON object (a rotri-proposal/1) "
                                               "sent with `Content-Type: application/json`; each failing field is "
                                               "named (`field`, `loc`)"},
    503: {"model": M.ErrorBody, "description": "no planning worker became free within the budget, or the worker "
                                               "died during the request (it is replaced): retry",
          "headers": {"Retry-After": {"description": "seconds to wait before retrying",
                                      "schema": {"type": "integer"}}}},
}
PROPOSAL_BODY = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/Proposal"}}}}}


def create_app(cfg: ServiceConfig | None = None) -> FastAPI:
    cfg = cfg or ServiceConfig()
    state: dict = {}

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        pool = WorkerPool(cfg.workers, cfg.config_path, cfg.max_steps, cfg.worker_memory_mb)
        state["pool"] = pool
        try:
            await pool.start()
            state["model"] = DualArmModel.load()
            yield
        finally:
            # a worker may be in the middle of a long plan: end every one with the server
            pool.close()

    app = FastAPI(title="rotri-exec", version=VERSION, lifespan=lifespan,
                  description="Keypose-to-trajectory service for dual xArm6: checks, QP projection, "
                              "OMPL fallback and TOPPRA timing of RoTri-Diff proposals. Every endpoint but "
                              "/v1/health needs `Authorization: Bearer <token>` when the service has a token.")
    app.add_middleware(Guard, cfg=cfg)

    @app.exception_handler(InvalidInput)
    async def on_invalid(request: Request, exc: InvalidInput):  # BodyTooLarge raised while reading
        return _invalid(exc)

    def openapi():
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        comps = schema.setdefault("components", {})
        defs = M.Proposal.model_json_schema(ref_template="#/components/schemas/{model}")
        schemas = comps.setdefault("schemas", {})
        schemas.update(defs.pop("$defs", {}))
        schemas["Proposal"] = defs
        if cfg.token is not None:
            comps["securitySchemes"] = {"bearer": {"type": "http", "scheme": "bearer"}}
            for path, ops in schema.get("paths", {}).items():
                if path != "/v1/health":
                    for op in ops.values():
                        op["security"] = [{"bearer": []}]
        app.openapi_schema = schema
        return schema

    app.openapi = openapi

    async def read_proposal(request: Request):
        """The body through the input boundary: a dict, or the refusal to send."""
        ctype = request.headers.get("content-type", "")
        media = ctype.split(";", 1)[0].strip().lower()
        if media != "application/json" and not (media.startswith("application/") and media.endswith("+json")):
            got = f"Content-Type: {ctype}" if ctype else "no Content-Type"
            return _error(422, "body", f"the body must be a JSON object (a rotri-proposal/1) sent with "
                                       f"Content-Type: application/json; got {got}")
        try:
            raw = await request.body()
            return await asyncio.to_thread(_decode, raw, cfg.max_steps)
        except InvalidInput as exc:
            return _invalid(exc)

    async def run(kind: str, data: dict):
        pool: WorkerPool = state["pool"]
        budget = cfg.plan_budget_s
        deadline = time.monotonic() + budget
        try:
            worker = await pool.acquire(deadline - time.monotonic())
        except asyncio.TimeoutError:
            return _error(503, "service", f"no planning worker became free within the budget of {budget:g} s: "
                                          f"retry", headers={"Retry-After": str(max(1, math.ceil(budget / 2)))})
        job = pool.submit(worker, kind, data, budget_s=deadline - time.monotonic(),
                          kill_at=deadline + cfg.kill_grace_s)
        spent = (f"the {'plan' if kind == 'plan' else 'check'} exceeded the budget of {budget:g} s")
        budget_answer = _budget_plan if kind == "plan" else _budget_report
        try:
            result = await asyncio.wait_for(asyncio.shield(job.future),
                                            deadline - time.monotonic() + cfg.answer_grace_s)
        except asyncio.TimeoutError:
            job.abandoned = True
            return JSONResponse(budget_answer(spent))
        except WorkerLost as exc:
            if exc.why == "late":
                return JSONResponse(budget_answer(spent))
            if exc.why == "memory":
                return JSONResponse(budget_answer(str(exc)))
            return _error(503, "service", str(exc), headers={"Retry-After": "1"})
        except asyncio.CancelledError:
            job.abandoned = True
            raise
        if result.get("error"):
            return _error(422, "body", "invalid", errors=result["errors"])
        if "budget" in result:
            return JSONResponse(budget_answer(result["budget"]))
        if result.get("memory"):
            return JSONResponse(budget_answer("the worker ran out of memory"))
        if "internal" in result:
            return _error(500, "service", f"internal error: {result['internal']}")
        # the worker wrote the JSON text of the wire format: send it as it is (the
        # response_model still documents it in the OpenAPI schema) rather than validating
        # and encoding thousands of floats a second time in the server process
        return Response(content=result["text"], media_type="application/json")

    @app.get("/v1/health", response_model=M.Health)
    async def health():
        return {"status": "ok", "version": VERSION, **state["pool"].counts()}

    @app.get("/v1/robot", response_model=M.RobotInfo, responses={401: ERRORS[401]})
    async def robot():
        m = state["model"]
        return {"name": m.description.name, "joint_names": list(m.description.joint_names),
                "lower": m.lower.tolist(), "upper": m.upper.tolist(), "velocity": m.velocity.tolist(),
                "frames": list(m.frame_names), "tcp_frames": ["left_tcp", "right_tcp"]}

    @app.post("/v1/plan", response_model=M.Plan, responses=ERRORS, openapi_extra=PROPOSAL_BODY,
              summary="Plan a rotri-proposal/1 into a rotri-plan/1")
    async def plan(request: Request):
        data = await read_proposal(request)
        return data if isinstance(data, Response) else await run("plan", data)

    @app.post("/v1/check", response_model=M.Report, responses=ERRORS, openapi_extra=PROPOSAL_BODY,
              summary="Check a rotri-proposal/1: a rotri-report/1")
    async def check(request: Request):
        data = await read_proposal(request)
        return data if isinstance(data, Response) else await run("check", data)

    return app


def _decode(raw: bytes, max_steps: int) -> dict:
    return boundary.check_proposal_dict(boundary.decode_json(raw, "body"), max_steps, "body")


def serve(host: str = "127.0.0.1", port: int = 8000, cfg: ServiceConfig | None = None) -> None:
    """Run the service with uvicorn (blocking). SIGTERM and Ctrl-C end it and every worker."""
    import uvicorn  # optional extra (rotri-exec[service]); only serve() runs a server

    cfg = cfg or ServiceConfig()
    cfg.check_host(host)
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    # in-flight requests end within their budget (and the kill grace): wait that long for them
    uvicorn.run(create_app(cfg), host=host, port=port, log_level="warning",
                timeout_graceful_shutdown=math.ceil(cfg.plan_budget_s + cfg.kill_grace_s + 1))
