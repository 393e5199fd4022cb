"""Write the demo plan's page and its screenshot (the README image).

    .venv/bin/python -m rotri_exec.viz.screenshot --html out/demo/plan.html --png docs/demo_plan.png

Builds the known plan of :mod:`rotri_exec.viz.demo` (or reads ``--plan`` / ``--proposal``
files), draws it with :func:`rotri_exec.viz.show_plan`, exports the static page and
renders it with headless Chromium (:mod:`rotri_exec.viz.browser`).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from rotri_exec.exceptions import RotriError
from rotri_exec.model import DualArmModel
from rotri_exec.viz import (
    close_viewer,
    export_html,
    from_plan_dict,
    load_document,
    offline_viewer,
    show_plan,
)
from rotri_exec.viz.browser import screenshot
from rotri_exec.viz.demo import demo_plan, demo_proposal

log = logging.getLogger(__name__)


def demo_page(html: str | Path, plan: str | None = None, proposal: str | None = None, step: int | None = None):
    """Draw the demo plan (or the given files) and write the static page; returns show_plan's dict."""
    model = DualArmModel.load()
    if plan is None:
        view = from_plan_dict(demo_plan(model), model, demo_proposal(model))
    else:
        view = load_document(plan, model, proposal)
    vis = offline_viewer()
    try:
        drawn = show_plan(vis, model, view, step=step)
        export_html(vis, html)
    finally:
        close_viewer(vis)
    return drawn


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rotri_exec.viz.screenshot", description=__doc__.splitlines()[0])
    p.add_argument("--html", default="out/demo/plan.html", help="static page to write")
    p.add_argument("--png", default="docs/demo_plan.png", help="screenshot to write")
    p.add_argument("--plan", help="a rotri-plan/1 or rotri-proposal/1 file instead of the built-in demo plan")
    p.add_argument("--proposal", help="the proposal the plan was made from (proposed paths, keyposes)")
    p.add_argument("--step", type=int, help="step to show, -1 the last (default: first collision, else the last)")
    p.add_argument("--size", default="1280x800", help="WIDTHxHEIGHT in pixels")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
        drawn = demo_page(args.html, args.plan, args.proposal, args.step)
        screenshot(args.html, args.png, (w, h))
    except (RotriError, ValueError) as exc:
        print(f"screenshot: error: {exc}", file=sys.stderr)
        return 2
    print(f"step {drawn['step']}: {len(drawn['pairs'])} highlighted pair(s); wrote {args.html} and {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
