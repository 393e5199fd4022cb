"""Hostile requests against a real uvicorn server on 127.0.0.1: a clean 4xx naming the field, the
token before the body, the body limit on streamed bytes, a spent budget answered 200 (or 503
with Retry-After), and no planning process left after SIGTERM or Ctrl-C."""

import copy
import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

from service_server import alive as _alive
from service_server import children as _children
from service_server import free_port as _free_port
from service_server import start_cli_server
from service_server import wait_health as _wait_health
from service_server import workers_of as _workers_of

from rotri_exec import hostile

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "examples" / "proposal_tray_lift.json").read_text()
EXAMPLE = json.loads(TEXT)
TOKEN = "hostile-test-token"
LIMIT = 1024 * 1024
JSON = {"Content-Type": "application/json"}


@pytest.fixture(scope="module")
def server():
    proc, url, port, _log = start_cli_server("--workers", "1", "--token", TOKEN, "--max-body", str(LIMIT),
                                            "--budget", "60")
    yield url, port
    proc.terminate()
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()


def post(url, path, content, token=TOKEN, headers=JSON, **kw):
    h = dict(headers or {})
    if token:
        h["Authorization"] = f"Bearer {token}"
    if not isinstance(content, (bytes, str)):
        content = json.dumps(content)
    return httpx.post(url + path, content=content, headers=h, timeout=120, **kw)


def _with(fn):
    d = copy.deepcopy(EXAMPLE)
    fn(d)
    return d


HOSTILE = {
    "deep": ("[" * 100_000, "body", "nested"),
    "utf8": (b'{"format": "rotri-proposal/1", "robot": "\xff"}', "body", "UTF-8"),
    "digits": (TEXT.rstrip().rstrip("}") + ', "dt": ' + "7" * 5000 + "}", "dt", "5000 digits"),
    "dt_string": (_with(lambda d: d.update(dt="0.5")), "dt", "a string"),
    "dt_bool": (_with(lambda d: d.update(dt=True)), "dt", "a boolean"),
    "dt_huge": (_with(lambda d: d.update(dt=1e300)), "dt", "less than or equal to 10"),
    "dt_overflow": (TEXT.rstrip().rstrip("}") + ', "dt": 1e400}', "dt", "range of a double"),
    "dt_tiny": (_with(lambda d: d.update(dt=1e-9)), "dt", "greater than or equal"),
    "nan": (TEXT.replace("0.1,", "NaN,", 1), None, "NaN"),
    "array": ("[1, 2, 3]", "body", "Content-Type: application/json"),
    "unknown_object": (_with(lambda d: d.update(object="cup")), "object", "unknown object"),
    "unknown_held": (_with(lambda d: d["scene"]["held"].update(left="cup")), "scene.held.left", "unknown object"),
    "start_in_collision": (_with(lambda d: d["state"]["q"].__setitem__(slice(0, 6), [1.2, 0.5, -1.0, 0, 1.0, 0])),
                           "state.q", "in collision"),
    "target_5m_away": (_with(lambda d: d["dense"]["left"]["pose"].__setitem__(5, [5.0, 0, 0.3, 1, 0, 0, 0])),
                       "dense.left.pose[5]", "outside the workspace"),
}


@pytest.mark.parametrize("endpoint", ["/v1/plan", "/v1/check"])
@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_bodies_are_422_naming_the_field(server, endpoint, case):
    url, _ = server
    body, field, words = HOSTILE[case]
    r = post(url, endpoint, body)
    assert r.status_code == 422, (case, r.status_code, r.text[:300])
    detail = r.json()["detail"]
    if field is not None:
        assert detail[0]["field"] == field, (case, detail)
    assert words in detail[0]["msg"], (case, detail)


def test_a_body_without_json_content_type_says_what_to_send(server):
    url, _ = server
    r = post(url, "/v1/plan", TEXT, headers={"Content-Type": "application/x-www-form-urlencoded"})
    assert r.status_code == 422
    msg = r.json()["detail"][0]["msg"]
    assert "JSON object" in msg and "Content-Type: application/json" in msg


def _raw(port, head: bytes, body_chunks=(), read_timeout=30.0) -> bytes:
    """Send a request's head and some body bytes, never the rest; return what the server answers."""
    with socket.create_connection(("127.0.0.1", port), timeout=read_timeout) as s:
        s.sendall(head)
        try:
            for c in body_chunks:
                s.sendall(c)
        except OSError:
            pass  # the server stopped reading and closed: its answer is still in our buffer
        out = b""
        try:
            while b"\r\n\r\n" not in out:
                got = s.recv(65536)
                if not got:
                    break
                out += got
        except OSError:
            pass
        return out


def _status(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/") else -1


def test_the_token_is_checked_before_the_body_is_read(server):
    _, port = server
    head = (b"POST /v1/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 500000\r\n\r\n")
    answer = _raw(port, head)  # no body is ever sent: only an answer that did not wait for it arrives
    assert _status(answer) == 401, answer[:200]


def test_the_body_limit_counts_streamed_bytes(server):
    _, port = server
    auth = f"Authorization: Bearer {TOKEN}\r\n".encode()
    head = (b"POST /v1/check HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n" + auth
            + b"Transfer-Encoding: chunked\r\n\r\n")
    chunk = b" " * 65536
    chunks = [b"%x\r\n" % len(chunk) + chunk + b"\r\n"] * (LIMIT // len(chunk) + 4)
    answer = _raw(port, head, chunks)  # the final chunk never comes: an answer proves reading stopped
    assert _status(answer) == 413, answer[:200]
    head = (b"POST /v1/check HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n" + auth
            + f"Content-Length: {50 * LIMIT}\r\n\r\n".encode())
    assert _status(_raw(port, head)) == 413


def test_docs_need_the_token_and_the_scheme_is_case_insensitive(server):
    url, _ = server
    for path in ("/openapi.json", "/docs", "/v1/robot"):
        assert httpx.get(url + path).status_code == 401, path
        for scheme in ("Bearer", "bearer", "BEARER"):
            r = httpx.get(url + path, headers={"Authorization": f"{scheme} {TOKEN}"})
            assert r.status_code == 200, (path, scheme)
    assert httpx.get(url + "/v1/robot", headers={"Authorization": f"Basic {TOKEN}"}).status_code == 401
    assert httpx.get(url + "/v1/health").status_code == 200


def test_openapi_documents_the_refusals(server):
    url, _ = server
    schema = httpx.get(url + "/openapi.json", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    for path in ("/v1/plan", "/v1/check"):
        op = schema["paths"][path]["post"]
        assert {"200", "401", "413", "422", "503"} <= set(op["responses"]), path
        assert "Retry-After" in op["responses"]["503"]["headers"]
        assert op["requestBody"]["content"]["application/json"]["schema"]["$ref"] == "#/components/schemas/Proposal"
        assert op["security"] == [{"bearer": []}]
    props = schema["components"]["schemas"]["Proposal"]["properties"]
    assert "dt" in props and "Proposal" in schema["components"]["schemas"]


# ---- the budget: a server whose budget a plan cannot meet ----------------------------

@pytest.fixture(scope="module")
def tight():
    """A real uvicorn server in a thread: one worker, a 0.3 s budget, kill 0.2 s after it."""
    import uvicorn

    from rotri_exec.service.app import ServiceConfig, create_app

    cfg = ServiceConfig(workers=1, plan_budget_s=0.3, kill_grace_s=0.2, answer_grace_s=0.05)
    port = _free_port()
    srv = uvicorn.Server(uvicorn.Config(create_app(cfg), host="127.0.0.1", port=port, log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    url = f"http://127.0.0.1:{port}"
    _wait_health(url)
    yield url
    srv.should_exit = True
    th.join(30)


def test_a_spent_budget_is_200_on_plan_and_check(tight):
    slow = hostile.zigzag(2000)  # checking alone takes longer than the budget
    for path, fmt in (("/v1/check", "rotri-report/1"), ("/v1/plan", "rotri-plan/1")):
        r = post(tight, path, slow, token=None)
        assert r.status_code == 200, (path, r.status_code, r.text[:300])
        d = r.json()
        assert d["format"] == fmt and d["reason_code"] == "budget_exceeded", (path, d.get("reason"))
        assert (d["feasible"] is False) if fmt == "rotri-report/1" else (d["status"] == "infeasible")
    h = httpx.get(tight + "/v1/health").json()
    assert h["workers"] == 1


def _my_workers() -> list[int]:
    """The planning processes of the in-thread server."""
    return _workers_of(os.getpid())


def test_health_tells_busy_workers(tight):
    _wait_idle(tight)
    answers, busy_seen = [], []
    th = threading.Thread(target=lambda: answers.append(post(tight, "/v1/check", hostile.zigzag(2000), token=None)))
    th.start()
    t_end = time.time() + 10
    while time.time() < t_end and th.is_alive() and not busy_seen:
        h = httpx.get(tight + "/v1/health", timeout=5).json()
        if h["busy"] >= 1:
            busy_seen.append(h)
    th.join()
    assert busy_seen, "health never reported the busy worker"
    assert answers[0].status_code == 200
    assert httpx.get(tight + "/v1/health").json()["busy"] == 0


def test_no_free_worker_within_the_budget_is_503_with_retry_after(tight):
    if not Path("/proc").exists():
        pytest.skip("needs /proc")
    _wait_idle(tight)
    workers = _my_workers()
    assert len(workers) == 1
    os.kill(workers[0], signal.SIGKILL)  # its replacement takes longer to start than the 0.3 s budget
    for path in ("/v1/check", "/v1/plan"):
        r = post(tight, path, EXAMPLE, token=None)
        assert r.status_code == 503, (path, r.status_code, r.text[:200])
        assert int(r.headers["retry-after"]) >= 1 and r.json()["detail"][0]["field"] == "service"
    h = httpx.get(tight + "/v1/health").json()
    assert h["starting"] + h["idle"] == 1
    h = _wait_idle(tight)
    assert h["restarts"] >= 1 and _my_workers() and _my_workers()[0] != workers[0]


def _wait_idle(url, timeout=120):
    t_end = time.time() + timeout
    while time.time() < t_end:
        h = httpx.get(url + "/v1/health", timeout=5).json()
        if h["busy"] == 0 and h["starting"] == 0:
            return h
        time.sleep(0.2)
    raise AssertionError(f"the pool did not settle: {h}")


def test_after_a_spent_budget_the_next_request_is_answered(tight):
    """Whether the worker stopped at its deadline or was killed past it (the pool's own tests
    force that), the next request gets a worker and a real answer."""
    _wait_idle(tight)
    r = post(tight, "/v1/check", hostile.zigzag(2000), token=None)
    assert r.status_code == 200 and r.json()["reason_code"] == "budget_exceeded"
    _wait_idle(tight)
    r = post(tight, "/v1/check", hostile.feasible(20), token=None)
    assert r.status_code == 200 and r.json()["format"] == "rotri-report/1" and r.json().get("reason_code") is None


# ---- shutdown -------------------------------------------------------------------------

@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_shutdown_leaves_no_worker_also_after_a_restart(sig):
    if not Path("/proc").exists():
        pytest.skip("needs /proc")
    proc, url, _port, log = start_cli_server("--workers", "2")
    try:
        first = _workers_of(proc.pid)
        assert len(first) == 2
        os.kill(first[0], signal.SIGKILL)  # the pool replaces it
        t_end = time.time() + 120
        while time.time() < t_end:
            h = httpx.get(url + "/v1/health", timeout=5).json()
            if h["restarts"] >= 1 and h["starting"] == 0:
                break
            time.sleep(0.3)
        assert h["restarts"] >= 1, h
        seen = set(_children(proc.pid)) | set(first)  # the tracker too: nothing may outlive the server
        assert len(set(_workers_of(proc.pid)) - set(first)) == 1
        proc.send_signal(sig)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    time.sleep(0.5)
    assert not [p for p in seen if _alive(p)], "a planning process outlived the server"
    log.seek(0)
    text = log.read().decode(errors="replace")
    assert "Traceback" not in text and "InvalidStateError" not in text, text[-2000:]
