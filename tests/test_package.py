"""Package-level checks: importability, version, error hierarchy, and that numerics stay free of
matplotlib and yaml (DESIGN.md: only plotting.py and config.py import them)."""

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
    """Oracle: property of the source tree (DESIGN.md's layout rule), by scanning every module's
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
    """Oracle: the CLI contract (issue 4): --help lists the subcommands and exits 0, --version
    prints the installed version."""
    out = subprocess.run([sys.executable, "-m", "optsample", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for command in ("run", "check", "studies", "demo", "bench", "codegen"):
        assert command in out
    ver = subprocess.run([sys.executable, "-m", "optsample", "--version"], capture_output=True,
                         text=True, check=True).stdout
    assert ver.strip() == f"optsample {optsample.__version__}"
