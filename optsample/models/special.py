"""Special functions as plain CasADi expressions (so AD and the C export carry them).

CasADi has ``erf`` but neither ``erfc`` nor the exponential integral ``E1``; these are written here
from standard series and continued fractions (Abramowitz & Stegun 5.1.11, 5.1.22 and 7.1.14).
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["erfc", "exp1"]

_EULER_GAMMA = 0.57721566490153286061
# E1: series below, continued fraction above. At 2 the series loses ~1 digit to cancellation
# (relative error ~2e-15) and the 60-deep continued fraction has converged to ~1e-16.
_SWITCH = 2.0
_N_SERIES = 40
_N_CF = 60
_ERFC_SWITCH = 2.0  # 1 - erf(z) below (relative error < 5e-15 there), continued fraction above
_ERFC_N_CF = 60     # depth of the erfc continued fraction: relative error < 1e-15 for z >= 2
_INV_SQRT_PI = 1 / math.sqrt(math.pi)


def erfc(z):
    """Complementary error function ``1 - erf(z)``, to full relative accuracy in the tail.

    ``1 - erf(z)`` for ``z <= 2``, above it the continued fraction (A&S 7.1.14)
    ``exp(-z^2) / sqrt(pi) / (z + (1/2) / (z + 1 / (z + (3/2) / (z + ...))))`` to a fixed depth.
    """
    in_direct = z <= _ERFC_SWITCH
    zd = ca.if_else(in_direct, z, _ERFC_SWITCH)
    zc = ca.if_else(in_direct, _ERFC_SWITCH, z)
    f = zc
    for k in range(_ERFC_N_CF, 0, -1):
        f = zc + (0.5 * k) / f
    cf = _INV_SQRT_PI * ca.exp(-zc * zc) / f
    return ca.if_else(in_direct, 1 - ca.erf(zd), cf)


def exp1(x):
    """Exponential integral ``E1(x) = int_1^inf exp(-x s) / s ds`` for ``x > 0``.

    Power series (A&S 5.1.11) for ``x <= 2``, the continued fraction (A&S 5.1.22) above; each
    branch sees only its own range, so neither gives NaN or inf for ``x > 0``.
    """
    # if_else, not fmin/fmax: their derivative at a tie (1/2) would halve the gradient at the switch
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
