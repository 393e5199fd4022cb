"""``rotri-exec serve``: the HTTP service (FastAPI + uvicorn)."""

from __future__ import annotations

import os


def add_parser(sub):
    p = sub.add_parser("serve", help="serve /v1/plan, /v1/check, /v1/health, /v1/robot over HTTP",
                       description="HTTP service. Binds to 127.0.0.1 by default; binding elsewhere needs a "
                                   "bearer token (--token or the ROTRI_TOKEN environment variable).",
                       epilog="examples:\n  rotri-exec serve --port 8000\n"
                              "  curl -X POST localhost:8000/v1/plan -d @examples/proposal_tray_lift.json",
                       formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--token", default=os.environ.get("ROTRI_TOKEN"), help="bearer token (default $ROTRI_TOKEN)")
    p.add_argument("--workers", type=int, default=2, help="planning processes")
    p.add_argument("--budget", type=float, default=10.0, help="planning time budget per request [s]")
    p.add_argument("--max-steps", type=int, default=2000, help="longest accepted dense trajectory")
    p.add_argument("--max-body", type=int, default=8 * 1024 * 1024, help="largest request body [bytes]")
    p.add_argument("--config", help="executor config YAML")
    return p


def run(args) -> int:
    try:
        from rotri_exec.service.app import ServiceConfig, serve
    except ImportError as exc:
        print(f"rotri-exec serve needs the service extra (pip install 'rotri-exec[service]'): {exc}")
        return 2
    cfg = ServiceConfig(token=args.token, max_body_bytes=args.max_body, max_steps=args.max_steps,
                        plan_budget_s=args.budget, workers=args.workers, config_path=args.config)
    try:
        serve(args.host, args.port, cfg)
    except ValueError as exc:
        print(f"rotri-exec serve: error: {exc}")
        return 2
    return 0
