"""Imports of the project's own modules stand at module top, outside the CLI.

A project module (``rotri_exec``, ``policy``, ``robots``) imported inside a function or a class
hides a dependency from the reader and from the import-cycle walk's reader alike
(tests/test_import_graph.py), and it is how import circles were kept out of sight. The one
place a function-level import of the project belongs is the command line: ``rotri_exec/cli.py``
and the subcommand modules (``rotri_exec/commands/``, ``policy/commands/``) load a command's
modules when it runs, so that ``rotri-exec --help`` starts fast. Optional or heavy third-party
dependencies (torch in rotri_exec, ray, mujoco, fastapi/uvicorn/httpx, meshcat, playwright,
transformers, numba) may still be imported where they are used: they are not project modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rotri_exec", "policy", "robots")
CLI = ("rotri_exec/cli.py", "rotri_exec/commands/", "policy/commands/")



def _project_target(node: ast.Import | ast.ImportFrom) -> str | None:
    """The project module a statement imports (relative imports are the project's), else None."""
    if isinstance(node, ast.ImportFrom):
        if node.level:
            return "." * node.level + (node.module or "")
        names = [node.module or ""]
    else:
        names = [a.name for a in node.names]
    for name in names:
        if name.split(".")[0] in PACKAGES:
            return name
    return None


def nested_project_imports(source: str, filename: str = "<src>") -> list[tuple[int, str]]:
    """(line, module) of each project import inside a function or class body of ``source``."""
    found = []

    def visit(node, nested: bool):
        for child in ast.iter_child_nodes(node):
            if nested and isinstance(child, (ast.Import, ast.ImportFrom)):
                target = _project_target(child)
                if target is not None:
                    found.append((child.lineno, target))
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda))
            visit(child, inner)

    visit(ast.parse(source, filename), False)
    return found


def project_files() -> list[str]:
    return sorted(str(f.relative_to(ROOT)) for pkg in PACKAGES for f in (ROOT / pkg).rglob("*.py"))


def test_the_finder_sees_nested_project_imports_only():
    src = (
        "import numpy\n"
        "from rotri_exec.types import Scene\n"
        "try:\n    from rotri_exec import viz\nexcept ImportError:\n    viz = None\n"
        "def f():\n    import torch\n    from rotri_exec.model import DualArmModel\n"
        "    def g():\n        from . import kernels\n"
        "class C:\n    from policy.configs import ARM_VIEWS\n"
        "    def m(self):\n        import robots\n"
    )
    assert nested_project_imports(src) == [(9, "rotri_exec.model"), (11, "."), (13, "policy.configs"),
                                           (15, "robots")]


def test_project_imports_are_at_module_top_outside_the_cli():
    files = project_files()
    assert "rotri_exec/pipeline.py" in files and "policy/model.py" in files
    bad = []
    for rel in files:
        if rel.startswith(CLI):
            continue
        for line, target in nested_project_imports((ROOT / rel).read_text(), rel):
            bad.append(f"{rel}:{line}: {target}")
    assert not bad, "project modules imported inside a function or class (move them to the top):\n" + "\n".join(bad)
