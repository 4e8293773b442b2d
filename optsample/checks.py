"""Argument checks shared by the library's constructors (one rule, one message each).

A study's configuration is checked by its declared schema (:mod:`optsample.config`); these are
for the arguments of the numerical classes themselves (planners, formations), which must not
import the configuration layer.
"""

from __future__ import annotations

import math
import numbers

from optsample.errors import ConfigError

__all__ = ["integer", "positive"]


def integer(name: str, value, low: int) -> int:
    """``value`` as an int if it is a whole number >= ``low`` (an integral float counts, a bool
    does not); else ConfigError ``"<name> must be an integer >= <low>, got <value>"``."""
    whole = (isinstance(value, numbers.Real) and not isinstance(value, bool)
             and float(value).is_integer())
    if not (whole and value >= low):
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def positive(name: str, value, *, allow_inf: bool = False) -> float:
    """``value`` as a float if it is > 0 (and finite, unless ``allow_inf``); else ConfigError
    ``"<name> must be > 0, got <value>"`` naming the argument."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number > 0, got {value!r}") from None
    if not v > 0:  # also NaN
        raise ConfigError(f"{name} must be > 0, got {v}")
    if not allow_inf and not math.isfinite(v):
        raise ConfigError(f"{name} must be finite and > 0, got {v}")
    return v
