"""Robust fits (optsample.estimation.robust) against scipy.optimize.least_squares."""

from __future__ import annotations

import numpy as np
import pytest
from _bounds import assert_same_minimum
from scipy.optimize import least_squares

from optsample.errors import ConfigError
from optsample.estimation import fit
from optsample.estimation.robust import LOSSES, RobustEstimator, loss_rho
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1
NOISE = 0.5


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


@pytest.fixture(scope="module")
def data():
    """200 samples of the Table 7.1 plume (truth field) with Gaussian noise and 5 % gross outliers
    of +-40 noise stds (seed 7)."""
    rng = np.random.default_rng(7)
    n = 200
    q = np.column_stack([rng.uniform(62, 98, n), rng.uniform(62, 98, n), rng.uniform(100, 1000, n)])
    y = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, NOISE, n)
    out = rng.random(n) < 0.05
    y[out] += np.where(rng.random(out.sum()) < 0.5, -1, 1) * 40 * NOISE
    return q, y, out


def _scipy(model, q, y, start, loss, f_scale, *, censored=None):
    """scipy.optimize.least_squares (trf, exact Jacobian, tight tolerances, x_scale=|start|) on the
    residuals (y - C) / sigma, one-sided where censored."""
    qT = q.T.copy()
    cen = np.zeros(len(y), bool) if censored is None else censored
    p = model.n_params

    def parts(theta):
        c, dc = model.jacobian_function(qT, theta, np.zeros(2))
        c = np.asarray(c).ravel()
        J = -np.asarray(dc).reshape(p, len(y), order="F").T / NOISE
        f = (y - c) / NOISE
        off = cen & (f > 0)
        return np.where(off, 0.0, f), np.where(off[:, None], 0.0, J)

    sol = least_squares(lambda th: parts(th)[0], start, jac=lambda th: parts(th)[1], loss=loss,
                        f_scale=f_scale, x_scale=np.abs(start), xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        max_nfev=2000)
    return sol


@pytest.mark.parametrize("loss", ["linear", "huber", "soft_l1", "cauchy"])
def test_same_minimiser_as_scipy(model, data, loss):
    """Oracle: second method. scipy.optimize.least_squares with the same loss and f_scale on the
    same data from the same start: the same minimum, within the bound of the looser stopping
    tolerance, the estimator's 1e-12 (tests/_bounds.py; observed: 1e-2 to 1e-3 of it)."""
    q, y, _ = data
    start = TRUTH * 1.05
    est = fit(model, q, y, start, noise_std=NOISE, loss=loss, f_scale=2.0) if loss != "linear" else \
        RobustEstimator(model, noise_std=NOISE, loss="linear").fit(q, y, start)
    sol = _scipy(model, q, y, start, loss, 2.0)
    assert est.success, est.message
    assert_same_minimum(est.theta, est.fim, est.cost, sol.x, sol.cost, 1e-12)


def test_linear_loss_matches_the_plain_fit(model, data):
    """Oracle: second method. The linear loss is (6.1): the same minimiser and FIM as the
    trust-region Gauss-Newton of estimation.nls: the same minimum within the bound of the plain
    fit's stopping tolerance 1e-10 (tests/_bounds.py), the FIM to 1e-5 relative."""
    q, y, _ = data
    a = fit(model, q, y, TRUTH * 1.05, noise_std=NOISE)
    b = RobustEstimator(model, noise_std=NOISE, loss="linear").fit(q, y, TRUTH * 1.05)
    assert_same_minimum(a.theta, a.fim, a.cost, b.theta, b.cost, 1e-10)
    np.testing.assert_allclose(b.fim, a.fim, rtol=1e-5, atol=1e-9 * np.abs(a.fim).max())


def test_robust_loss_resists_outliers(model, data):
    """Property: with 5 % outliers of 40 sigma, Huber's estimate of the source position is closer to
    the truth than the plain fit's, and within 4 of its stated std (the weighted FIM)."""
    q, y, _ = data
    a = fit(model, q, y, TRUTH * 1.05, noise_std=NOISE)
    b = fit(model, q, y, TRUTH * 1.05, noise_std=NOISE, loss="huber", f_scale=1.5)
    pos = [4, 5]
    ea = np.hypot(*(a.theta[pos] - TRUTH[pos]))
    eb = np.hypot(*(b.theta[pos] - TRUTH[pos]))
    assert eb < ea
    assert np.all(np.abs(b.theta - TRUTH) < 4 * b.std)


def test_fim_is_weighted_at_solution(model, data):
    """Definition: fim = J^T diag(rho'(u)) J at the estimate (J of the residuals (y - C) / sigma),
    computed here from the model's Jacobian directly: one sum of n products in two orders, each
    within n eps sqrt(F_ii F_jj) of the exact sum (Cauchy-Schwarz on sum |J_ki w_k J_kj|)."""
    q, y, _ = data
    est = fit(model, q, y, TRUTH * 1.05, noise_std=NOISE, loss="cauchy", f_scale=2.0)
    c, J = model.value_and_jacobian(q, est.theta)
    f = (y - c) / NOISE
    _, w = loss_rho("cauchy", (f / 2.0) ** 2)
    F = (J / NOISE).T @ (w[:, None] * J / NOISE)
    d = np.sqrt(np.diag(F))
    assert np.all(np.abs(est.fim - F) <= 2 * len(y) * np.finfo(float).eps * np.outer(d, d))


def test_censored_bound_matches_scipy_one_sided(model, data):
    """Oracle: second method. Readings below a detection limit (the 30 % quantile, reported as the limit) as
    one-sided residuals min(f, 0): the same minimiser as scipy on the same one-sided residuals."""
    q, y, _ = data
    clean = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2])
    y = clean + np.random.default_rng(1).normal(0, NOISE, len(clean))
    limit = float(np.quantile(y, 0.3))  # 30 % of the readings censored
    cen = y < limit
    y = np.where(cen, limit, y)
    est = fit(model, q, y, TRUTH * 1.05, noise_std=NOISE, censored=cen, censored_mode="bound")
    sol = _scipy(model, q, y, TRUTH * 1.05, "linear", 1.0, censored=cen)
    assert est.success, est.message
    np.testing.assert_allclose(est.theta, sol.x, rtol=1e-6)
    drop = fit(model, q, y, TRUTH * 1.05, noise_std=NOISE, censored=cen, censored_mode="drop")
    assert drop.n_samples == len(y) - cen.sum()


@pytest.mark.parametrize("loss", LOSSES)
def test_rho_derivative(loss):
    """Oracle: central differences of rho against rho', on u in [0.01, 20] away from huber's
    kink at u = 1 (further than 2 h), to the differences' own error."""
    u = np.linspace(0.01, 20, 57)
    u = u[np.abs(u - 1) > 1e-3]
    h = 1e-6

    def d(step):
        return (loss_rho(loss, u + step)[0] - loss_rho(loss, u - step)[0]) / (2 * step)

    # rho acts elementwise, so each u is its own one-dimensional difference: truncation by
    # Richardson |D(2h) - D(h)| / 3, rounding eps |rho| / h, 10 times their sum (tests/_bounds.py)
    tol = 10 * (np.abs(d(2 * h) - d(h)) / 3 + np.finfo(float).eps * np.abs(loss_rho(loss, u)[0]) / h)
    assert np.all(np.abs(loss_rho(loss, u)[1] - d(h)) <= tol)


def test_bad_input(model, data):
    """Bad input: one-line ConfigErrors naming the field."""
    q, y, _ = data
    with pytest.raises(ConfigError, match="loss must be one of"):
        fit(model, q, y, TRUTH, noise_std=NOISE, loss="tukey")
    with pytest.raises(ConfigError, match="f_scale"):
        fit(model, q, y, TRUTH, noise_std=NOISE, loss="huber", f_scale=0)
    with pytest.raises(ConfigError, match="ipopt"):
        fit(model, q, y, TRUTH, noise_std=NOISE, loss="huber", method="ipopt")
    with pytest.raises(ConfigError, match="censored must be a boolean"):
        fit(model, q, y, TRUTH, noise_std=NOISE, censored=np.zeros(3, bool))


def test_trust_region_step_with_a_singular_hessian():
    """Oracle: the trust-region subproblem's definition. With a Gauss-Newton matrix that has an
    exactly zero eigenvalue along which the gradient has a component (met by the reweighted fit
    of a Problem 1 mission with the realistic sensor), the step is finite and lies on the
    trust-region boundary (||d|| = delta to 1e-8); it used to divide by zero."""
    from optsample.estimation.solver import trust_region_step as _tr_step

    lam = np.array([0.0, 1.0, 10.0])
    V = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    g = V @ np.array([1.0, 2.0, 3.0])
    d = _tr_step(lam, V, g, 0.5)
    assert np.all(np.isfinite(d))
    assert abs(np.linalg.norm(d) - 0.5) <= 1e-8 * 0.5
    # rank one, the gradient along the one nonzero eigenvalue (as met in that mission): the step
    # is the gradient step cut to the boundary, -delta g / |g|
    lam = np.array([0.0, 0.0, 5.98])
    g = V @ np.array([0.0, 0.0, -27.3])
    np.testing.assert_allclose(_tr_step(lam, V, g, 2.0), -2.0 * g / np.linalg.norm(g), rtol=1e-8)
