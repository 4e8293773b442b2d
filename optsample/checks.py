"""Argument checks shared by the library's constructors (one rule, one message each).

A study's configuration is checked by its declared schema (:mod:`optsample.config`); these are
for the arguments of the numerical classes themselves (planners, formations), which must not
import the configuration layer.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from optsample.errors import ConfigError

__all__ = ["integer", "non_negative", "positive", "positive_array"]


def integer(name: str, value, low: int) -> int:
    """``value`` as an int if it is a whole number >= ``low`` (an integral float counts, a bool
    does not); else ConfigError ``"<name> must be an integer >= <low>, got <value>"``."""
    whole = (isinstance(value, numbers.Real) and not isinstance(value, bool)
             and float(value).is_integer())
    if not (whole and value >= low):
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _number(name: str, value, what: str) -> float:
    """``value`` as a float if it is a real number (a 0-d array counts; a bool or a string does
    not); else ConfigError ``"<name> must be a number <what>, got <value>"``."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number {what}, got {value!r}")
    return float(value)


def positive(name: str, value, *, allow_inf: bool = False) -> float:
    """``value`` as a float if it is > 0 (and finite, unless ``allow_inf``); else ConfigError
    ``"<name> must be > 0, got <value>"`` naming the argument."""
    v = _number(name, value, "> 0")
    if not v > 0:  # also NaN
        raise ConfigError(f"{name} must be > 0, got {v}")
    if not allow_inf and not math.isfinite(v):
        raise ConfigError(f"{name} must be finite and > 0, got {v}")
    return v


def non_negative(name: str, value) -> float:
    """``value`` as a float if it is finite and >= 0; else ConfigError
    ``"<name> must be >= 0 and finite, got <value>"``."""
    v = _number(name, value, ">= 0")
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"{name} must be >= 0 and finite, got {v}")
    return v


def positive_array(name: str, value, n: int, *, why: str = "") -> np.ndarray:
    """``value`` as a new (n,) float array (a scalar broadcast) of finite numbers > 0; else
    ConfigError ``"<name>[i] must be > 0<why>, got <value>"`` (no index for a scalar)."""
    a = np.array(value, dtype=float)
    scalar = a.ndim == 0
    if scalar:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"{name} must be a float or have shape ({n},), got shape {a.shape}")
    bad = np.flatnonzero(~(np.isfinite(a) & (a > 0)))
    if bad.size:
        label = name if scalar else f"{name}[{bad[0]}]"
        raise ConfigError(f"{label} must be > 0{why}, got {a[bad[0]]}")
    return a
