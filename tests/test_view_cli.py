"""``rotri-exec view``: ``--html`` and ``--png`` each on their own and together (real subprocess,
real headless Chromium for the screenshots)."""

import os
import subprocess
import sys

import matplotlib.image as mpimg
import pytest

from rotri_exec import formats
from rotri_exec.viz import html_nodes
from rotri_exec.viz.browser import find_chromium
from rotri_exec.viz.demo import demo_plan, demo_proposal
from rotri_exec.viz.draw import BEFORE_TOGGLE

needs_chromium = pytest.mark.skipif(find_chromium() is None,
                                    reason="no Chromium on this machine (`make system-deps` as root)")


@pytest.fixture(scope="module")
def files(dual_model, tmp_path_factory):
    """A projected plan (clean) whose report_before is the colliding demo proposal's, and that proposal."""
    d = tmp_path_factory.mktemp("view")
    plan = dict(demo_plan(dual_model, gap=0.3), status="projected",
                report_before=demo_plan(dual_model)["report_after"])
    pf, qf = d / "plan.json", d / "proposal.json"
    pf.write_text(formats.dumps(plan))
    qf.write_text(formats.dumps(formats.proposal_to_dict(demo_proposal(dual_model))))
    return pf, qf


def view(*args, env=None):
    return subprocess.run([sys.executable, "-m", "rotri_exec.cli", "view", *map(str, args)],
                          capture_output=True, text=True, timeout=300, check=False, env=env)


def test_html_alone_writes_the_page_and_names_the_hidden_raw_report(files, tmp_path):
    pf, qf = files
    r = view(pf, "--proposal", qf, "--html", tmp_path / "p.html")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.html"]
    assert "/meshcat/robot/left_link3_capsule1" in html_nodes((tmp_path / "p.html").read_text())
    first, second = r.stdout.splitlines()[:2]
    assert "status projected" in first and "highlighted pairs: none" in first
    assert "raw proposal's report" in second and BEFORE_TOGGLE in second and "collision" in second


@needs_chromium
def test_png_alone_writes_only_the_screenshot(files, tmp_path):
    pf, qf = files
    r = view(pf, "--proposal", qf, "--png", tmp_path / "p.png")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]  # no page left behind
    assert mpimg.imread(tmp_path / "p.png").shape[:2] == (800, 1280)
    assert f"wrote {tmp_path / 'p.png'}" in r.stdout


@needs_chromium
def test_html_and_png_together(files, tmp_path):
    pf, _ = files
    (tmp_path / "shots").mkdir()  # output folders must exist (every output path is checked before work)
    r = view(pf, "--html", tmp_path / "p.html", "--png", tmp_path / "shots" / "p.png", "--no-playback")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "p.html").is_file() and (tmp_path / "shots" / "p.png").is_file()
    assert mpimg.imread(tmp_path / "shots" / "p.png").shape[:2] == (800, 1280)


def test_png_without_a_browser_is_a_bad_input_naming_chromium(files, tmp_path):
    pf, _ = files
    env = dict(os.environ, ROTRI_CHROMIUM=str(tmp_path / "no-such-chromium"))
    r = view(pf, "--png", tmp_path / "p.png", env=env)
    assert r.returncode == 2
    assert "Chromium" in r.stderr and not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("flag", ["--html", "--png"])
def test_an_unwritable_output_is_refused_before_anything_is_drawn(files, tmp_path, flag):
    plan, _ = files
    out = tmp_path / "missing" / ("page.html" if flag == "--html" else "shot.png")
    r = view(plan, flag, out)
    assert r.returncode == 2 and flag in r.stderr and "does not exist" in r.stderr, r.stderr
    assert "drew" not in r.stdout and not out.parent.exists()
