"""The package's imports form layers: no circles, and no import runs up a layer.

Oracle: the import statements themselves, read with ``ast`` (those inside functions too, which a
lazy import would otherwise hide). A module may import its own package's modules and any module of
a lower layer; packages in one layer do not import each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import optsample

ROOT = Path(optsample.__file__).parent

#: Bottom to top. A top-level module or subpackage of ``optsample`` is named without the prefix.
LAYERS: list[set[str]] = [
    {"errors", "studies"},  # studies: the bundled YAML files (an installed package maps them in)
    {"checks", "solver_status", "memo", "jitcache"},
    {"models", "world"},  # world (the truth) never imports models (the belief): no inverse crime
    {"estimation"},
    {"design", "robots"},
    {"planning"},
    {"recorder"},
    {"mission"},
    {"codegen"},
    {"__init__"},  # the facade: ``from optsample import fit`` is for users and the layers above
    {"plotting"},
    {"config", "runner", "compare"},
    {"experiments"},
    {"study"},
    {"bench", "demo", "surrogate_training"},
    {"cli"},
    {"__main__"},
]
LEVEL = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules of the package that ``name`` imports (dotted, without ``optsample.``)."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg and name != "__init__" else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            elif node.module and (node.module == "optsample" or node.module.startswith("optsample.")):
                mod = node.module[len("optsample."):] if node.module != "optsample" else ""
            else:
                continue
            for alias in node.names:
                sub = f"{mod}.{alias.name}" if mod else alias.name
                if sub in modules:
                    found.add(sub)
                elif mod in modules:
                    found.add(mod)
                elif not mod:
                    found.add("__init__")  # an attribute of the facade
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("optsample."):
                    mod = alias.name[len("optsample."):]
                    if mod in modules:
                        found.add(mod)
    found.discard(name)
    return found


def _unit(module: str) -> str:
    return module.split(".")[0]


def _graph():
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_every_unit_has_a_layer():
    units = {_unit(m) for m in _modules()}
    assert units <= set(LEVEL), f"modules without a layer: {sorted(units - set(LEVEL))}"


def test_no_import_runs_up_or_sideways():
    bad = []
    for name, targets in _graph().items():
        for t in targets:
            a, b = _unit(name), _unit(t)
            if a != b and LEVEL[b] >= LEVEL[a]:
                bad.append(f"{name} -> {t}")
    assert not bad, "imports up or within a layer: " + "; ".join(sorted(bad))


def test_no_import_circles():
    graph = _graph()
    index, low, stack, on, cycles = {}, {}, [], set(), []
    counter = [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in list(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import circles: {cycles}"


def test_layer_report_is_deterministic():
    """The walker itself: a known edge is found (mission imports the planner protocol)."""
    assert "planning.protocol" in _graph()["mission"]

