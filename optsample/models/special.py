"""Special functions as plain CasADi expressions (so AD and the C export carry them).

CasADi has ``erf`` but neither ``erfc`` nor the exponential integral ``E1``; these are written here
from standard series and continued fractions (Abramowitz & Stegun 5.1.11 and 5.1.22).
"""

from __future__ import annotations

import casadi as ca

__all__ = ["erfc", "exp1"]

_EULER_GAMMA = 0.57721566490153286061
_SWITCH = 4.0  # series below, continued fraction above: both are accurate to ~1e-13 there
_N_SERIES = 40
_N_CF = 60


def erfc(z):
    """Complementary error function ``1 - erf(z)`` (absolute accuracy of ``erf``)."""
    return 1 - ca.erf(z)


def exp1(x):
    """Exponential integral ``E1(x) = int_1^inf exp(-x s) / s ds`` for ``x > 0``.

    Power series (A&S 5.1.11) for ``x <= 4`` and the continued fraction (A&S 5.1.22, evaluated
    backward to a fixed depth) above; each branch sees only its own range, so no branch produces
    NaN or inf for ``x > 0``.
    """
    # Clamp each branch to its own range with if_else, not fmin/fmax: their derivative at a tie
    # is 1/2, which would halve the gradient exactly at the switch point.
    in_series = x <= _SWITCH
    xs = ca.if_else(in_series, ca.if_else(x > 1e-300, x, 1e-300), _SWITCH)
    series = -_EULER_GAMMA - ca.log(xs)
    term = 1
    for k in range(1, _N_SERIES + 1):
        term = term * (-xs) / k
        series = series - term / k
    xc = ca.if_else(in_series, _SWITCH, x)
    f = xc + 2 * _N_CF + 1
    for k in range(_N_CF, 0, -1):
        f = xc + 2 * k - 1 - k * k / f
    cf = ca.exp(-xc) / f
    return ca.if_else(in_series, series, cf)
