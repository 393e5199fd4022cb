"""End-to-end plan latency through the Python API and through HTTP, each beside its peer.

Cases: (a) a feasible 50-step proposal, (b) the demo (examples' tray lift: a graze and a
5 mm closure drift in a bimanual hold), (c) one needing the OMPL fallback
(examples/proposal_go_around.json if present), (d) a grazing 50-step proposal
(projection.cases.graze_case, 5 mm), (e) a 50-step bimanual hold with a 5 mm closure drift
(projection.cases.hold_case). p50 / p95 over N runs, with each stage's share. Peer in the
same run, on the same proposal: a hand-assembled chain (placo IK per waypoint + pinocchio
computeCollisions + TOPPRA at 100 gridpoints; no swept guarantees, no verified limits, and it
fixes neither a graze nor a drift).
Goals: (a) <= 0.5x the chain, (d) <= 1.5x, (e) <= 2x; (b) <= 50 ms, (c) <= 60 ms; HTTP adds
<= 3 ms to the API's p50.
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
import pinocchio as pin
import toppra as ta
import toppra.algorithm as algo
from toppra import constraint

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import make_demo_proposal as demo
from _common import row
from bench_ik import PlacoLoop

from rotri_exec.formats import proposal_from_dict, proposal_to_dict
from rotri_exec.model import DualArmModel
from rotri_exec.pipeline import Executor
from rotri_exec.projection.cases import graze_case, hold_case

ROOT = Path(__file__).resolve().parents[1]
N = int(os.environ.get("BENCH_RUNS", "30"))


def percentiles(ts):
    ts = sorted(ts)
    return ts[len(ts) // 2], ts[min(len(ts) - 1, int(0.95 * len(ts)))]


def cases():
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
    model = DualArmModel.load()
    out["d_graze_50"] = proposal_to_dict(graze_case(model, T=50, penetration=0.005).proposal)
    out["e_hold_drift_50"] = proposal_to_dict(hold_case(model, T=50, drift=0.005).proposal)
    return out


GOALS = {"a_feasible_50": ("chain", 0.5), "b_projection": ("ms", 50.0), "c_fallback": ("ms", 60.0),
         "d_graze_50": ("chain", 1.5), "e_hold_drift_50": ("chain", 2.0)}


def baseline_chain(model, proposal):
    """placo IK per waypoint + pinocchio computeCollisions + TOPPRA (100 gridpoints)."""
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
    import httpx  # optional extra (rotri-exec[service]): the HTTP rows

    ex = Executor()
    print(f"End-to-end plan latency, {N} runs per case (same process, same machine)")
    props = cases()
    api_p50 = {}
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
        api_p50[name] = p50
        tot = sum(shares.values())
        share = ", ".join(f"{k} {100 * v / tot:.0f}%" for k, v in shares.items())
        row(f"API {name} ({plan.status.value})", f"p50 {p50:.1f} ms", f"p95 {p95:.1f} ms; {share}")
        base = baseline_chain(ex.model, p)
        base()
        tb = []
        for _ in range(max(5, N // 3)):
            t0 = time.perf_counter()
            base()
            tb.append(1e3 * (time.perf_counter() - t0))
        b50, b95 = percentiles(tb)
        kind, goal = GOALS.get(name, ("", None))
        verdict = (f"ours {p50 / b50:.2f}x the chain (goal <= {goal}x)" if kind == "chain"
                   else f"ours {p50 / b50:.2f}x the chain; goal p50 <= {goal:g} ms" if kind == "ms" else "")
        row("  peer: placo IK + computeCollisions + TOPPRA(100)", f"p50 {b50:.1f} ms", f"p95 {b95:.1f} ms; {verdict}")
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
                row(f"HTTP {name}", f"p50 {p50:.1f} ms",
                    f"p95 {p95:.1f} ms; adds {p50 - api_p50[name]:.1f} ms to the API's p50 (goal <= 3 ms)")
    finally:
        proc.terminate()
        proc.wait(10)
    row("goals", "(a) <= 0.5x chain", "(b) <= 50 ms, (c) <= 60 ms, (d) <= 1.5x, (e) <= 2x; HTTP adds <= 3 ms")


if __name__ == "__main__":
    main()
