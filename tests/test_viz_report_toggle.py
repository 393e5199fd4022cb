"""The page of a plan shows its final report; the raw proposal's report is behind a checkbox.

A projected plan (its own report clean but for a near miss) made from the demo proposal,
whose report (``report_before``) has the grippers colliding: the scene data says the final
report is drawn visible and the raw one hidden, with a checkbox whose callback swaps them;
headless Chromium shows no red on the page as loaded and red once the box is checked.
"""

import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from rotri_exec.viz import (
    close_viewer,
    export_html,
    from_plan_dict,
    html_nodes,
    offline_viewer,
    pairs_from_report,
    server_viewer,
    show_plan,
)
from rotri_exec.viz.browser import find_chromium, screenshot
from rotri_exec.viz.demo import demo_plan, demo_proposal
from rotri_exec.viz.draw import BEFORE_TOGGLE
from rotri_exec.viz.viewer import html_commands


def _visible(node: dict) -> bool:
    """A node's last ``visible`` property (meshcat's default: visible)."""
    vals = [p["value"] for p in node["properties"] if p.get("property") == "visible"]
    return vals[-1] if vals else True


@pytest.fixture(scope="module")
def projected(dual_model):
    """(plan dict, proposal): a clean 0.3 m gap plan (a near miss within 0.2 m) whose
    report_before is the colliding 0.08 m demo proposal's."""
    raw = demo_plan(dual_model)
    plan = demo_plan(dual_model, gap=0.3, margin=0.2)
    assert plan["report_after"]["feasible"] and plan["report_after"]["near_misses"]
    assert not raw["report_after"]["feasible"]
    return dict(plan, status="projected", report_before=raw["report_after"]), demo_proposal(dual_model)


@pytest.fixture(scope="module")
def page(dual_model, projected, tmp_path_factory):
    plan, proposal = projected
    vis = offline_viewer()
    drawn = show_plan(vis, dual_model, from_plan_dict(plan, dual_model, proposal))
    html = export_html(vis, tmp_path_factory.mktemp("toggle") / "plan.html")
    return drawn, html


def test_default_highlights_are_the_final_report(projected, page):
    plan, _ = projected
    drawn, html = page
    after = {h.key for h in pairs_from_report(plan["report_after"])}
    before = {h.key for h in pairs_from_report(plan["report_before"])}
    assert after and before and not after & before
    assert {h.key for h in drawn["pairs"]} == after
    assert {h.key for h in drawn["pairs_before"]} == before
    nodes = html_nodes(html.read_text())
    for k in after:
        assert _visible(nodes[f"/meshcat/highlights/{k}"]) and f"/meshcat/highlights/{k}/a" in nodes
    assert not _visible(nodes["/meshcat/highlights/before"])
    for k in before:
        assert f"/meshcat/highlights/before/{k}/a" in nodes  # drawn, under the hidden group


def test_the_checkbox_swaps_the_final_report_for_the_raw_one(projected, page):
    plan, _ = projected
    drawn, html = page
    assert drawn["toggle"] == BEFORE_TOGGLE
    controls = [c for c in html_commands(html.read_text()) if c["type"] == "set_control"]
    box = next(c for c in controls if c["name"] == BEFORE_TOGGLE)
    assert box["value"] is False and "min" not in box  # an unchecked checkbox, not a slider
    js = box["callback"]
    assert js.startswith("(raw) =>")
    root = json.loads(js.split("const root = ")[1].split(";")[0])
    assert root == ["meshcat", "highlights"]
    assert "[...root, 'before'], 'visible', raw)" in js
    keys = json.loads(js.split("for (const k of ")[1].split(")")[0])
    assert set(keys) == {h.key for h in pairs_from_report(plan["report_after"])}
    assert "[...root, k], 'visible', !raw)" in js


def test_without_a_final_report_the_raw_report_is_shown_and_there_is_no_toggle(dual_model, projected):
    plan, proposal = projected
    vis = offline_viewer()
    drawn = show_plan(vis, dual_model, from_plan_dict(dict(plan, report_after=None), dual_model, proposal))
    assert "toggle" not in drawn and BEFORE_TOGGLE not in vis.window.controls
    before = {h.key for h in pairs_from_report(plan["report_before"])}
    assert {h.key for h in drawn["pairs"]} == before
    nodes = html_nodes(vis.window.get_scene())
    assert "/meshcat/highlights/before" not in nodes
    assert all(_visible(nodes[f"/meshcat/highlights/{k}"]) for k in before)


def test_a_live_server_hides_the_raw_report_too(dual_model, projected):
    plan, proposal = projected
    vis = server_viewer()
    try:
        drawn = show_plan(vis, dual_model, from_plan_dict(plan, dual_model, proposal), playback=False)
        served = html_nodes(vis.static_html())
    finally:
        close_viewer(vis)
    assert drawn["toggle"] is None  # the server forwards no GUI controls
    assert not _visible(served["/meshcat/highlights/before"])


def _is_red(img: np.ndarray) -> np.ndarray:
    return (img[..., 0] > 0.8) & (img[..., 1] < 0.25) & (img[..., 2] < 0.25)


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium on this machine (`make system-deps` as root)")
def test_in_the_browser_red_appears_only_when_the_box_is_checked(page, tmp_path):
    _drawn, html = page
    checked = tmp_path / "checked.html"
    checked.write_text(html.read_text().replace(
        "</body>", f"<script>setTimeout(() => viewer.gui_controllers[{json.dumps(BEFORE_TOGGLE)}].setValue(true), "
                   "1000);</script></body>"))
    size = (640, 400)
    shown = mpimg.imread(screenshot(html, tmp_path / "default.png", size))[..., :3]
    raw = mpimg.imread(screenshot(checked, tmp_path / "checked.png", size))[..., :3]
    assert _is_red(shown).sum() == 0  # the plan drawn collides nowhere
    assert _is_red(raw).sum() > 50  # the raw proposal's colliding grippers
