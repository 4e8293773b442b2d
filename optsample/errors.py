"""Exceptions raised by optsample.

Every error that a user can cause is an :class:`OptsampleError`; the command line turns it into one
line on stderr and an exit status (2 for bad input, 1 for a failure at run time).

Which is which: a :class:`ConfigError` is raised only for input that is wrong whatever the data (a
value, a shape, a name); a condition that depends on the measured data (too few finite samples, a
release-time range the samples rule out) is a :class:`DataError`, a :class:`SolverError`: inside a
mission it is a failed fit (logged, the previous estimate kept), at the command line exit status 1.
"""

from __future__ import annotations

__all__ = ["OptsampleError", "ConfigError", "SolverError", "DataError"]


class OptsampleError(Exception):
    """Base class of every error optsample raises on purpose."""


class ConfigError(OptsampleError, ValueError):
    """Bad input: a configuration value, an argument or a shape that is not what was expected.

    The message names the field, the value that arrived and what was expected, e.g.
    ``ConfigError("plume.truth.Dxx must be > 0, got -0.07")``.
    """


class SolverError(OptsampleError, RuntimeError):
    """A numerical solver failed at run time (no convergence, a singular system, ...)."""


class DataError(SolverError):
    """The data cannot support the requested solve: fewer finite samples than parameters after the
    non-finite ones are dropped, or bounds (e.g. on the release time) that the samples rule out.
    A run-time condition, not bad input."""
