"""A newcomer's first contact: no compilation inside a plan's budget; the demos end in words.

The compiled kernels (numba, cached on disk) are built when an Executor is constructed
(``rotri_exec.warmup``), and ``make`` builds the on-disk cache after installing
(``rotri-exec warmup``). These tests check the property that matters to a first plan: once
an Executor exists, planning adds no compiled specialisation to any kernel, so no plan
pays for a compile, whatever the machine's load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rotri_exec.cli import main

ROOT = Path(__file__).resolve().parent.parent

_SIGNATURES = r"""
import json, sys
import numba
from numba.core.registry import CPUDispatcher
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor

def kernels():
    out = {}
    for name, mod in list(sys.modules.items()):
        if not name.startswith("rotri_exec"):
            continue
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                out[f"{name}.{attr}"] = sorted(str(s) for s in obj.signatures)
    return out

ex = Executor()
before = kernels()
demo = proposal_from_dict(load_file("examples/proposal_tray_lift.json"))
plans = [ex.plan(demo).status.value, ex.check(demo).feasible]
go = proposal_from_dict(load_file("examples/proposal_go_around.json"))
plans.append(ex.plan(go).status.value)
after = kernels()
print(json.dumps({"before": before, "after": after, "plans": plans}))
"""


def test_planning_compiles_nothing_once_the_executor_exists():
    out = subprocess.run([sys.executable, "-c", _SIGNATURES], cwd=ROOT, capture_output=True, text=True,
                         timeout=900, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    before, after = got["before"], got["after"]
    assert before, "no compiled kernel found in rotri_exec's modules"
    # the kernels a plan runs were all built by the constructor (none are left for first use)
    used = {k.rsplit(".", 1)[1]: k for k in before if k.rsplit(".", 1)[1] in ("iterate", "_group_minima",
                                                                              "spline_eval")}
    assert len(used) == 3, sorted(before)
    used = list(used.values())
    assert all(before[k] for k in used), {k: before[k] for k in used}
    new = {k: sorted(set(after.get(k, [])) - set(before.get(k, []))) for k in after}
    assert not any(new.values()), f"kernels compiled during a plan: { {k: v for k, v in new.items() if v} }"
    assert got["plans"][0] == "projected" and got["plans"][2] in ("projected", "replanned")


def test_the_demo_ends_on_a_success_line(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path), "--no-html"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert rc == 0
    assert lines[-1].strip().startswith("tray lifted by") and lines[-1].endswith(": SUCCESS"), lines[-1]
    assert json.loads((tmp_path / "plan.json").read_text())["status"] == "projected"


def test_the_demo_says_failure_in_words_when_the_tray_is_not_lifted(tmp_path, capsys):
    # the bundled proposal without its lift: the grasp happens, the tray stays on the table
    doc = json.loads((ROOT / "examples" / "proposal_tray_lift.json").read_text())
    stop = min(i for i, g in enumerate(doc["dense"]["left"]["gripper"]) if g < 0.5) + 1
    for arm in ("left", "right"):
        for key in ("pose", "gripper"):
            doc["dense"][arm][key] = doc["dense"][arm][key][:stop]
    doc.pop("keyposes", None)
    doc.pop("rotri", None)
    path = tmp_path / "short.json"
    path.write_text(json.dumps(doc))
    rc = main(["demo", "--out", str(tmp_path), "--no-html", "--proposal", str(path)])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert rc == 1 and last.endswith(": FAILURE"), last


def test_make_demo_warms_the_kernels_first_and_ends_with_the_policy_demo():
    env = dict(os.environ, MAKEFLAGS="")
    out = subprocess.run(["make", "-n", "demo", "WARM=/nonexistent/.warmed"], cwd=ROOT, capture_output=True,
                         text=True, env=env, check=True).stdout.splitlines()
    cmds = [line for line in out if "rotri-exec" in line]
    assert [c.split("rotri-exec ")[1].split()[0] for c in cmds] == ["warmup", "demo", "policy-demo"], cmds


@pytest.mark.parametrize("seed_kind", ["demo"])
def test_policy_demo_seed_is_solved(tmp_path, capsys, seed_kind):
    pytest.importorskip("torch")
    from policy.evaluation.demo import DEMO_SEED

    rc = main(["policy-demo", "--seed", str(DEMO_SEED), "--out", str(tmp_path)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and lines[-1].endswith(": SUCCESS"), lines[-3:]
    assert (tmp_path / "policy_demo.html").exists()


def test_policy_demo_says_failure_in_words(tmp_path, capsys):
    pytest.importorskip("torch")
    rc = main(["policy-demo", "--max-decisions", "1", "--out", str(tmp_path)])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert rc == 1 and last.endswith(": FAILURE"), last
