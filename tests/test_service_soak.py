"""A bounded soak of the live service (slow): 4 clients for 60 s mixing good, malformed and
pathological bodies against a 2-worker server on 127.0.0.1.

Asserted: no 5xx; every good plan answered within budget + 1 s; health answers throughout;
each worker's resident memory stays bounded; no process is left after SIGTERM.
"""

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

from service_server import alive, children, rss_mb, start_cli_server, workers_of

from rotri_exec import hostile

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "examples" / "proposal_tray_lift.json").read_text()
BUDGET_S = 5.0
CLIENTS, DURATION_S = 4, 60.0
RSS_BOUND_MB = 2048  # a worker holds ~0.4 GB idle; the planner's own peak stays under 1.5 GB
MAX_BODY = 4 * 1024 * 1024
JSON = {"Content-Type": "application/json"}


def _bodies():
    """(kind, path, body bytes, headers): kind is good / malformed / pathological."""
    good = [("good", "/v1/plan", TEXT.encode(), JSON), ("good", "/v1/check", TEXT.encode(), JSON),
            ("good", "/v1/plan", json.dumps(hostile.feasible(200)).encode(), JSON)]
    bad_dt = json.loads(TEXT)
    bad_dt["dt"] = "0.5"
    malformed = [
        ("malformed", "/v1/plan", b"[" * 100_000, JSON),
        ("malformed", "/v1/check", b'{"format": "\xff"}', JSON),
        ("malformed", "/v1/plan", (TEXT.rstrip().rstrip("}") + ', "dt": ' + "7" * 5000 + "}").encode(), JSON),
        ("malformed", "/v1/plan", json.dumps(bad_dt).encode(), JSON),
        ("malformed", "/v1/plan", TEXT.encode(), {"Content-Type": "text/plain"}),
        ("malformed", "/v1/check", TEXT[: len(TEXT) // 2].encode(), JSON),
        ("malformed", "/v1/check", b" " * (MAX_BODY + 1), JSON),
    ]
    pathological = [("pathological", "/v1/plan", json.dumps(hostile.zigzag(1990)).encode(), JSON),
                    ("pathological", "/v1/check", json.dumps(hostile.zigzag(1990)).encode(), JSON),
                    ("pathological", "/v1/plan", json.dumps(hostile.tiny_dt(1e-3)).encode(), JSON)]
    return good, malformed, pathological


@pytest.mark.slow
def test_soak():
    proc, url, _port, log = start_cli_server("--workers", "2", "--budget", str(BUDGET_S), "--max-body",
                                             str(MAX_BODY))
    good, malformed, pathological = _bodies()
    mix = good * 2 + malformed + pathological  # 6 good, 7 malformed, 3 pathological per round
    results: list[tuple[str, str, int, float, str]] = []
    health: list[int | str] = []
    rss: dict[int, float] = {}
    seen: set[int] = set()
    stop = threading.Event()
    t_end = time.time() + DURATION_S

    def client(i: int):
        with httpx.Client(timeout=BUDGET_S + 30) as c:
            n = i
            while time.time() < t_end:
                kind, path, body, headers = mix[n % len(mix)]
                n += CLIENTS
                t0 = time.perf_counter()
                try:
                    r = c.post(url + path, content=body, headers=headers)
                    code, text = r.status_code, r.text[:200]
                    if kind == "good" and code == 200 and path == "/v1/plan":
                        text = r.json()["status"]
                except httpx.HTTPError as exc:  # e.g. the server closed a too-large upload early
                    code, text = -1, type(exc).__name__
                results.append((kind, path, code, time.perf_counter() - t0, text))

    def watch():
        with httpx.Client(timeout=3.0) as c:
            while not stop.is_set():
                try:
                    health.append(c.get(url + "/v1/health").status_code)
                except httpx.HTTPError as exc:
                    health.append(type(exc).__name__)
                for p in workers_of(proc.pid):
                    seen.add(p)
                    rss[p] = max(rss.get(p, 0.0), rss_mb(p))
                stop.wait(0.5)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(CLIENTS)]
    w = threading.Thread(target=watch)
    try:
        w.start()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        stop.set()
        w.join()
        seen |= set(children(proc.pid))
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except Exception:
            proc.kill()
            raise
    time.sleep(0.5)
    log.seek(0)
    server_log = log.read().decode(errors="replace")

    counts: dict = {}
    for kind, path, code, _, _ in results:
        counts[(kind, path, code)] = counts.get((kind, path, code), 0) + 1
    summary = f"{len(results)} requests {sorted(counts.items())}; max worker RSS {max(rss.values(), default=0):.0f} MB"
    assert len(results) >= CLIENTS * 4, summary
    server_errors = [r for r in results if r[2] >= 500]
    assert not server_errors, (server_errors[:5], summary)
    for kind, path, code, dt, text in results:
        if kind == "good":
            assert code == 200, (path, code, text)
            assert dt <= BUDGET_S + 1.0, (path, dt, text, summary)
        elif kind == "malformed":
            assert code in (413, 422) or (code == -1 and path == "/v1/check"), (path, code, text)
        else:
            assert code in (200, 422), (path, code, text)
    assert health and all(h == 200 for h in health), [h for h in health if h != 200][:5]
    assert rss and max(rss.values()) < RSS_BOUND_MB, summary
    assert not [p for p in seen if alive(p)], "a process outlived the server"
    assert "Traceback" not in server_log, server_log[-3000:]
    print(summary)
    if os.environ.get("ROTRI_SOAK_REPORT"):
        Path(os.environ["ROTRI_SOAK_REPORT"]).write_text(summary + "\n")
