"""viz in a real browser: headless Chromium renders the exported demo page.

Three pages with the same camera: the demo plan (A), the same scene and robot at the
same step without overlays (B), and an empty scene (C). Pixels are compared at places
projected from the world with the camera model: the robot is where B differs from C,
the paths are where A differs from B, and red appears in A (only) around the
highlighted collision's witness points. Chromium is installed by the Makefile
(`make system-deps`, run by `make test`); the test is skipped only where no Chromium exists.
"""

import matplotlib.image as mpimg
import numpy as np
import pytest

from rotri_exec.ik import tcp_poses
from rotri_exec.state import RobotState
from rotri_exec.viz import (
    export_html,
    from_plan_dict,
    offline_viewer,
    show_plan,
    show_robot,
    show_scene,
)
from rotri_exec.viz.browser import find_chromium, screenshot
from rotri_exec.viz.demo import demo_plan, demo_proposal
from rotri_exec.viz.draw import hide_helpers, project, set_camera

pytestmark = pytest.mark.skipif(find_chromium() is None, reason=(
    "no Chromium on this machine (Debian: `apt-get install chromium`, or `make system-deps` as root; "
    "or set ROTRI_CHROMIUM to its path)"))

SIZE = (960, 600)


def is_red(img: np.ndarray) -> np.ndarray:
    return (img[..., 0] > 0.8) & (img[..., 1] < 0.25) & (img[..., 2] < 0.25)


def patch_diff(a: np.ndarray, b: np.ndarray, uv: np.ndarray, r: int = 2) -> float:
    """Largest colour difference in a (2r+1)^2 patch around pixel uv (column, row)."""
    c, w = round(uv[0]), round(uv[1])
    return float(np.abs(a[w - r:w + r + 1, c - r:c + r + 1, :3] - b[w - r:w + r + 1, c - r:c + r + 1, :3]).max())


@pytest.fixture(scope="module")
def shots(tmp_path_factory, dual_model):
    d = tmp_path_factory.mktemp("browser")
    plan = demo_plan(dual_model)
    view = from_plan_dict(plan, dual_model, demo_proposal(dual_model))
    step = plan["report_after"]["checks"][0]["where"]["step"]
    pages = {}
    vis = offline_viewer()
    show_plan(vis, dual_model, view)  # A
    pages["A"] = export_html(vis, d / "a.html")
    vis = offline_viewer()  # B: scene + robot only
    hide_helpers(vis)
    set_camera(vis)
    show_scene(vis, dual_model, view.scene)
    show_robot(vis, dual_model, view.q[step])
    pages["B"] = export_html(vis, d / "b.html")
    vis = offline_viewer()  # C: nothing
    hide_helpers(vis)
    set_camera(vis)
    pages["C"] = export_html(vis, d / "c.html")
    imgs = {k: mpimg.imread(screenshot(p, d / f"{k}.png", SIZE))[..., :3] for k, p in pages.items()}
    return plan, view, step, imgs, d


def test_screenshot_has_the_window_size(shots):
    *_, imgs, _ = shots
    for img in imgs.values():
        assert img.shape[:2] == (SIZE[1], SIZE[0])


def test_robot_is_drawn_where_the_camera_sees_it(shots, dual_model):
    _plan, view, step, imgs, _ = shots
    st = RobotState(dual_model, view.q[step])
    names = [g.name for g in dual_model.geom_model.geometryObjects]
    pts = [st.geom_data.oMg[names.index(n)].translation
           for n in ("left_link2_capsule0", "right_link2_capsule0", "left_link3_capsule1", "right_link3_capsule1")]
    uv = project(np.array(pts), SIZE)
    assert np.all((uv > 10) & (uv < np.array(SIZE) - 10))
    for p in uv:
        assert patch_diff(imgs["B"], imgs["C"], p) > 0.08, f"nothing drawn at {p}"
    # away from everything (top-left corner: sky) B equals the empty page
    assert patch_diff(imgs["B"], imgs["C"], np.array([20, 20])) < 0.02


def test_paths_are_drawn(shots, dual_model):
    _plan, view, _step, imgs, _ = shots
    tcp = tcp_poses(dual_model, view.q)
    # the executed/proposed paths before the arms converge (not hidden behind the grippers)
    hits = total = 0
    for arm in (0, 1):
        for i in range(5, 30, 3):
            total += 1
            hits += patch_diff(imgs["A"], imgs["B"], project(tcp[i, arm, :3], SIZE)[0]) > 0.08
    assert hits >= 0.7 * total, f"paths visible at {hits}/{total} sampled points"


def test_collision_is_red_around_its_witness_points_and_nowhere_else(shots):
    plan, _view, _step, imgs, _ = shots
    red_a, red_b = is_red(imgs["A"]), is_red(imgs["B"])
    assert red_b.sum() == 0  # nothing else in the palette reads as red
    assert red_a.sum() > 200
    w = np.array(plan["report_after"]["checks"][0]["where"]["witness"]).mean(axis=0)
    uv = project(w, SIZE)[0]
    rows, cols = np.nonzero(red_a)
    dist = np.hypot(cols - uv[0], rows - uv[1])
    assert np.median(dist) < 60, f"red pixels centred {np.median(dist):.0f} px from the collision"
    # and the near miss is orange
    orange = (imgs["A"][..., 0] > 0.85) & (np.abs(imgs["A"][..., 1] - 0.55) < 0.12) & (imgs["A"][..., 2] < 0.15)
    assert orange.sum() > 20


@pytest.mark.slow
def test_playback_and_step_slider_in_the_browser(tmp_path, dual_model):
    """A page that plays its 1.2 s animation on load shows, after 5 s of virtual time, what
    the static page of the last step shows; so does a page drawn at step 0 whose "step"
    slider is set to the last step (by a script injected into a copy of the page)."""
    from rotri_exec.viz import animate

    view = from_plan_dict(demo_plan(dual_model), dual_model, demo_proposal(dual_model))
    last = view.N - 1
    pages = {}
    for name, step, play in (("play", 0, True), ("slider", 0, False), ("first", 0, False), ("last", -1, False)):
        vis = offline_viewer()
        show_plan(vis, dual_model, view, step=step, playback=name == "slider")
        if play:
            animate(vis, dual_model, view, view.scene, rotri_object="tray", play=True)
        html = export_html(vis, tmp_path / f"{name}.html")
        if name == "slider":
            html.write_text(html.read_text().replace(
                "</body>", f"<script>setTimeout(() => viewer.gui_controllers['step'].setValue({last}), 1500);"
                           "</script></body>"))
        pages[name] = mpimg.imread(screenshot(html, tmp_path / f"{name}.png", (640, 400), budget_ms=5000))[..., :3]
    ends = np.abs(pages["first"] - pages["last"]).mean()
    assert ends > 0.005  # the two ends look different
    assert np.abs(pages["play"] - pages["last"]).mean() < 0.1 * ends
    assert np.abs(pages["slider"] - pages["last"]).mean() < 0.1 * ends
