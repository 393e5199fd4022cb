"""Hostile input through the command line: exit 2 with a one-line message naming the field, no traceback.

``check``, ``plan`` and ``view`` read a proposal through the input boundary; ``check`` validates
the start like ``plan``; output paths are checked before any work; ``serve`` checks its own
arguments before starting anything.
"""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

from rotri_exec.cli import main

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "examples" / "proposal_tray_lift.json").read_text()
EXAMPLE = json.loads(TEXT)
IN_THE_TABLE = [1.2, 0.5, -1.0, 0.0, 1.0, 0.0]  # left gripper 5.7 cm into the table


def _file(tmp_path, name, content) -> str:
    p = tmp_path / name
    if isinstance(content, dict):
        content = json.dumps(content)
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(p)


def _with(fn):
    d = copy.deepcopy(EXAMPLE)
    fn(d)
    return d


HOSTILE = {
    "deep": ("[" * 100_000, "nested 100000 deep"),
    "utf8": (b'{"format": "rotri-proposal/1", "robot": "\xff"}', "UTF-8"),
    "digits": (TEXT.rstrip().rstrip("}") + ', "dt": ' + "7" * 5000 + "}", "dt: an integer of 5000 digits"),
    "dt_string": (_with(lambda d: d.update(dt="0.5")), "dt: "),
    "dt_bool": (_with(lambda d: d.update(dt=True)), "dt: "),
    "dt_huge": (_with(lambda d: d.update(dt=1e300)), "dt: "),
    "dt_overflow": (TEXT.rstrip().rstrip("}") + ', "dt": 1e400}', "dt: 1e400 is outside the range"),
    "dt_tiny": (_with(lambda d: d.update(dt=1e-9)), "dt: "),
    "q_string": (_with(lambda d: d["state"]["q"].__setitem__(0, "0.0")), "state.q[0]: "),
    "unknown_object": (_with(lambda d: d.update(object="cup")), "object: unknown object 'cup'"),
    "unknown_held": (_with(lambda d: d["scene"]["held"].update(left="cup")), "scene.held.left: unknown object"),
}
START = {
    "start_outside_limits": (_with(lambda d: d["state"]["q"].__setitem__(1, 3.0)), "state.q[1]: "),
    "start_in_collision": (_with(lambda d: d["state"]["q"].__setitem__(slice(0, 6), IN_THE_TABLE)),
                           "state.q: the start configuration is in collision"),
    "target_5m_away": (_with(lambda d: d["dense"]["left"]["pose"].__setitem__(5, [5.0, 0, 0.3, 1, 0, 0, 0])),
                       "dense.left.pose[5]: "),
    "too_many_steps": (_with(lambda d: [d["dense"][a].update(pose=[d["dense"][a]["pose"][0]] * 2001,
                                                             gripper=[1.0] * 2001) for a in ("left", "right")]
                             and None or d.pop("rotri") and d.pop("keyposes")),
                       "dense.left.pose: 2001 steps exceed the limit of 2000"),
}


def _run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("command", ["check", "plan"])
@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_proposals_exit_2_naming_the_field(tmp_path, capsys, command, case):
    content, words = HOSTILE[case]
    rc, out, err = _run(capsys, command, _file(tmp_path, "p.json", content))
    assert rc == 2, (case, out, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and words in lines[0], (case, err)
    assert "Traceback" not in err


@pytest.mark.parametrize("command", ["check", "plan"])
@pytest.mark.parametrize("case", sorted(START))
def test_check_validates_the_start_like_plan(tmp_path, capsys, command, case):
    content, words = START[case]
    rc, out, err = _run(capsys, command, _file(tmp_path, "p.json", content))
    assert rc == 2, (case, out, err)
    assert words in err and "joint_limits ok" not in out, (case, out, err)


def test_view_reads_a_proposal_through_the_boundary(tmp_path, capsys):
    for content, words in (HOSTILE["deep"], HOSTILE["dt_string"], HOSTILE["utf8"]):
        rc, _out, err = _run(capsys, "view", _file(tmp_path, "p.json", content), "--html", str(tmp_path / "v.html"))
        assert rc == 2 and words in err and "Traceback" not in err, err


def test_output_path_is_refused_before_planning(tmp_path, capsys):
    src = _file(tmp_path, "p.json", EXAMPLE)
    rc, out, err = _run(capsys, "plan", src, "-o", "/missing/dir/p.json")
    assert rc == 2 and "--out" in err and "/missing/dir" in err, err
    assert "plan" not in out  # nothing was planned (the planner prints its summary)
    rc, out, err = _run(capsys, "check", src, "-o", str(tmp_path))
    assert rc == 2 and "is a directory" in err


@pytest.mark.parametrize("args,words", [
    (["--workers", "0"], "--workers"),
    (["--workers", "two"], "--workers"),
    (["--budget", "0"], "--budget"),
    (["--budget", "-1"], "--budget"),
    (["--budget", "nan"], "--budget"),
    (["--port", "99999"], "--port"),
    (["--max-body", "-5"], "--max-body"),
    (["--max-steps", "0"], "--max-steps"),
])
def test_serve_refuses_bad_arguments(capsys, args, words):
    with pytest.raises(SystemExit) as info:
        main(["serve", *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_serve_refuses_a_missing_config_and_a_taken_port(capsys, tmp_path):
    rc, _out, err = _run(capsys, "serve", "--config", "/nonexistent.yaml")
    assert rc == 2 and "/nonexistent.yaml" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("budget_s: -1\n")
    rc, _out, err = _run(capsys, "serve", "--config", str(bad))
    assert rc == 2 and "budget_s" in err
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        rc, _out, err = _run(capsys, "serve", "--port", str(s.getsockname()[1]))
    assert rc == 2 and "--port" in err


def test_serve_help_shows_defaults_and_a_working_curl():
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "serve", "--help"], capture_output=True, text=True,
                       timeout=120, check=False)
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    assert "Content-Type: application/json" in text
    for default in ("(default: 127.0.0.1)", "(default: 8000)", "(default: 2)", "(default: 8388608)"):
        assert default in text, default
