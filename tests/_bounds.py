"""Error bounds of the oracle tests, derived once: central differences and two solvers' minima.

:func:`central`: ``D(h) = (f(x + h e) - f(x - h e)) / (2 h)`` differs from ``f'`` by

* truncation ``h^2 f''' / 6 + O(h^4)``, estimated from the data with a second step (Richardson):
  ``D(2h) - D(h) = 3 h^2 f''' / 6 + O(h^4)``, so ``|D(2h) - D(h)| / 3``; this estimate also holds
  the rounding of the two differences, so it errs on the large side;
* rounding: each value of ``f`` carries a few ``eps |f|`` (a few operations, each rounded), so the
  difference of two carries about ``eps |f| / h``.

:func:`central` returns ``D(h)`` and ``10 (truncation + rounding)``: a factor 10 over the sum of
the two estimates, since the rounding of ``f`` is a few ``eps |f|``, not exactly one. The exact
(AD) derivative it is compared with is accurate to its own rounding, far below that.

:func:`assert_same_minimum`: near a minimum of a least-squares cost ``c`` the cost is
``c* + 0.5 d^T F d`` (``F`` its Gauss-Newton Hessian, the FIM of the noise-normalised residuals),
and a solver that stops on a relative cost change below ``tol`` (converging fast: Gauss-Newton on
a small-residual problem) stops with an excess cost of at most ``tol c*``. Two such stops differ
in cost by at most ``2 tol c*`` and in the parameters by a Mahalanobis distance
``sqrt(d^T F d) <= 2 sqrt(2 tol c*)``.
"""

from __future__ import annotations

import numpy as np

EPS = np.finfo(float).eps


def central(f, x, h, *, scale=None):
    """``(D, tol)``: central differences of ``f`` at ``x`` along every coordinate, and the bound.

    Parameters
    ----------
    f : callable, ``(n,) array -> float or (m,) array``.
    x : (n,) array.
    h : float or (n,) array, the step per coordinate.
    scale : float, optional, ``|f|`` for the rounding term (default ``max |f(x)|``).

    Returns
    -------
    D : (m, n) array (``(n,)`` for a scalar ``f``): column ``j`` is ``D(h_j)`` along ``e_j``.
    tol : (n,) array, the bound on ``|D - f'|`` of each column (module notes).
    """
    x = np.asarray(x, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), x.shape)
    f0 = np.asarray(f(x), dtype=float)
    size = float(np.abs(f0).max()) if scale is None else float(scale)

    def diff(j, step):
        e = np.zeros_like(x)
        e[j] = step
        return (np.asarray(f(x + e), dtype=float) - np.asarray(f(x - e), dtype=float)) / (2 * step)

    cols, tol = [], []
    for j in range(x.size):
        d1, d2 = diff(j, h[j]), diff(j, 2 * h[j])
        cols.append(d1)
        tol.append(10 * (float(np.abs(d2 - d1).max()) / 3 + EPS * size / h[j]))
    return np.stack(cols, axis=-1), np.array(tol)


def assert_same_minimum(theta_a, fim_a, cost_a, theta_b, cost_b, tol):
    """Two solvers' stops ``(theta (p,), cost)`` at one minimum, within the bound of the module
    notes for the looser stopping tolerance ``tol``; ``fim_a`` (p, p) the FIM at ``theta_a``."""
    d = np.asarray(theta_b, dtype=float) - np.asarray(theta_a, dtype=float)
    assert np.sqrt(d @ fim_a @ d) <= 2 * np.sqrt(2 * tol * cost_a), d
    assert abs(cost_b - cost_a) <= 2 * tol * cost_a, cost_b - cost_a
