"""End-to-end plan latency through the Python API and through HTTP.

Cases: (a) a feasible 50-step proposal, (b) one needing projection (the demo: a graze
and a 5 mm closure drift), (c) one needing the OMPL fallback (examples/proposal_go_around.json
if present). p50 / p95 over N runs, with each stage's share. Baseline in the same run: a
hand-assembled chain (placo IK per waypoint + pinocchio computeCollisions + TOPPRA at
100 gridpoints; no swept guarantees, no verified limits).
Goals: p50 <= 5 ms for (a) and <= 25 ms for (b) in process; HTTP adds <= 3 ms.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from _common import row  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N = int(os.environ.get("BENCH_RUNS", "30"))


def percentiles(ts):
    ts = sorted(ts)
    return ts[len(ts) // 2], ts[min(len(ts) - 1, int(0.95 * len(ts)))]


def cases():
    import make_demo_proposal as demo

    feasible = demo.build(bump=0.0, drift=0.0)
    for arm in ("left", "right"):  # keep the first 50 steps (approach + descent + grasp)
        for k in ("pose", "gripper"):
            feasible["dense"][arm][k] = feasible["dense"][arm][k][:50]
    feasible.pop("rotri")
    feasible["keyposes"] = None
    out = {"a_feasible_50": feasible, "b_projection": demo.build()}
    ga = ROOT / "examples" / "proposal_go_around.json"
    if ga.exists():
        out["c_fallback"] = json.loads(ga.read_text())
    return out


def baseline_chain(model, proposal):
    """placo IK per waypoint + pinocchio computeCollisions + TOPPRA (100 gridpoints)."""
    import pinocchio as pin
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    from bench_ik import PlacoLoop

    loop = PlacoLoop(model)
    gm = model.geom_model
    gd = pin.GeometryData(gm)
    data = model.model.createData()

    def run():
        q = loop.solve(proposal.targets(), proposal.state.q)
        for qi in q:
            pin.computeCollisions(model.model, data, gm, gd, qi, True)
        s = np.linspace(0, 1, len(q))
        keep = np.concatenate([[True], np.abs(np.diff(q, axis=0)).max(1) > 1e-6])
        path = ta.SplineInterpolator(s[keep], q[keep])
        vlim = np.tile([[-2.14, 2.14]], (12, 1))
        alim = np.tile([[-10.0, 10.0]], (12, 1))
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
                           path, gridpoints=np.linspace(0, 1, 101))
        return inst.compute_trajectory()
    return run


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    import httpx

    from rotri_exec.formats import proposal_from_dict
    from rotri_exec.pipeline import Executor

    ex = Executor()
    print(f"End-to-end plan latency, {N} runs per case (same process, same machine)")
    props = cases()
    for name, d in props.items():
        p = proposal_from_dict(d)
        plan = ex.plan(p)
        ts, shares = [], {}
        for _ in range(N):
            t0 = time.perf_counter()
            plan = ex.plan(p)
            ts.append(1e3 * (time.perf_counter() - t0))
            for k, v in plan.timings_ms.items():
                shares[k] = shares.get(k, 0.0) + v
        p50, p95 = percentiles(ts)
        tot = sum(shares.values())
        share = ", ".join(f"{k} {100 * v / tot:.0f}%" for k, v in shares.items())
        row(f"API {name} ({plan.status.value})", f"p50 {p50:.1f} ms", f"p95 {p95:.1f} ms; {share}")
        if name == "a_feasible_50":
            base = baseline_chain(ex.model, p)
            base()
            tb = []
            for _ in range(max(5, N // 3)):
                t0 = time.perf_counter()
                base()
                tb.append(1e3 * (time.perf_counter() - t0))
            b50, b95 = percentiles(tb)
            row("  baseline: placo IK + computeCollisions + TOPPRA(100)", f"p50 {b50:.1f} ms", f"p95 {b95:.1f} ms")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "rotri_exec.cli", "serve", "--port", str(port), "--workers", "1"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                if httpx.get(url + "/v1/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        with httpx.Client() as client:
            for name, d in props.items():
                body = json.dumps(d)
                client.post(url + "/v1/plan", content=body, headers={"Content-Type": "application/json"})
                ts = []
                for _ in range(N):
                    t0 = time.perf_counter()
                    client.post(url + "/v1/plan", content=body, headers={"Content-Type": "application/json"},
                                timeout=60)
                    ts.append(1e3 * (time.perf_counter() - t0))
                p50, p95 = percentiles(ts)
                row(f"HTTP {name}", f"p50 {p50:.1f} ms", f"p95 {p95:.1f} ms")
    finally:
        proc.terminate()
        proc.wait(10)
    row("goals", "(a) <= 5 ms, (b) <= 25 ms", "HTTP adds <= 3 ms")


if __name__ == "__main__":
    main()
