"""Exceptions raised by optsample.

Every error that a user can cause is an :class:`OptsampleError`; the command line turns it into one
line on stderr and an exit status (2 for bad input, 1 for a failure at run time).
"""

from __future__ import annotations

__all__ = ["OptsampleError", "ConfigError", "SolverError"]


class OptsampleError(Exception):
    """Base class of every error optsample raises on purpose."""


class ConfigError(OptsampleError, ValueError):
    """Bad input: a configuration value, an argument or a shape that is not what was expected.

    The message names the field, the value that arrived and what was expected, e.g.
    ``ConfigError("plume.truth.Dxx must be > 0, got -0.07")``.
    """


class SolverError(OptsampleError, RuntimeError):
    """A numerical solver failed at run time (no convergence, a singular system, ...)."""
