"""The first plan of a fresh process: compile time is not plan time.

Each case runs in a new Python process (as a newcomer's `rotri-exec plan` or a fresh
`serve` worker does) and prints import, Executor construction, the first plan and the
median of three more plans of the bundled demo proposal:

- installed: numba's on-disk cache as `make` leaves it (`rotri-exec warmup` after the
  install); the construction loads it.
- no cache: an empty NUMBA_CACHE_DIR, i.e. a tree where the warm-up never ran; the
  construction compiles every kernel.

Baseline: the warm plan of the same process. Goal: the first plan of a fresh install
<= 2 s, and the first plan within the spread of the warm ones in both cases (the compile
is paid by the construction, never by a plan's budget).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import row

ROOT = Path(__file__).resolve().parent.parent

_SCRIPT = r"""
import json, statistics, time
t0 = time.perf_counter()
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor
t1 = time.perf_counter()
ex = Executor()
t2 = time.perf_counter()
p = proposal_from_dict(load_file("examples/proposal_tray_lift.json"))
first = ex.plan(p)
t3 = time.perf_counter()
warm = []
for _ in range(3):
    s = time.perf_counter(); ex.plan(p); warm.append(time.perf_counter() - s)
print(json.dumps({"import": t1 - t0, "init": t2 - t1, "first": t3 - t2, "warm": statistics.median(warm),
                  "status": first.status.value, "stages_ms": first.timings_ms}))
"""


def run(env_extra: dict) -> dict:
    env = dict(os.environ, **env_extra)
    out = subprocess.run([sys.executable, "-c", _SCRIPT], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    print("first plan of a fresh process (bundled demo proposal, budget 5 s)")
    cases = [("installed (warm-up cache)", {})]
    with tempfile.TemporaryDirectory() as empty:
        cases.append(("no cache (compiles in the constructor)", {"NUMBA_CACHE_DIR": empty}))
        for name, env in cases:
            r = run(env)
            print(f" {name}: first plan {r['status']}")
            row("  import", f"{r['import']:.2f} s")
            row("  Executor()", f"{r['init']:.2f} s")
            row("  first plan", f"{1e3 * r['first']:.0f} ms", f"goal <= 2000 ms; warm plan (baseline) "
                f"{1e3 * r['warm']:.0f} ms, ratio {r['first'] / r['warm']:.2f}")
            row("  first plan's stages [ms]", "", ", ".join(f"{k} {v:.0f}" for k, v in r["stages_ms"].items()))


if __name__ == "__main__":
    main()
