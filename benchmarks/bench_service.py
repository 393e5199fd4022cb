"""The service's input boundary and request path, each beside its baseline.

- boundary: strict decoding and validation (rotri_exec.boundary: UTF-8, depth, numbers,
  strict model) of a 2000-step proposal, beside plain ``json.loads`` of the same bytes;
  and the refusal of a 100,000-deep body (no recursion: the depth is read before parsing).
- request: POST /v1/plan of the bundled proposal to a live 2-worker server on 127.0.0.1,
  beside ``Executor.plan`` of the same proposal in this process; and a refused body
  (422) beside GET /v1/health.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from _common import median_ms, row

from rotri_exec import boundary, formats, hostile
from rotri_exec.exceptions import InvalidInput
from rotri_exec.formats import proposal_from_dict
from rotri_exec.pipeline import Executor

ROOT = Path(__file__).resolve().parent.parent
TEXT = (ROOT / "examples" / "proposal_tray_lift.json").read_text()


def bench_boundary() -> None:
    raw = json.dumps(hostile.feasible(2000)).encode()
    deep = b"[" * 100_000
    print(f"boundary: a 2000-step proposal ({len(raw) / 1e6:.2f} MB)")
    med, p95 = median_ms(lambda: json.loads(raw), runs=20)
    row("json.loads (baseline)", f"{med:.1f} ms", f"p95 {p95:.1f}")
    med, p95 = median_ms(lambda: boundary.decode_json(raw), runs=20)
    row("boundary.decode_json", f"{med:.1f} ms", f"p95 {p95:.1f}")
    data = boundary.decode_json(raw)
    med, p95 = median_ms(lambda: boundary.check_proposal_dict(data), runs=20)
    row("boundary.check_proposal_dict (strict model)", f"{med:.1f} ms", f"p95 {p95:.1f}")
    med, p95 = median_ms(lambda: formats.parse_proposal(data), runs=20)
    row("formats.parse_proposal (model + deep checks)", f"{med:.1f} ms", f"p95 {p95:.1f}")

    def refuse():
        try:
            boundary.decode_json(deep)
        except InvalidInput:
            return
        raise AssertionError("a 100,000-deep body was accepted")
    med, p95 = median_ms(refuse, runs=20)
    row("refusing a 100,000-deep body", f"{med:.2f} ms", f"p95 {p95:.2f}")


def bench_requests() -> None:
    import httpx  # optional extra (rotri-exec[service]), as the test helper below
    from service_server import start_cli_server  # tests/service_server.py needs httpx

    ex = Executor()
    p = proposal_from_dict(json.loads(TEXT))
    print("request: the bundled proposal")
    med, p95 = median_ms(lambda: ex.plan(p), runs=10, warmup=2)
    row("Executor.plan in process (baseline)", f"{med:.0f} ms", f"p95 {p95:.0f}")
    proc, url, _port, _log = start_cli_server("--workers", "2")
    try:
        with httpx.Client(timeout=60) as c:
            hdr = {"Content-Type": "application/json"}
            med, p95 = median_ms(lambda: c.post(url + "/v1/plan", content=TEXT, headers=hdr), runs=10, warmup=2)
            row("POST /v1/plan (2 workers)", f"{med:.0f} ms", f"p95 {p95:.0f}")
            med, p95 = median_ms(lambda: c.get(url + "/v1/health"), runs=50)
            row("GET /v1/health (baseline)", f"{med:.1f} ms", f"p95 {p95:.1f}")
            bad = TEXT.rstrip().rstrip("}") + ', "dt": "0.05"}'  # a string where a number goes
            med, p95 = median_ms(lambda: c.post(url + "/v1/plan", content=bad, headers=hdr), runs=50)
            row("POST /v1/plan refused (422)", f"{med:.1f} ms", f"p95 {p95:.1f}")
            # a free worker answers while the other plans: concurrency, two at once
            t0 = time.perf_counter()
            with cf.ThreadPoolExecutor(4) as pool:
                list(pool.map(lambda _: c.post(url + "/v1/plan", content=TEXT, headers=hdr), range(8)))
            took = time.perf_counter() - t0
            row("8 plans from 4 clients (2 workers)", f"{1e3 * took:.0f} ms", f"{8 / took:.1f} plans/s")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)


if __name__ == "__main__":
    bench_boundary()
    bench_requests()
