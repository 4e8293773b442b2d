"""The least-squares solver on its own (optsample.estimation.solver): objective in, result out,
nothing about plumes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares as scipy_least_squares

from optsample.estimation.solver import Evaluation, least_squares


def _decay():
    """``y = a exp(-b t) + noise`` at 40 times: a two-parameter problem with a curved valley."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 4.0, 40)
    y = 3.0 * np.exp(-1.3 * t) + rng.normal(0.0, 0.01, t.size)

    def residual(x):
        return y - x[0] * np.exp(-x[1] * t)

    def jacobian(x):
        e = np.exp(-x[1] * t)
        return np.column_stack([-e, x[0] * t * e])

    def objective(x):
        r, J = residual(x), jacobian(x)
        return Evaluation(0.5 * float(r @ r), J.T @ J, J.T @ r)

    return residual, jacobian, objective


@pytest.mark.parametrize("method", ["gauss-newton", "levenberg-marquardt"])
def test_solver_reaches_scipys_minimum_on_a_non_plume_problem(method):
    """Second method: scipy.optimize.least_squares (trf, exact Jacobian, tolerances 1e-14) from
    the same start. Both stop where the step is below ~1e-12 relative; rounding in the gradient
    (~eps |J| |r|) moves the minimiser by about eps cond(J)^2 (cond(J) ~ 2.5 here), so x agrees to
    1e-10 relative, and the cost, flat to second order there, to 1e-12 relative."""
    residual, jacobian, objective = _decay()
    x0 = np.array([1.0, 0.5])
    res = least_squares(objective, x0, np.full(2, -np.inf), np.full(2, np.inf), method=method,
                        admissible=lambda x: True, max_iter=200, tol=1e-14)
    ref = scipy_least_squares(residual, x0, jac=jacobian, ftol=1e-14, xtol=1e-14, gtol=1e-14)
    assert res.success, res.message
    assert res.at.cost == pytest.approx(ref.cost, rel=1e-12)
    np.testing.assert_allclose(res.x, ref.x, rtol=1e-10)


def test_solver_keeps_iterates_in_the_box_and_admissible_set():
    """Property: with an upper bound below the unconstrained minimum (b = 1.3) every evaluated
    point lies in the box and passes the admissibility test; the solution sits on the bound."""
    _residual, _jacobian, objective = _decay()
    seen = []

    def recording(x):
        seen.append(np.array(x))
        return objective(x)

    lo, hi = np.array([0.0, 0.0]), np.array([10.0, 1.0])
    res = least_squares(recording, np.array([1.0, 0.5]), lo, hi, admissible=lambda x: x[0] > 0.5,
                        max_iter=200)
    assert all((x >= lo).all() and (x <= hi).all() and x[0] > 0.5 for x in seen)
    assert res.x[1] == 1.0


def test_flat_objective_stops_with_the_callers_message():
    """Property: the caller's ``flat`` test ends the solve before any step, with its message."""
    _residual, _jacobian, objective = _decay()
    res = least_squares(objective, np.array([1.0, 0.5]), np.full(2, -np.inf), np.full(2, np.inf),
                        admissible=lambda x: True, flat=lambda ev: "flat here")
    assert (res.success, res.message, res.n_iter) == (False, "flat here", 0)
