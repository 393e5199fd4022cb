"""``rotri-exec serve``: the HTTP service (FastAPI + uvicorn).

Every argument is checked before anything starts (exit 2 with a one-line message): the
port, the worker count, the budget, the body limit, the config file (read and validated
here, so that no worker starts on a config that cannot load) and whether the port is free.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import sys

from rotri_exec.commands.plan import load_config


def _int_in(lo: int, hi: int | None, what: str):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer {what}, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            bound = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {v}")
        return v
    return parse


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and 0 < v <= 3600):
        raise argparse.ArgumentTypeError(f"must be in (0, 3600] s, got {text}")
    return v


def add_parser(sub):
    p = sub.add_parser("serve", help="serve /v1/plan, /v1/check, /v1/health, /v1/robot over HTTP",
                       description="HTTP service. Binds to 127.0.0.1 by default; binding elsewhere needs a "
                                   "bearer token (--token or the ROTRI_TOKEN environment variable). A request "
                                   "waits for a free planning worker within its budget (else 503 with "
                                   "Retry-After); a plan that outlasts the budget is answered 200 infeasible "
                                   "(reason_code budget_exceeded), and a worker still running 2 s past it is "
                                   "killed and replaced.",
                       epilog="examples:\n  rotri-exec serve --port 8000\n"
                              "  curl -X POST localhost:8000/v1/plan -H 'Content-Type: application/json' \\\n"
                              "       --data-binary @examples/proposal_tray_lift.json",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s)")
    p.add_argument("--port", type=_int_in(0, 65535, "port"), default=8000,
                   help="TCP port, 0 for any free one (default: %(default)s)")
    p.add_argument("--token", default=os.environ.get("ROTRI_TOKEN"),
                   help="bearer token required on every endpoint but /v1/health (default: $ROTRI_TOKEN, "
                        "else none)")
    p.add_argument("--workers", type=_int_in(1, 64, "worker count"), default=2,
                   help="planning processes (default: %(default)s)")
    p.add_argument("--budget", type=_seconds, default=None,
                   help="time budget per request, waiting for a worker included [s] "
                        "(default: the executor config's budget_s, 5)")
    p.add_argument("--max-steps", type=_int_in(1, None, "step count"), default=None,
                   help="longest accepted dense trajectory (default: the executor config's max_steps, 2000)")
    p.add_argument("--max-body", type=_int_in(1024, None, "byte count"), default=8 * 1024 * 1024,
                   help="largest request body [bytes] (default: %(default)s)")
    p.add_argument("--worker-memory", type=_int_in(256, None, "MiB"), default=4096,
                   help="a planning worker above this resident memory [MiB] is killed and replaced "
                        "(default: %(default)s)")
    p.add_argument("--config", help="executor config YAML (default: the built-in config)")
    return p


def _port_free(host: str, port: int) -> str | None:
    """None when ``host:port`` can be bound now, else why not."""
    if port == 0:
        return None
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        return f"cannot resolve --host {host}: {exc}"
    fam, _, _, _, addr = infos[0]
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            s.bind(addr)
        except OSError as exc:
            return f"cannot bind {host}:{port}: {exc.strerror or exc}"
    return None


def run(args) -> int:
    try:  # CLI start-up, and the optional service extra (fastapi, uvicorn)
        from rotri_exec.service.app import ServiceConfig, serve
    except ImportError as exc:
        print(f"rotri-exec serve needs the service extra (pip install 'rotri-exec[service]'): {exc}",
              file=sys.stderr)
        return 2
    executor_cfg = load_config(args.config)  # ConfigError (exit 2) on a missing or invalid file
    cfg = ServiceConfig(token=args.token, max_body_bytes=args.max_body,
                        max_steps=args.max_steps or executor_cfg.max_steps,
                        plan_budget_s=args.budget or executor_cfg.budget_s, workers=args.workers,
                        config_path=args.config, worker_memory_mb=args.worker_memory)
    try:
        cfg.check_host(args.host)
    except ValueError as exc:
        print(f"rotri-exec serve: error: {exc}", file=sys.stderr)
        return 2
    why = _port_free(args.host, args.port)
    if why:
        print(f"rotri-exec serve: error: --port: {why}", file=sys.stderr)
        return 2
    serve(args.host, args.port, cfg)
    return 0
