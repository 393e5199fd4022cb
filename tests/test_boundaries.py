"""Layering: rotri_exec never imports torch or policy (design.md's data-flow rule)."""

import subprocess
import sys

CODE = r"""
import importlib, pkgutil, sys
import rotri_exec
for m in pkgutil.walk_packages(rotri_exec.__path__, "rotri_exec."):
    if m.name.startswith("rotri_exec.commands") or m.name == "rotri_exec.cli":
        continue  # the application layer discovers policy commands by name at run time
    importlib.import_module(m.name)
bad = sorted(k for k in sys.modules if k == "torch" or k.startswith(("torch.", "policy")))
print(",".join(bad))
"""


def test_rotri_exec_does_not_import_torch_or_policy():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "", f"rotri_exec pulled in: {out.stdout.strip()}"
