"""Package-level checks: importability, version, error hierarchy, and that numerics stay free of
matplotlib and yaml (docs/design.md: only plotting.py and config.py import them)."""

import subprocess
import sys

import optsample
from optsample.errors import ConfigError, OptsampleError, SolverError


def test_error_hierarchy():
    """Oracle: the documented hierarchy (ConfigError is a ValueError, SolverError a RuntimeError)."""
    assert issubclass(ConfigError, OptsampleError) and issubclass(ConfigError, ValueError)
    assert issubclass(SolverError, OptsampleError) and issubclass(SolverError, RuntimeError)


def test_version_is_a_string():
    """Oracle: pyproject's version string is exposed."""
    assert isinstance(optsample.__version__, str) and optsample.__version__.count(".") == 2


def test_import_does_not_pull_matplotlib_or_yaml():
    """Oracle: property — importing the public API in a fresh interpreter loads neither module."""
    code = ("import sys, optsample; "
            "bad = [m for m in ('matplotlib', 'yaml') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_only_plotting_imports_matplotlib_and_only_config_imports_yaml():
    """Oracle: property of the source tree (docs/design.md's layout rule), by scanning every module's
    import statements: matplotlib only under optsample/plotting/, yaml only in optsample/config.py."""
    import ast
    from pathlib import Path

    root = Path(optsample.__file__).parent
    offenders = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top == "matplotlib" and not rel.startswith("plotting/"):
                    offenders.append(f"{rel}: {name}")
                if top == "yaml" and rel != "config.py":
                    offenders.append(f"{rel}: {name}")
    assert offenders == []


def test_cli_help_and_version():
    """Oracle: the CLI contract: --help lists the subcommands and exits 0, --version
    prints the installed version."""
    out = subprocess.run([sys.executable, "-m", "optsample", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for command in ("run", "check", "studies", "demo", "bench", "codegen"):
        assert command in out
    ver = subprocess.run([sys.executable, "-m", "optsample", "--version"], capture_output=True,
                         text=True, check=True).stdout
    assert ver.strip() == f"optsample {optsample.__version__}"



def _imported(source: str, package: str) -> list[str]:
    """Every module name an import statement of ``source`` (a module of ``package``) names, at any
    depth, relative imports resolved; ``from a import b`` gives ``a`` and ``a.b``."""
    import ast

    names = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            parts = package.split(".")
            base = parts[:len(parts) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            names += [mod] + [f"{mod}.{a.name}" for a in node.names]
    return names


def test_world_never_imports_models():
    """Oracle: property of the source tree (the layering rule: ``optsample.world`` is what is
    true, ``optsample.models`` what the estimator believes, so the truth never borrows the
    model). Every import statement under optsample/world/, at any depth (function-level imports
    included), absolute or relative, is scanned for ``optsample.models``; the scanner itself is
    checked on three lines that break the rule."""
    from pathlib import Path

    def bad(names):
        return [n for n in names if n == "optsample.models" or n.startswith("optsample.models.")]

    probe = "import optsample.models\nfrom .. import models\ndef f():\n    from ..models import base\n"
    assert len(bad(_imported(probe, "optsample.world"))) == 4
    root = Path(optsample.__file__).parent
    offenders = []
    for path in sorted((root / "world").rglob("*.py")):
        package = ".".join(["optsample", *path.relative_to(root).parent.parts])
        offenders += [f"{path.name}: {n}" for n in bad(_imported(path.read_text(encoding="utf-8"),
                                                                package))]
    assert offenders == []


def test_every_subpackage_is_listed_for_the_wheel():
    """Oracle: the source tree. pyproject.toml lists the packages explicitly (the bundled studies
    are mapped in from studies/), so a subpackage missing from the list would be left out of a
    non-editable install: every folder of optsample/ with an __init__.py must be listed."""
    from pathlib import Path

    import pytest

    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    root = Path(__file__).resolve().parent.parent
    if not (root / "pyproject.toml").is_file():
        pytest.skip("no source tree beside the tests")
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(root).parts) for p in (root / "optsample").rglob("__init__.py")}
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
