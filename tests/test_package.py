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
