"""``rotri-exec view FILE.json``: draw a plan or a proposal in meshcat.

Without ``--html`` or ``--png`` it starts meshcat's server on 127.0.0.1, prints the page's
URL and keeps serving until Ctrl-C. ``--html OUT.html`` writes the self-contained static
page instead (no server); ``--png OUT.png`` writes a headless-Chromium screenshot of that
page (of a temporary copy when ``--html`` is not given). Either alone or both together.
Exit 0 when drawn (whatever the plan's status), 2 on bad input or when the screenshot fails.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

from rotri_exec.exceptions import FormatVersionError
from rotri_exec.model import DualArmModel

log = logging.getLogger(__name__)


def add_parser(sub):
    p = sub.add_parser(
        "view", help="show a plan or proposal in meshcat (live server, or --html for a static page)",
        description="Draw a rotri-plan/1 or rotri-proposal/1 file: the dual xArm6 and its collision "
                    "primitives, the scene, proposed and executed TCP paths, keyposes, the RoTri triangle, "
                    "colliding (red) and near-miss (orange) pairs with witness points, and playback.",
        epilog="examples:\n  rotri-exec view plan.json                      # serve, print the URL, Ctrl-C to stop\n"
               "  rotri-exec view plan.json --proposal prop.json --html plan.html\n"
               "  rotri-exec view prop.json --report report.json --html prop.html --png prop.png\n"
               "  rotri-exec view plan.json --png plan.png                # screenshot only",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", help="rotri-plan/1 or rotri-proposal/1 JSON file")
    p.add_argument("--html", metavar="OUT.html", help="write the static page instead of serving")
    p.add_argument("--png", metavar="OUT.png", help="write a headless-Chromium screenshot of the static page "
                   "(alone or with --html; needs Chromium: `make system-deps`)")
    p.add_argument("--proposal", metavar="PROPOSAL.json", help="the proposal a plan was made from "
                   "(proposed paths, keyposes, scene, object)")
    p.add_argument("--report", metavar="REPORT.json", help="a rotri-report/1 to highlight on a proposal "
                   "(e.g. from `rotri-exec check`)")
    p.add_argument("--step", type=int, help="step to show, -1 the last (default: first reported collision, else the last)")
    p.add_argument("--no-collision", action="store_true", help="draw a skeleton instead of the collision primitives")
    p.add_argument("--no-playback", action="store_true", help="no animation")
    p.add_argument("--fps", type=float, default=30.0, help="animation keyframes per second (default 30)")
    p.add_argument("--zmq-url", help="draw into a running meshcat server instead of starting one")
    return p


def _report(path):
    from rotri_exec import formats  # CLI start-up: the boundary and the config stack

    r = formats.load_file(path)
    if not isinstance(r, dict) or r.get("format") != "rotri-report/1":
        raise FormatVersionError("report.format", "rotri-report/1", r.get("format") if isinstance(r, dict) else r)
    return r


def _pairs(hits) -> str:
    return ", ".join(f"{h.a}/{h.b} ({h.kind}, step {h.step:g})" for h in hits) or "none"


def summary(view, drawn: dict) -> str:
    """What was drawn: the document, the step shown, the highlighted pairs (the final report's),
    and, on a second line, the raw proposal's pairs where the page has them behind a toggle."""
    head = f"{view.kind} with {view.N} steps" + (f", status {view.status}" if view.status else "")
    line = f"{head}; showing step {drawn['step']}; highlighted pairs: {_pairs(drawn['pairs'])}"
    if "pairs_before" in drawn:
        where = (f"the page's {drawn['toggle']!r} control" if drawn.get("toggle")
                 else "meshcat's Scene panel: highlights/before")
        line += f"\nraw proposal's report (report_before, hidden; shown by {where}): {_pairs(drawn['pairs_before'])}"
    return line


def write_static(vis, html: str | None, png: str | None) -> None:
    """Write the static page to ``html`` and/or its screenshot to ``png`` (the page then goes to a
    temporary file when ``html`` is None)."""
    from rotri_exec.viz import export_html  # CLI start-up: meshcat and the drawing code

    if html:
        export_html(vis, html)
        print(f"wrote {html}")
    if not png:
        return
    from rotri_exec.viz.browser import screenshot  # CLI start-up

    with tempfile.TemporaryDirectory(prefix="rotri-view-") as tmp:
        page = html or export_html(vis, Path(tmp) / "page.html")
        screenshot(page, png)
    print(f"wrote {png}")


def run(args) -> int:
    # CLI start-up: the boundary, meshcat and the drawing code load when the command runs
    from rotri_exec.boundary import output_path
    from rotri_exec.viz import (
        close_viewer,
        load_document,
        offline_viewer,
        server_viewer,
        show_plan,
    )

    output_path(args.html, "--html")  # refused before anything is drawn
    output_path(args.png, "--png")
    model = DualArmModel.load()
    view = load_document(args.file, model, args.proposal)
    if args.report:
        view.reports["after" if view.kind == "plan" else "before"] = _report(args.report)
    static = bool(args.html or args.png)  # a page to write or to photograph: no server
    vis = offline_viewer() if static else server_viewer(args.zmq_url)
    try:
        drawn = show_plan(vis, model, view, step=args.step, collision=not args.no_collision,
                          playback=not args.no_playback, fps=args.fps)
        print(summary(view, drawn))
        if static:
            write_static(vis, args.html, args.png)
            return 0
        print(f"meshcat: {vis.url()}  (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            print("stopped", file=sys.stderr)
        return 0
    finally:
        close_viewer(vis)
