"""Shared by the cache-key tests: which optsample modules a module imports, read from its code."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path


def optsample_imports(module_name: str) -> set[str]:
    """The optsample modules ``module_name`` imports (``from optsample import X`` counts as the
    module ``optsample.X``), read from its source with ``ast``."""
    tree = ast.parse(Path(importlib.import_module(module_name).__file__).read_text())
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("optsample"):
            if node.module == "optsample":
                found.update(f"optsample.{a.name}" for a in node.names)
            else:
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("optsample"))
    return found
