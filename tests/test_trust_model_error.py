"""The residual test with a relative model error (optsample.estimation.trust, ``model_error``):
against a direct chi-square computation, its acceptance rate when the residuals carry the stated
model error, and its bad-input errors."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import chi2

from optsample.errors import ConfigError
from optsample.estimation.trust import TrustRule, model_error_chi2

NAMES = ("x0", "y0", "q0")
COV = np.diag([1.0, 1.0, 1e-4])  # std(x0, y0) = 1 m: localised for any length > 1 m


def _decide(rule, r, c, sigma):
    return rule.decide(param_names=NAMES, theta=np.zeros(3), covariance=COV, scale=np.ones(3),
                       cost=0.5 * float(np.sum((r / sigma) ** 2)), n_samples=len(r),
                       formation_size=8.0, residuals=r, predicted=c, noise_std=sigma)


def test_statistic_against_a_direct_sum():
    """Oracle: a direct computation. On constructed residuals the statistic is the loop
    sum of r_i^2 / (sigma^2 + kappa^2 C_i^2); with kappa = 0 it is sum((r / sigma)^2), twice the
    plain fit's cost."""
    rng = np.random.default_rng(3)
    c = rng.uniform(0.0, 2.0, 50)
    r = rng.normal(0.0, 0.1, 50)
    sigma, kappa = 0.01, 0.3
    direct = 0.0
    for ri, ci in zip(r, c):
        direct += ri * ri / (sigma * sigma + kappa * kappa * ci * ci)
    assert model_error_chi2(r, c, sigma, kappa) == pytest.approx(direct, rel=1e-12)
    assert model_error_chi2(r, c, sigma, 0.0) == pytest.approx(float(np.sum((r / sigma) ** 2)),
                                                               rel=1e-12)
    with pytest.raises(ValueError):
        model_error_chi2(r, c[:-1], sigma, kappa)


def test_kappa_zero_is_the_old_test():
    """Oracle: the old rule and scipy's chi-square survival function. With model_error = 0 the
    decision (and its reason) is that of the rule without the term, for costs on both sides of
    the 1 - alpha quantile, and equals chi2.sf(2 cost, n - p) >= alpha."""
    n, alpha = 120, 1e-3
    old, new = TrustRule("localised", alpha=alpha), TrustRule("localised", alpha=alpha, model_error=0.0)
    q = chi2.ppf(1 - alpha, n - len(NAMES))
    for two_cost in (0.5 * q, q - 1e-6, q + 1e-6, 2.0 * q):
        kw = dict(param_names=NAMES, theta=np.zeros(3), covariance=COV, scale=np.ones(3),
                  cost=0.5 * two_cost, n_samples=n, formation_size=8.0)
        a, b = old.decide(**kw), new.decide(**kw, residuals=np.ones(n), predicted=np.ones(n),
                                            noise_std=0.01)
        assert a == b
        assert a.consistent == (chi2.sf(two_cost, n - len(NAMES)) >= alpha)


def test_model_error_of_the_stated_size_is_accepted_at_the_stated_rate():
    """Oracle: the chi-square distribution. Residuals r_i = kappa C_i eta_i + sigma eps_i
    (eta, eps standard normal) have the variance sigma^2 + kappa^2 C_i^2, so the statistic is
    chi-square with n degrees of freedom and the test (quantile at n - p dof) accepts with the
    probability P(chi2_n <= chi2_{1-alpha}(n - p)), here 0.904; over 2000 draws within 4 binomial
    stds. The same residuals fail the noise-only test (kappa = 0) every time, and a kappa of a
    third of the residuals' accepts almost never."""
    rng = np.random.default_rng(11)
    n, sigma, kappa, alpha, draws = 150, 0.01, 0.3, 0.05, 2000
    c = rng.uniform(0.05, 1.0, n)
    expected = chi2.cdf(chi2.ppf(1 - alpha, n - len(NAMES)), n)
    rule = TrustRule("localised", alpha=alpha, model_error=kappa)
    plain = TrustRule("localised", alpha=alpha)
    small = TrustRule("localised", alpha=alpha, model_error=kappa / 3)
    acc = acc_plain = acc_small = 0
    for _ in range(draws):
        r = kappa * c * rng.standard_normal(n) + sigma * rng.standard_normal(n)
        acc += _decide(rule, r, c, sigma).trusted
        acc_plain += _decide(plain, r, c, sigma).trusted
        acc_small += _decide(small, r, c, sigma).trusted
    sd = math.sqrt(expected * (1 - expected) / draws)
    assert abs(acc / draws - expected) < 4 * sd
    assert acc_plain == 0
    assert acc_small / draws < 0.01


def test_a_rule_with_model_error_needs_the_residuals():
    """Oracle: construction. model_error > 0 without the residuals is a ValueError (a caller's
    bug), not a silent fall back to the noise-only test."""
    with pytest.raises(ValueError, match="residuals"):
        TrustRule("localised", model_error=0.2).decide(
            param_names=NAMES, theta=np.zeros(3), covariance=COV, scale=np.ones(3), cost=1.0,
            n_samples=10, formation_size=8.0)


@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf, "large"])
def test_bad_kappa_is_a_config_error(value):
    """Oracle: the house rule on bad input: a one-line ConfigError naming the setting and the
    value."""
    with pytest.raises(ConfigError, match="model_error") as info:
        TrustRule("localised", model_error=value)
    assert "\n" not in str(info.value)


def test_trust_seeker_reads_the_fit_residuals():
    """Oracle: a second computation. The switching seeker's residuals are y - C(theta) at the
    fit's samples (the last n_samples finite rows, the model evaluated directly), and its
    decision is the rule's on them: the same data are trusted with a model error of their size
    and not without."""
    from optsample.experiments import problem2
    from optsample.models import plume_model
    from optsample.world.region import Region

    grid = Region.rectangle(40.0, 40.0, []).rasterise(2.0)
    model = plume_model("diffusion-2d")
    theta = np.array([0.5, 0.5, 0.0, 1e4, 20.0, 20.0, 0.0])
    rng = np.random.default_rng(5)
    n_fit = 200
    q = np.column_stack([rng.uniform(10, 30, n_fit + 1), rng.uniform(10, 30, n_fit + 1),
                         np.full(n_fit + 1, 300.0)])
    c = model.value(q, theta)
    y = c * (1 + 0.2 * rng.standard_normal(n_fit + 1)) + 0.01 * rng.standard_normal(n_fit + 1)
    y[0] = np.nan  # dropped by the fit
    cov = np.diag(np.full(model.n_params, 1e-2))
    e = SimpleNamespace(theta=theta, covariance=cov, n_samples=n_fit,
                        cost=0.5 * float(np.nansum(((y - c) / 0.01) ** 2)))
    ctx = SimpleNamespace(estimate=e, logdet_fim=0.0, q=q, y=y, wind_model=np.zeros(2))

    def seeker(kappa):
        rule = TrustRule("localised", alpha=1e-3, model_error=kappa)
        return problem2.TrustSeeker(grid, model.param_names, speed=1.0, Ts=1.0, tau=4.0,
                                    advance_radius=0.5, j_min=0.0, rule=rule, model=model,
                                    formation_size=8.0, noise_std=0.01)

    s = seeker(0.3)
    r, pred = s.residuals(ctx, e)
    np.testing.assert_allclose(pred, c[1:], rtol=1e-12)
    np.testing.assert_allclose(r, y[1:] - c[1:], rtol=1e-12, atol=1e-15)
    assert s.trusted(ctx)
    assert not seeker(0.0).trusted(ctx)
