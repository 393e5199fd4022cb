"""``rotri-exec audit PATH... --out REPORT_DIR``: offline feasibility audit of episodes and proposals.

PATHs are directories of ``rotri-episode/1`` HDF5 files, single HDF5 files, or JSON-lines
files of ``rotri-proposal/1`` records. Writes ``results.jsonl`` (resumable),
``report.json``, ``report.html`` and PNG plots into REPORT_DIR and prints a one-screen
summary. Exit 0 when every episode passed, 1 when any failed or was unreadable, 2 on bad
input (a path that does not exist, a bad option).
"""

from __future__ import annotations

import argparse
import os

from rotri_exec.exceptions import ConfigError


def add_parser(sub):
    p = sub.add_parser("audit", help="audit datasets / policy outputs for collisions, limits and RoTri drift",
                       description=__doc__.split("\n\n")[0],
                       epilog="examples:\n  rotri-exec audit data/lift_tray --out reports/lift_tray --workers 2\n"
                              "  rotri-exec audit proposals.jsonl --out reports/policy --plan\n"
                              "  rotri-exec audit data/ --out reports/all --ray local",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", metavar="PATH", help="episode directory, .h5 file, or proposals .jsonl")
    p.add_argument("--out", required=True, metavar="REPORT_DIR", help="report folder (resumed if it exists)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: all cores); with --ray: number of Ray actors")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run on a Ray cluster at ADDRESS ('auto', 'host:port', or 'local' to start one)")
    p.add_argument("--plan", action="store_true", help="also run the full executor and report what it changes")
    p.add_argument("--plan-timeout", type=float, default=60.0, help="longest executor run per episode [s]")
    p.add_argument("--restart", action="store_true", help="discard earlier results in REPORT_DIR")
    p.add_argument("--resolution", type=float, default=None, help="swept collision resolution [m] (default 0.005)")
    p.add_argument("--margin", type=float, default=None, help="near-miss distance [m] (default 0.01)")
    p.add_argument("--start-contact-depth", type=float, default=0.0,
                   help="excuse a contact at an episode's first step down to this depth [m], as the executor "
                        "does for its measured start (default 0: every step is judged alike)")
    p.add_argument("--accel-planned", type=float, default=10.0, help="planned joint acceleration [rad/s^2]")
    p.add_argument("--accel-limit", type=float, default=20.0, help="hard joint acceleration [rad/s^2] (SDK)")
    p.add_argument("--worst", type=int, default=5, help="episodes that get a plot over time")
    p.add_argument("--no-meshcat", action="store_true", help="no meshcat pages for the worst episodes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args) -> int:
    # CLI start-up: the checker, the executor and matplotlib load when the command runs
    from rotri_exec.audit import AuditConfig, AuditRunner
    from rotri_exec.audit.episode import audit_check_config
    from rotri_exec.audit.report import build_report

    check_kw = {k: v for k, v in (("swept_resolution", args.resolution), ("near_miss_distance", args.margin)) if v is not None}
    checks = audit_check_config(start_contact_depth=args.start_contact_depth, **check_kw)
    config = AuditConfig(checks=checks, accel_planned=args.accel_planned, accel_limit=args.accel_limit,
                         plan=args.plan, plan_timeout_s=args.plan_timeout)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"`--workers` must be >= 1. Got {workers}")
    runner = AuditRunner(config, workers=workers, ray_address=args.ray, progress=not args.no_progress)
    stats = runner.run(args.paths, args.out, restart=args.restart)
    summary, text = build_report(args.out, worst_k=args.worst, stats=stats, meshcat=not args.no_meshcat)
    print(text)
    print(f"  this run: {stats.audited} audited, {stats.resumed} resumed, {stats.wall_s:.1f} s "
          f"({stats.episodes_per_s:.1f} episodes/s, {stats.backend}, {stats.workers} worker(s))")
    ok = summary.by_status.get("passed", 0) == summary.total
    return 0 if ok else 1
