"""Peak memory and wall time of one plan, in a fresh process per case.

Cases (rotri_exec.hostile): ``feasible`` (a slow sweep, nothing to project), ``zigzag``
(every step alternates between two poses 7 cm apart at dt 0.05 s: the whole path violates
the velocity limit), ``burst`` (the same zigzag on 20 steps in the middle of a still
path: a short stretch projected inside a long one) and ``zigzag_slow`` (the zigzag at dt
0.15 s: within the limits, so it is checked and timed whole), each for T = 50, 500, 2000
steps (1990 for the zigzags, under the 2000-step limit).

Baseline in the same run: the process's peak RSS after imports, model load and the
Executor's warm-up (what every plan starts from). Printed: the plan's peak RSS beside it,
the growth per step from T = 500 to 2000 (at most linear: the growth of 4x the steps is
at most ~4x), and the plan's wall time against its budget.
Goal: every plan peaks under 1.5 GB and ends within budget_s + 1 s.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import row

ROOT = Path(__file__).resolve().parents[1]
GOAL_MB = 1536.0
SIZES = (50, 500, 2000)

CHILD = r"""
import json, resource, sys, time
from rotri_exec import hostile
from rotri_exec.formats import proposal_from_dict
from rotri_exec.pipeline import Executor

kind, T = sys.argv[1], int(sys.argv[2])
ex = Executor()
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
d = {"feasible": lambda: hostile.feasible(T),
     "zigzag": lambda: hostile.zigzag(T),
     "burst": lambda: hostile.zigzag(T, burst=20),
     "zigzag_slow": lambda: hostile.zigzag(T, dt=0.15)}[kind]()
p = proposal_from_dict(d)
t0 = time.perf_counter()
plan = ex.plan(p)
wall = time.perf_counter() - t0
print(json.dumps({"base": base, "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "wall": wall, "budget": ex.config.budget_s, "status": plan.status.value,
                  "code": plan.reason_code.value if plan.reason_code else None}))
"""


def measure(kind: str, T: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, kind, str(T)], check=False, cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"{kind} T={T} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    print("peak RSS of one plan in a fresh process (baseline: after imports, model load, warm-up)")
    worst_mb, late = 0.0, []
    for kind in ("feasible", "zigzag", "burst", "zigzag_slow"):
        got = {}
        for T in SIZES:
            steps = T if kind == "feasible" or T < 2000 else 1990
            r = measure(kind, steps)
            got[T] = r
            worst_mb = max(worst_mb, r["peak"])
            if r["wall"] > r["budget"] + 1.0:
                late.append(f"{kind} T={steps}")
            row(f"{kind} T={steps}", f"{r['peak']:.0f} MB",
                f"baseline {r['base']:.0f} MB (+{r['peak'] - r['base']:.0f}); wall {r['wall']:.2f} s of "
                f"{r['budget']:g} s; {r['status']}" + (f" ({r['code']})" if r["code"] else ""))
        g500, g2000 = (got[T]["peak"] - got[T]["base"] for T in (500, 2000))
        ratio = g2000 / g500 if g500 > 1.0 else None
        row(f"{kind} growth 500 -> 2000 steps", f"x{ratio:.2f}" if ratio is not None else "n/a",
            f"(+{g500:.0f} MB -> +{g2000:.0f} MB; linear would be x4)")
    row("largest peak", f"{worst_mb:.0f} MB", f"goal < {GOAL_MB:.0f} MB: {'met' if worst_mb < GOAL_MB else 'MISSED'}")
    row("plans past budget + 1 s", str(len(late)), ", ".join(late) or "none")


if __name__ == "__main__":
    main()
