"""Nonlinear least-squares fits (6.1): recovery, agreement between methods, error paths."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest
from _bounds import assert_same_minimum
from scipy.optimize import least_squares

from optsample.errors import ConfigError, DataError, SolverError
from optsample.estimation import Estimate, Estimator, Prior, fisher_information, fit
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1
NOISE = 0.5
METHODS = ["gauss-newton", "levenberg-marquardt", "ipopt"]


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


@pytest.fixture(scope="module")
def data():
    """200 samples of the Table 7.1 plume (truth field, not the model) around the source,
    spread over 100..1000 s, with Gaussian noise."""
    rng = np.random.default_rng(42)
    n = 200
    q = np.column_stack([rng.uniform(62, 98, n), rng.uniform(62, 98, n), rng.uniform(100, 1000, n)])
    field = ImpulsePlumeField(*TRUTH)
    y = field.concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, NOISE, n)
    return q, y


def _start(factor=1.1):
    return TRUTH * factor


@pytest.fixture(scope="module")
def fits(model, data):
    q, y = data
    return {m: fit(model, q, y, _start(), noise_std=NOISE, method=m) for m in METHODS}


@pytest.mark.parametrize("method", METHODS)
def test_methods_recover_truth(fits, method):
    """Oracle: the truth that made the data (Table 7.1). Each method converges and every
    parameter lies within 4 Cramér–Rao standard deviations of the truth."""
    est = fits[method]
    assert isinstance(est, Estimate)
    assert est.success, est.message
    z = np.abs(est.theta - TRUTH) / est.std
    assert np.all(z < 4.0), dict(zip(est.param_names, z))


@pytest.mark.parametrize("method", METHODS[1:])
def test_methods_agree_with_gauss_newton(fits, method):
    """Oracle: second method. All methods minimise the same cost: estimate and cost agree with
    Gauss–Newton to the bound the solvers' stopping rule gives (_assert_same_minimum)."""
    _assert_same_minimum(fits["gauss-newton"], fits[method].theta, fits[method].cost)


#: The estimators' stopping tolerance (Estimator's default ``tol``): the relative cost change
#: below which they stop; IPOPT (tol 1e-12) and scipy (ftol 1e-15) stop tighter. The bound it
#: gives (tests/_bounds.py) is a Mahalanobis distance of 3e-4 here; observed: 4e-7 at the most.
TOL = 1e-10


def _assert_same_minimum(a, theta, cost):
    assert_same_minimum(a.theta, a.fim, a.cost, theta, cost, TOL)


def test_gauss_newton_agrees_with_scipy_least_squares(model, data, fits):
    """Oracle: second method. scipy.optimize.least_squares (trf, finite differences, tight
    tolerances, x_scale = |start|) on the same residuals (y - C) / sigma from the same start:
    the same minimum (scipy's cost is also 0.5 sum r^2), to the bound of _assert_same_minimum."""
    q, y = data
    qT = q.T.copy()

    def residual(theta):
        return (y - np.asarray(model.function(qT, theta, np.zeros(2))).ravel()) / NOISE

    start = _start()
    sol = least_squares(residual, start, x_scale=np.abs(start), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    _assert_same_minimum(fits["gauss-newton"], sol.x, sol.cost)


def test_covariance_is_inverse_fim_at_estimate(model, data, fits):
    """Oracle: definition (6.2)-(6.3). Estimate.covariance equals inv(fisher_information) at the
    estimate, and fim equals that FIM (relative 1e-8 on the diagonal)."""
    q, _ = data
    est = fits["gauss-newton"]
    F = fisher_information(model, q, est.theta, noise_std=NOISE)
    np.testing.assert_allclose(est.fim, F, rtol=1e-8, atol=1e-8 * np.abs(F).max())
    np.testing.assert_allclose(np.diag(est.covariance), np.diag(np.linalg.inv(F)), rtol=1e-6)


def test_residual_covariance_scales_with_residual_variance(fits):
    """Oracle: definition. covariance_residual = covariance * chi^2 / (n - p) (no prior); with the
    true noise level the factor chi^2/(n - p) lies within 5 of its std sqrt(2/(n-p)) of 1."""
    est = fits["gauss-newton"]
    ratio = 2 * est.cost / (est.n_samples - 7)
    np.testing.assert_allclose(est.covariance_residual, est.covariance * ratio, rtol=1e-8)
    assert abs(ratio - 1) < 5 * np.sqrt(2 / (est.n_samples - 7))


def test_nonfinite_samples_are_dropped_counted_and_warned(model, data):
    """Oracle: property. Replacing 5 samples by NaN/inf drops exactly those 5 (n_dropped = 5,
    n_samples = n - 5, a RuntimeWarning) and gives the same estimate as fitting without them."""
    q, y = data
    y2 = y.copy()
    bad = [0, 3, 7, 11, 19]
    y2[bad[:3]] = np.nan
    y2[bad[3]] = np.inf
    q2 = q.copy()
    q2[bad[4], 0] = np.nan
    est_ = Estimator(model, noise_std=NOISE)
    with pytest.warns(RuntimeWarning, match="dropped 5 of 200 samples"):
        est = est_.fit(q2, y2, _start())
    assert est.n_dropped == 5 and est.n_samples == 195
    keep = np.setdiff1d(np.arange(len(y)), bad)
    ref = est_.fit(q[keep], y[keep], _start())
    np.testing.assert_allclose(est.theta, ref.theta, rtol=1e-12)


def test_too_few_samples_is_a_config_error(model, data):
    """Oracle: error path. 6 samples for 7 parameters: ConfigError naming the count (bad input);
    9 samples of which 3 are NaN: DataError (a condition of the data, not a ConfigError)."""
    q, y = data
    with pytest.raises(ConfigError, match="at least 7 finite samples .* got 6"):
        fit(model, q[:6], y[:6], _start(), noise_std=NOISE)
    y2 = y[:9].copy()
    y2[:3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(DataError, match="got 6") as info:
            fit(model, q[:9], y2, _start(), noise_std=NOISE)
    assert isinstance(info.value, SolverError) and not isinstance(info.value, ConfigError)


@pytest.mark.parametrize("method", ["gauss-newton", "levenberg-marquardt"])
def test_failed_solve_returns_unsuccessful_estimate(model, data, method):
    """Oracle: property. One iteration from 20% off cannot converge: success is False, the
    message says why, nothing is raised, and theta is admissible."""
    q, y = data
    est = fit(model, q, y, _start(1.2), noise_std=NOISE, method=method, max_iter=1)
    assert not est.success
    assert "max_iter=1" in est.message
    assert model.is_admissible(est.theta)


def test_t0_bound_and_box_bounds_hold(model, data):
    """Oracle: property. t0 stays before the first sample above 5 sigma, and a box bound that
    excludes the truth (Dxx <= 0.06) is active at the estimate (Dxx = 0.06 to 1e-12)."""
    q, y = data
    est = fit(model, q, y, _start(), noise_std=NOISE, bounds={"Dxx": (1e-6, 0.06)})
    t_seen = q[y > 5 * NOISE, 2].min()
    assert est.theta[6] < t_seen
    assert est.theta[0] == pytest.approx(0.06, rel=1e-12)
    assert model.is_admissible(est.theta)


def test_start_after_first_detection_is_clipped(model, data):
    """Oracle: truth. A start with t0 = 500 s, after the first detection, is clipped to the
    t0 bound and the fit still recovers t0 within 4 CRLB std."""
    q, y = data
    start = TRUTH.copy()
    start[6] = 500.0
    est = fit(model, q, y, start, noise_std=NOISE)
    assert est.success
    assert abs(est.theta[6] - TRUTH[6]) < 4 * est.std[6]


def test_prior_makes_few_samples_identifiable(model, data):
    """Oracle: property. Eight samples far from the plume carry almost no information; with a
    prior (20% std) the covariance is finite and no larger than the prior's covariance."""
    q, y = data
    far = np.column_stack([np.full(8, 10.0), np.linspace(0, 20, 8), np.linspace(100, 200, 8)])
    std = 0.2 * np.maximum(np.abs(TRUTH), [0.1, 0.1, 0.1, 1, 10, 10, 10])
    prior = Prior.from_std(_start(), std)
    est = fit(model, far, np.zeros(8), _start(), noise_std=NOISE, prior=prior)
    assert np.all(np.isfinite(est.covariance))
    assert np.all(np.diag(est.covariance) <= std**2 * (1 + 1e-9))


def test_estimator_reuses_its_graphs(model, data):
    """Oracle: property. An Estimator fitted twice (growing data within one capacity bucket)
    builds one IPOPT solver, and the warm-started second fit equals a cold fit."""
    q, y = data
    est_ = Estimator(model, noise_std=NOISE, method="ipopt")
    first = est_.fit(q[:150], y[:150], _start())
    second = est_.fit(q[:190], y[:190], first.theta)
    assert len(est_._ipopt_cache) == 1
    cold = fit(model, q[:190], y[:190], _start(), noise_std=NOISE, method="gauss-newton")
    np.testing.assert_allclose(second.theta, cold.theta, rtol=1e-6)


def test_exact_hessian_ipopt_agrees(model, data, fits):
    """Oracle: second method. IPOPT with the exact Hessian of the Lagrangian reaches the same
    minimiser as Gauss–Newton (1e-6 relative)."""
    q, y = data
    est = fit(model, q, y, _start(), noise_std=NOISE, method="ipopt", hessian="exact")
    assert est.success, est.message
    np.testing.assert_allclose(est.theta, fits["gauss-newton"].theta, rtol=1e-6)


def test_bad_inputs(model, data):
    """Oracle: error paths, each with a message naming the field and value."""
    q, y = data
    with pytest.raises(ConfigError, match="method must be one of"):
        fit(model, q, y, _start(), noise_std=NOISE, method="newton")
    with pytest.raises(ConfigError, match="noise_std must be > 0"):
        fit(model, q, y, _start(), noise_std=-1.0)
    with pytest.raises(ConfigError, match="y must have one entry per row of q"):
        fit(model, q, y[:-1], _start(), noise_std=NOISE)
    with pytest.raises(ConfigError, match="theta0: dispersion tensor D must be positive definite"):
        fit(model, q, y, [0.07, 0.07, 0.1, 5e6, 80, 80, 30], noise_std=NOISE)
    with pytest.raises(ConfigError, match="bounds for Dxx must satisfy low < high"):
        fit(model, q, y, _start(), noise_std=NOISE, bounds={"Dxx": (1.0, 0.0)})
    with pytest.raises(ConfigError, match="bounds has unknown parameter 'D'"):
        fit(model, q, y, _start(), noise_std=NOISE, bounds={"D": (0.0, 1.0)})
    with pytest.raises(ConfigError, match="theta0 is missing parameter 't0'"):
        fit(model, q, y, dict(zip(model.param_names[:6], TRUTH)), noise_std=NOISE)
    with pytest.raises(ConfigError, match=r"q must be an \(n, 3\) array"):
        fit(model, q[:, :2], y, _start(), noise_std=NOISE)


def test_compiled_and_virtual_machine_terms_agree(model, data, fits):
    """Oracle: second method. The JIT-compiled per-sample terms and CasADi's virtual machine
    (jit=False) evaluate the same expression: same estimate to 1e-10, same cost to 1e-12. Where
    gcc is on PATH (shutil.which) the default Estimator must really be the compiled one, else
    this would compare the virtual machine with itself."""
    q, y = data
    if shutil.which("gcc") is not None:
        assert Estimator(model, noise_std=NOISE).compiled
    vm = Estimator(model, noise_std=NOISE, jit=False)
    assert not vm.compiled
    est = vm.fit(q, y, _start())
    np.testing.assert_allclose(est.theta, fits["gauss-newton"].theta, rtol=1e-10)
    assert est.cost == pytest.approx(fits["gauss-newton"].cost, rel=1e-12)
