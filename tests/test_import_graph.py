"""The package import graph: no cycles, counting function-level imports too.

Walks every module of ``rotri_exec``, ``policy`` and ``robots`` with :mod:`ast` (top-level and
nested ``import`` / ``from ... import`` statements, relative ones resolved), builds the graph of
module -> imported project module, and looks for strongly connected components. A package's
``__init__`` re-exporting its submodules is part of the graph like any other module, so a
submodule that imports its own package's ``__init__`` (``from rotri_exec.checks import X``
inside ``rotri_exec/checks``) while that ``__init__`` imports it back is a cycle too; a
submodule importing a sibling module (``from . import kernels``) depends on that module only, and
importing ``a.b.c`` from outside ``a.b`` depends on the ``__init__`` of ``a`` and ``a.b`` as well
(Python runs them first).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rotri_exec", "policy", "robots")


def module_files() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _resolve(name: str, modules: dict) -> str | None:
    """The longest project module that ``name`` (a dotted import target) lies in."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def import_graph() -> dict[str, set[str]]:
    modules = module_files()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        is_pkg = path.name == "__init__.py"
        package = mod if is_pkg else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                # `from pkg import sub` depends on the module pkg.sub where there is one, else on
                # pkg (a name its __init__ defines or re-exports)
                targets = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in modules else prefix
                           for a in node.names]
            for t in targets:
                r = _resolve(t, modules)
                if r is None:
                    continue
                # importing a.b.c runs the __init__ of a and a.b first, unless mod is inside them
                parts = r.split(".")
                for k in range(1, len(parts) + 1):
                    dep = ".".join(parts[:k])
                    if dep in modules and dep != mod and not mod.startswith(dep + "."):
                        graph[mod].add(dep)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_the_walker_sees_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_walker_resolves_relative_and_function_level_imports():
    g = import_graph()
    # known edges of each kind: a relative import, and a package re-export
    assert "rotri_exec.checks.checker" in g["rotri_exec.checks"]
    assert all(m.split(".")[0] in PACKAGES for deps in g.values() for m in deps)


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in found)


# The layers of docs/architecture.md, lowest first: a module may import its own layer and the
# ones below, never one above.
LAYERS = (
    ("foundation", ("robots", "rotri_exec.exceptions", "rotri_exec.validation", "rotri_exec.spatial",
                    "rotri_exec.types", "rotri_exec.jsonsafe", "rotri_exec.limits", "rotri_exec.budget",
                    "rotri_exec.rotri", "rotri_exec.kinematics", "rotri_exec.model", "rotri_exec.state",
                    "rotri_exec.plan")),
    ("collision geometry", ("rotri_exec.geometry",)),
    ("holds", ("rotri_exec.grasping",)),
    ("ik and timing", ("rotri_exec.ik", "rotri_exec.ik_kernel", "rotri_exec.anchor", "rotri_exec.timing",
                       "rotri_exec.warmup")),
    ("checks", ("rotri_exec.checks",)),
    ("projection", ("rotri_exec.projection",)),
    ("planning", ("rotri_exec.planning",)),
    ("configuration and reasons", ("rotri_exec.config", "rotri_exec.reasons")),
    ("executor", ("rotri_exec.pipeline",)),
    ("around the executor", ("rotri_exec",)),  # formats, service, backends, tasks, audit, viz, CLI
    ("policy", ("policy",)),
)


def layer_of(module: str) -> int:
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    assert rank is not None, f"{module} is in no layer of docs/architecture.md"
    return rank


def test_imports_point_down_the_layers():
    g = import_graph()
    up = [f"{m} ({LAYERS[layer_of(m)][0]}) imports {d} ({LAYERS[layer_of(d)][0]})"
          for m, deps in sorted(g.items()) for d in sorted(deps)
          if d != "rotri_exec" and layer_of(d) > layer_of(m)]
    assert not up, "imports pointing up the layers:\n" + "\n".join(up)


def test_the_layers_order_the_stages_as_documented():
    order = ["rotri_exec.spatial", "rotri_exec.geometry.world", "rotri_exec.grasping.schedule", "rotri_exec.ik",
             "rotri_exec.checks.checker", "rotri_exec.projection.projector", "rotri_exec.planning.planner",
             "rotri_exec.reasons", "rotri_exec.pipeline", "rotri_exec.service.app", "policy.model"]
    ranks = [layer_of(m) for m in order]
    assert ranks == sorted(ranks) and len(set(ranks)) == len(ranks)
