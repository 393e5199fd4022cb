"""The HTTP service: a real uvicorn server on a free localhost port, real HTTP requests."""

import copy
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from service_server import children

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = json.loads((ROOT / "examples" / "proposal_tray_lift.json").read_text())
TOKEN = "s3cret-test-token"
SERVER: dict = {}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = tempfile.TemporaryFile()  # not a pipe: a full pipe would block the server
    proc = subprocess.Popen([sys.executable, "-m", "rotri_exec.cli", "serve", "--port", str(port), "--workers", "2",
                             "--token", TOKEN, "--max-steps", "3000", "--max-body", str(4 * 1024 * 1024),
                             "--budget", "300"],
                            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    SERVER["pid"] = proc.pid
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 120
    while time.time() < deadline:
        if proc.poll() is not None:
            log.seek(0)
            raise RuntimeError("server died: " + log.read().decode())
        try:
            if httpx.get(url + "/v1/health", timeout=1.0).status_code == 200:
                break
        except httpx.HTTPError:
            time.sleep(0.3)
    else:
        proc.kill()
        raise RuntimeError("server did not start")
    yield url
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def post(url, path, body, token=TOKEN, **kw):
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return httpx.post(url + path, json=body, headers=headers, timeout=120, **kw)


@pytest.fixture(scope="module")
def api_plan():
    from rotri_exec.formats import proposal_from_dict
    from rotri_exec.pipeline import Executor

    return Executor().plan(proposal_from_dict(EXAMPLE)).to_dict()


def test_http_cli_and_python_api_give_the_same_plan(server, api_plan, tmp_path):
    r = post(server, "/v1/plan", EXAMPLE)
    assert r.status_code == 200, r.text
    http_plan = r.json()
    src = tmp_path / "p.json"
    src.write_text(json.dumps(EXAMPLE))
    out = tmp_path / "plan.json"
    cli = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "plan", str(src), "-o", str(out)], cwd=ROOT,
                         capture_output=True, text=True)
    assert cli.returncode == (0 if api_plan["status"] != "infeasible" else 1), cli.stderr
    cli_plan = json.loads(out.read_text())
    for other in (http_plan, cli_plan):
        assert other["status"] == api_plan["status"]
        np.testing.assert_allclose(np.array(other["q"]), np.array(api_plan["q"]), atol=1e-9)
        np.testing.assert_allclose(np.array(other["t"]), np.array(api_plan["t"]), atol=1e-12)
        assert other["report_before"]["feasible"] == api_plan["report_before"]["feasible"]


def test_health_and_robot(server):
    h = httpx.get(server + "/v1/health").json()
    assert h["status"] == "ok"
    r = httpx.get(server + "/v1/robot", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    assert r["joint_names"][0] == "left_joint1" and len(r["lower"]) == 12
    assert "right_tcp" in r["frames"]


def test_token_is_required(server):
    assert post(server, "/v1/plan", EXAMPLE, token=None).status_code == 401
    assert post(server, "/v1/check", EXAMPLE, token="wrong").status_code == 401
    assert httpx.get(server + "/v1/robot").status_code == 401


def _mutations():
    def m(fn):
        d = copy.deepcopy(EXAMPLE)
        fn(d)
        return d
    pose = EXAMPLE["dense"]["left"]["pose"]
    return {
        "format": (m(lambda d: d.update(format="rotri-proposal/9")), "format"),
        "missing_state": (m(lambda d: d.pop("state")), "state"),
        "missing_q": (m(lambda d: d["state"].pop("q")), "state.q"),
        "short_q": (m(lambda d: d["state"].update(q=[0.0] * 11)), "state.q"),
        "pose_shape": (m(lambda d: d["dense"]["left"]["pose"].__setitem__(0, pose[0][:6])), "dense.left.pose[0]"),
        "length_mismatch": (m(lambda d: d["dense"]["right"].update(pose=d["dense"]["right"]["pose"][:-1])), "dense"),
        "zero_quat": (m(lambda d: d["dense"]["left"]["pose"].__setitem__(3, pose[3][:3] + [0, 0, 0, 0])),
                      "dense.left.pose"),
        "non_unit_quat": (m(lambda d: d["dense"]["left"]["pose"].__setitem__(3, pose[3][:3] + [0, 0, 0, 2.0])),
                          "dense.left.pose"),
        "gripper_range": (m(lambda d: d["dense"]["left"]["gripper"].__setitem__(0, 1.5)), "dense.left.gripper[0]"),
        "unknown_object": (m(lambda d: d.update(object="cup")), "object"),
        "start_outside_limits": (m(lambda d: d["state"]["q"].__setitem__(1, 3.0)), "state.q"),
        "empty": (m(lambda d: [d["dense"][a].update(pose=[], gripper=[]) for a in ("left", "right")]), "dense"),
        "far_keypose": (m(lambda d: d["keyposes"]["left"]["pose"].__setitem__(0, [3.0, 0, 0, 0, 0, 0, 1])),
                        "keyposes.left.pose"),
    }


@pytest.mark.parametrize("name", sorted(_mutations()))
def test_bad_input_is_422_naming_the_field(server, name):
    body, field = _mutations()[name]
    r = post(server, "/v1/plan", body)
    assert r.status_code == 422, (name, r.status_code, r.text[:300])
    fields = " ".join(d.get("field", "") + " " + d.get("msg", "") for d in r.json()["detail"])
    assert field in fields, (name, fields)


def test_malformed_json_and_nan(server):
    h = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    assert httpx.post(server + "/v1/plan", content=b'{"format": ', headers=h).status_code == 422
    text = json.dumps(EXAMPLE).replace("0.1,", "NaN,", 1)
    assert httpx.post(server + "/v1/plan", content=text.encode(), headers=h).status_code == 422


def test_body_too_large_and_too_long(server):
    d = copy.deepcopy(EXAMPLE)
    n = 5000
    for a in ("left", "right"):
        d["dense"][a]["pose"] = [d["dense"][a]["pose"][0]] * n
        d["dense"][a]["gripper"] = [1.0] * n
    d.pop("rotri")
    d.pop("keyposes")
    r = post(server, "/v1/plan", d)
    assert r.status_code in (413, 422)
    if r.status_code == 422:
        assert "dense" in r.text


def test_health_answers_while_a_slow_plan_runs(server):
    d = copy.deepcopy(EXAMPLE)
    d.pop("rotri")
    d.pop("keyposes")
    for a in ("left", "right"):  # a long proposal: the approach and its reverse, 1500 steps
        there = d["dense"][a]["pose"][:30]
        d["dense"][a]["pose"] = (there + there[::-1]) * 25
        d["dense"][a]["gripper"] = [1.0] * 1500
    done = threading.Event()

    def slow():
        post(server, "/v1/plan", d)
        done.set()

    th = threading.Thread(target=slow)
    th.start()
    answered_while_busy = 0
    deadline = time.time() + 120
    while not done.is_set() and time.time() < deadline:
        r = httpx.get(server + "/v1/health", timeout=5)
        assert r.status_code == 200
        if r.json()["busy"] >= 1 and not done.is_set():
            answered_while_busy += 1  # answered while the plan was being computed
        time.sleep(0.02)
    th.join()
    assert answered_while_busy >= 1


json_values = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=False, allow_infinity=False)
                           | st.integers() | st.text(max_size=5),
                           lambda ch: st.lists(ch, max_size=3) | st.dictionaries(st.text(max_size=5), ch, max_size=3),
                           max_leaves=8)


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(path=st.sampled_from([("state",), ("state", "q"), ("dense",), ("dense", "left"), ("dense", "left", "pose"),
                             ("dense", "right", "gripper"), ("dt",), ("keyposes",), ("keyposes", "index"),
                             ("scene",), ("scene", "objects"), ("scene", "held"), ("object",), ("rotri",)]),
       value=json_values)
def test_random_mutations_never_give_500(server, path, value):
    d = copy.deepcopy(EXAMPLE)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    r = post(server, "/v1/check", d)
    assert r.status_code in (200, 422), r.text[:300]


def test_binding_elsewhere_needs_a_token():
    env = {k: v for k, v in os.environ.items() if k != "ROTRI_TOKEN"}
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "serve", "--host", "0.0.0.0", "--port", "0"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "token" in (r.stdout + r.stderr)


def test_dead_workers_are_replaced(server):
    """Every planning process killed (as the kernel's OOM killer would): requests meanwhile get
    200 or 503 with Retry-After (never another 5xx), the pool starts new processes, and checks
    answer 200 again."""
    if not Path("/proc").exists():
        pytest.skip("needs /proc to find the worker processes")
    workers = [p for p in children(SERVER["pid"])
               if "resource_tracker" not in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")]
    assert workers, "no planning workers found"
    for p in workers:
        os.kill(p, signal.SIGKILL)
    time.sleep(0.5)
    deadline = time.time() + 180
    codes = []
    while time.time() < deadline:
        r = post(server, "/v1/check", EXAMPLE)
        codes.append(r.status_code)
        assert r.status_code in (200, 503), r.text[:300]
        if r.status_code == 503:
            assert r.headers.get("retry-after") and "restarted" in r.text
        else:
            assert r.json()["format"] == "rotri-report/1"
            break
        time.sleep(0.5)
    assert codes[-1] == 200, codes
    h = httpx.get(server + "/v1/health").json()
    assert h["restarts"] >= len(workers)
    assert not set(workers) & set(children(SERVER["pid"])), "a killed worker is still listed as a child"
