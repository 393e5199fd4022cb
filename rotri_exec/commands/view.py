"""``rotri-exec view FILE.json``: draw a plan or a proposal in meshcat.

Without ``--html`` it starts meshcat's server on 127.0.0.1, prints the page's URL and
keeps serving until Ctrl-C; with ``--html OUT.html`` it writes the self-contained static
page instead (no server), and ``--png`` adds a headless-Chromium screenshot of it.
Exit 0 when drawn (whatever the plan's status), 2 on bad input.
"""

from __future__ import annotations

import logging
import sys
import time

log = logging.getLogger(__name__)


def add_parser(sub):
    p = sub.add_parser(
        "view", help="show a plan or proposal in meshcat (live server, or --html for a static page)",
        description="Draw a rotri-plan/1 or rotri-proposal/1 file: the dual xArm6 and its collision "
                    "primitives, the scene, proposed and executed TCP paths, keyposes, the RoTri triangle, "
                    "colliding (red) and near-miss (orange) pairs with witness points, and playback.",
        epilog="examples:\n  rotri-exec view plan.json                      # serve, print the URL, Ctrl-C to stop\n"
               "  rotri-exec view plan.json --proposal prop.json --html plan.html\n"
               "  rotri-exec view prop.json --report report.json --html prop.html --png prop.png",
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("file", help="rotri-plan/1 or rotri-proposal/1 JSON file")
    p.add_argument("--html", metavar="OUT.html", help="write the static page instead of serving")
    p.add_argument("--png", metavar="OUT.png", help="with --html: also a headless-Chromium screenshot")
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
    from rotri_exec import formats
    from rotri_exec.exceptions import FormatVersionError

    r = formats.load_file(path)
    if not isinstance(r, dict) or r.get("format") != "rotri-report/1":
        raise FormatVersionError("report.format", "rotri-report/1", r.get("format") if isinstance(r, dict) else r)
    return r


def run(args) -> int:
    from rotri_exec.exceptions import InvalidInput
    from rotri_exec.model import DualArmModel
    from rotri_exec.viz import (
        close_viewer,
        export_html,
        load_document,
        offline_viewer,
        server_viewer,
        show_plan,
    )

    if args.png and not args.html:
        raise InvalidInput("--png", "needs --html (the screenshot is taken of the static page)")
    model = DualArmModel.load()
    view = load_document(args.file, model, args.proposal)
    if args.report:
        view.reports["after" if view.kind == "plan" else "before"] = _report(args.report)
    vis = offline_viewer() if args.html else server_viewer(args.zmq_url)
    try:
        drawn = show_plan(vis, model, view, step=args.step, collision=not args.no_collision,
                          playback=not args.no_playback, fps=args.fps)
        pairs = ", ".join(f"{h.a}/{h.b} ({h.kind}, step {h.step:g})" for h in drawn["pairs"]) or "none"
        head = f"{view.kind} with {view.N} steps" + (f", status {view.status}" if view.status else "")
        if args.html:
            export_html(vis, args.html)
            print(f"{head}; showing step {drawn['step']}; highlighted pairs: {pairs}")
            print(f"wrote {args.html}")
            if args.png:
                from rotri_exec.viz.browser import screenshot

                screenshot(args.html, args.png)
                print(f"wrote {args.png}")
            return 0
        print(f"{head}; showing step {drawn['step']}; highlighted pairs: {pairs}")
        print(f"meshcat: {vis.url()}  (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            print("stopped", file=sys.stderr)
        return 0
    finally:
        close_viewer(vis)
