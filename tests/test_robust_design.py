"""Tests of the robust (ED / maximin) D-optimal criteria and the robust greedy planner
(optsample.estimation.robust_design, optsample.planning.robust_greedy)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from _bounds import central

from optsample import plume_model
from optsample.errors import ConfigError
from optsample.estimation import fisher_information, parameter_scale, scale_fim
from optsample.estimation.robust_design import (
    laplace_samples,
    robust_expression,
    robust_value,
    softmin,
    standard_draws,
)
from optsample.mission import PlanContext
from optsample.planning.greedy import GreedyDOptimal
from optsample.planning.robust_greedy import RobustGreedyDOptimal
from optsample.robots import Formation

THETA = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


def _design(rng, n=60):
    return np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n),
                            rng.uniform(200, 900, n)])


def _random_spd(rng, S, p):
    out = []
    for _ in range(S):
        A = rng.standard_normal((p, p + 3))
        out.append(A @ A.T + 0.1 * np.eye(p))
    return np.array(out)


def test_robust_value_matches_numpy_mean_and_min():
    """Oracle: second method, numpy's slogdet averaged / minimised over the same matrices; the
    smoothed minimum lies in [min, min + log(S)/beta] and below the mean (its stated bounds)."""
    rng = np.random.default_rng(1)
    F = _random_spd(rng, 7, 5)
    lds = np.array([np.linalg.slogdet(Fk)[1] for Fk in F])
    assert robust_value(F, "ED") == pytest.approx(lds.mean(), rel=1e-12)
    assert robust_value(F, "maximin") == pytest.approx(lds.min(), rel=1e-12)
    assert robust_value(F, "local") == pytest.approx(lds[0], rel=1e-12)
    for beta in (0.5, 5.0, 50.0):
        sm = robust_value(F, "maximin", smoothing=beta)
        assert lds.min() - 1e-12 <= sm <= lds.min() + np.log(7) / beta + 1e-12
        assert sm <= lds.mean() + 1e-12
    assert softmin([1.0, -np.inf], 3.0) == -np.inf


def test_robust_expression_equals_numeric_value():
    """Oracle: second method, the CasADi expression (unrolled Cholesky) evaluated on the same FIMs
    as robust_value (numpy Cholesky), ED and smoothed maximin, to 1e-10 relative."""
    rng = np.random.default_rng(2)
    F = _random_spd(rng, 5, 4)
    syms = [ca.SX.sym(f"F{k}", 4, 4) for k in range(5)]
    for kind, beta in (("ED", 10.0), ("maximin", 3.0), ("local", 10.0)):
        J, lds = robust_expression(syms, kind, smoothing=beta)
        fn = ca.Function("J", syms, [J])
        got = float(fn(*[ca.DM(Fk) for Fk in F]))
        want = robust_value(F, kind, smoothing=beta if kind == "maximin" else None)
        assert got == pytest.approx(want, rel=1e-10)


def test_laplace_samples_are_antithetic_with_the_stated_covariance(model):
    """Oracle: property (construction): the samples' mean is theta exactly (antithetic pairs) and
    their scatter (1/(S-1)) sum d d^T equals s L (Z^T Z / (S-1)) L^T s for the fixed draws Z, with
    L L^T the scaled covariance, to 1e-10 relative."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((7, 7))
    s = parameter_scale(model, THETA)
    cov_s = 1e-4 * (A @ A.T + np.eye(7))
    cov = cov_s * np.outer(s, s)
    Z = standard_draws(11, 7, seed=5)
    thetas = laplace_samples(model, THETA, cov, Z)
    assert thetas.shape == (11, 7)
    np.testing.assert_allclose(thetas[0], THETA, rtol=0, atol=0)
    np.testing.assert_allclose(thetas.mean(axis=0), THETA, rtol=1e-12)
    d = (thetas - THETA) / s
    scatter = d.T @ d / 10
    lam, V = np.linalg.eigh(cov_s)
    L = V * np.sqrt(lam)
    want = L @ (Z.T @ Z / 10) @ L.T
    np.testing.assert_allclose(scatter, want, rtol=1e-8, atol=1e-14)


def test_laplace_samples_cap_an_unidentified_parameter(model):
    """Oracle: specification: an infinite variance (an unidentified parameter) is sampled at the
    cap max_rel_std times its scale; every sample is finite and admissible."""
    cov = np.diag(np.full(7, np.inf))
    Z = standard_draws(21, 7, seed=0)
    thetas = laplace_samples(model, THETA, cov, Z, max_rel_std=0.2)
    assert np.isfinite(thetas).all()
    assert all(model.is_admissible(t) for t in thetas)
    s = parameter_scale(model, THETA)
    assert np.all(np.abs(thetas - THETA) <= 0.2 * s * np.abs(Z).max() + 1e-9)


def test_even_sample_count_is_a_config_error():
    """Oracle: specification (bad input names the field and the expectation)."""
    with pytest.raises(ConfigError, match="n_samples must be an odd integer"):
        standard_draws(4, 7)


def _ctx(q, theta, cov, fim, centre, t):
    from optsample.estimation import Estimate

    est = Estimate(theta=theta, covariance=cov, covariance_residual=cov, success=True,
                   message="", n_iter=1, cost=0.0, method="gauss-newton", n_samples=len(q),
                   n_dropped=0, param_names=tuple("abcdefg"), fim=fim)
    return PlanContext(t=t, step=0, centre=np.asarray(centre, float), heading=0.0, fleet=None,
                       sensor_xy=np.zeros((4, 2)), q=q, y=np.zeros(len(q)), theta_hat=theta,
                       estimate=est, fim=fim, wind_at_agents=np.zeros((4, 2)),
                       concentration_at_agents=np.zeros(4), trusted=True,
                       wind_model=np.zeros(2))


def test_robust_greedy_gradient_matches_central_differences(model):
    """Oracle: second method, central differences (h = 1e-4 m) of the robust criterion J(chi)
    against the AD gradient, ED and smoothed maximin, to the differences' own error
    (truncation by Richardson, rounding eps |J| / h; tests/_bounds.py)."""
    rng = np.random.default_rng(4)
    q = _design(rng)
    F = fisher_information(model, q, THETA, noise_std=0.1, wind=[0, 0])
    cov = np.linalg.inv(F)
    form = Formation.square(6.0)
    for kind in ("ED", "maximin"):
        pl = RobustGreedyDOptimal(model, form, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0,
                                  criterion=kind, n_samples=5, smoothing=2.0)
        thetas = pl.samples(THETA, cov)
        Fp = np.array([fisher_information(model, q, th, noise_std=0.1, wind=[0, 0])
                       for th in thetas])
        s = parameter_scale(model, THETA)
        chi = np.array([88.0, 74.0])
        J, g, _ = pl.objective(chi, 0.0, thetas, Fp, s, 950.0)
        fd, tol = central(lambda c, pl=pl, th=thetas, Fp=Fp, s=s: pl.objective(
            c, 0.0, th, Fp, s, 950.0)[0], chi, 1e-4, scale=abs(J))
        assert np.all(np.abs(g - fd) <= tol), (kind, g, fd, tol)


def test_robust_greedy_local_equals_the_greedy_planner(model):
    """Oracle: second method: with criterion "local" (one sample, the estimate) the robust planner's
    J and velocity equal GreedyDOptimal's on the same context, to 1e-10 relative."""
    rng = np.random.default_rng(5)
    q = _design(rng)
    F = fisher_information(model, q, THETA, noise_std=0.1, wind=[0, 0])
    form = Formation.square(6.0)
    ctx = _ctx(q, THETA, np.linalg.inv(F), F, [85.0, 70.0], 900.0)
    local = GreedyDOptimal(model, form, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0)
    robust = RobustGreedyDOptimal(model, form, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0,
                                  criterion="local", n_samples=1)
    a, b = local.plan(ctx), robust.plan(ctx)
    assert b.info["J"] == pytest.approx(a.info["J"], rel=1e-10)
    np.testing.assert_allclose(b.velocity, a.velocity, rtol=1e-9, atol=1e-12)


def test_robust_greedy_incremental_past_fim_equals_recomputed(model):
    """Oracle: second method: the past FIMs kept up to date row by row between fits equal the
    FIMs recomputed from all samples at the same parameter samples (to 1e-10 relative)."""
    rng = np.random.default_rng(6)
    q = _design(rng, 80)
    F = fisher_information(model, q[:60], THETA, noise_std=0.1, wind=[0, 0])
    cov = np.linalg.inv(F)
    form = Formation.square(6.0)
    pl = RobustGreedyDOptimal(model, form, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0,
                              criterion="ED", n_samples=3)
    pl.plan(_ctx(q[:60], THETA, cov, F, [85.0, 70.0], 900.0))
    pl.plan(_ctx(q, THETA, cov, F, [85.0, 70.0], 901.0))
    want = np.array([fisher_information(model, q, th, noise_std=0.1, wind=[0, 0])
                     for th in pl.samples(THETA, cov)])
    np.testing.assert_allclose(pl._set.F_past, want, rtol=1e-10)
    s = parameter_scale(model, THETA)
    ld = [np.linalg.slogdet(scale_fim(Fk, s))[1] for Fk in want]
    assert np.isfinite(ld).all()


# ------------------------------------------------------------------------------ hand-over rule
from optsample.estimation.trust import TrustRule, chi2_upper  # noqa: E402

NAMES = ("Dxx", "Dyy", "Dxy", "C0", "x0", "y0", "t0")


def _cov(std_xy, other=0.01):
    d = np.full(7, other) ** 2
    d[4] = d[5] = std_xy ** 2
    return np.diag(d)


@pytest.mark.parametrize("std_xy,cost_factor,trusted,localised,consistent", [
    (1.0, 1.0, True, True, True),       # localised, residuals at their expected size
    (10.0, 1.0, False, False, True),    # source std above the formation's 6 m
    (1.0, 3.0, False, True, False),     # residuals three times their expected chi-square
    (10.0, 3.0, False, False, False),
])
def test_localised_rule_on_constructed_cases(std_xy, cost_factor, trusted, localised, consistent):
    """Oracle: specification (docs/robust.md): trusted iff the x0, y0 CRLB stds are below the
    formation size and 2 cost is below the chi-square 0.999 quantile with n - p dof. The expected
    chi-square is n - p, so cost = 0.5 (n - p) passes and three times that fails at n = 400."""
    n = 400
    rule = TrustRule()
    dec = rule.decide(param_names=NAMES, theta=THETA, covariance=_cov(std_xy), scale=np.ones(7),
                      cost=0.5 * cost_factor * (n - 7), n_samples=n, formation_size=6.0)
    assert (dec.trusted, dec.localised, dec.consistent) == (trusted, localised, consistent)
    if not localised:
        assert "source std" in dec.reason
    if not consistent:
        assert "chi-square" in dec.reason


def test_localised_rule_unidentified_and_too_few_samples():
    """Oracle: specification: an infinite variance or no residual degrees of freedom is never
    trusted, whatever the rest."""
    rule = TrustRule(length=6.0)
    cov = _cov(1.0)
    cov[6, 6] = np.inf
    assert not rule.decide(param_names=NAMES, theta=THETA, covariance=cov, scale=np.ones(7),
                           cost=1.0, n_samples=100).trusted
    assert not rule.decide(param_names=NAMES, theta=THETA, covariance=_cov(1.0), scale=np.ones(7),
                           cost=0.0, n_samples=7).trusted


def test_chi2_upper_known_values():
    """Oracle: tabulated chi-square quantiles (e.g. Abramowitz & Stegun table 26.8): 0.95 quantile
    3.841 at 1 dof and 18.307 at 10 dof."""
    assert chi2_upper(1, 0.05) == pytest.approx(3.8415, abs=1e-4)
    assert chi2_upper(10, 0.05) == pytest.approx(18.307, abs=1e-3)


def test_localised_rule_on_real_fits(model):
    """Oracle: property of the chi-square test: a fit of the right model with the right noise level
    passes; the same data fitted with a noise std claimed ten times too small (residuals ten times
    their stated size) fail it. Data: the Table 7.1 plume sampled around the source with noise 0.1,
    fitted from the truth (a constructed case, not a strategy setting)."""
    from optsample.estimation import fit

    rng = np.random.default_rng(11)
    q = _design(rng, 300)
    y = model.value(q, THETA, [0, 0]) + rng.normal(0.0, 0.1, 300)
    rule = TrustRule()
    for noise, want in ((0.1, True), (0.01, False)):
        e = fit(model, q, y, THETA, wind=[0, 0], noise_std=noise)
        assert e.success
        dec = rule.decide(param_names=model.param_names, theta=e.theta, covariance=e.covariance,
                          scale=parameter_scale(model, e.theta), cost=e.cost, n_samples=300,
                          formation_size=6.0)
        assert dec.consistent is want, dec.reason


def test_trust_rule_bad_input_is_config_error():
    """Oracle: specification: a bad setting is a one-line ConfigError naming the key."""
    with pytest.raises(ConfigError, match="fit.trust.rule"):
        TrustRule(kind="sometimes")
    with pytest.raises(ConfigError, match="fit.trust.alpha"):
        TrustRule(alpha=1.5)


# ------------------------------------------------------------------------------ robust horizon
@pytest.mark.parametrize("kind", ["ED", "maximin"])
def test_robust_horizon_objective_matches_numpy(model, kind):
    """Oracle: second method: the NLP's objective at a control sequence equals robust_value
    (numpy Cholesky) of the per-sample FIMs built with fisher_information at the planned sample
    points (from the NLP's own rollout) plus each sample's past FIM and the regularisation, to
    1e-9 relative; and a solve from the planner's own start ends feasible and no worse."""
    from optsample.planning.horizon import HorizonPlanner

    rng = np.random.default_rng(8)
    q = _design(rng, 60)
    F = fisher_information(model, q, THETA, noise_std=0.1, wind=[0, 0])
    cov = np.linalg.inv(F)
    form = Formation.square(6.0)
    hp = HorizonPlanner(model, form, horizon=3, Ts=5.0, noise_std=0.1, v_max=1.0, omega_max=0.2,
                        criterion=kind, n_samples=3, smoothing=2.0)
    thetas = hp._samples.samples(THETA, cov)
    fims = np.array([fisher_information(model, q, th, noise_std=0.1, wind=[0, 0]) for th in thetas])
    state = [70.0, 75.0, 0.3]
    params = hp.parameters(state, 900.0, THETA, F, theta_samples=thetas, fim_samples=fims)
    u = np.array([0.8, 0.05, 0.6, -0.1, 1.0, 0.0])
    ev = hp.evaluate(u, params)
    s = parameter_scale(model, THETA)
    qs = ev["q"].reshape(-1, 3)
    Fk = np.array([scale_fim(fims[k] + fisher_information(model, qs, thetas[k], noise_std=0.1,
                                                          wind=[0, 0]), s) + 1e-6 * np.eye(7)
                   for k in range(3)])
    want = robust_value(Fk, kind, smoothing=2.0 if kind == "maximin" else None)
    assert ev["logdet"] == pytest.approx(want, rel=1e-9)
    sol = hp.solve(state, 900.0, THETA, F, theta_samples=thetas, fim_samples=fims)
    assert sol.success and sol.max_violation <= 1e-6
    assert sol.objective >= sol.info["objective_start"] - 1e-9


def test_local_horizon_layout_is_unchanged(model):
    """Oracle: property: with the local criterion the NLP parameter vector keeps its layout (one
    theta, one FIM), which the C export (osm_rhc) relies on; a robust planner's theta and fim_past
    slices are S times longer."""
    from optsample.planning.horizon import HorizonPlanner

    form = Formation.square(6.0)
    kw = dict(horizon=2, Ts=5.0, noise_std=0.1, v_max=1.0, omega_max=0.2)
    local = HorizonPlanner(model, form, **kw).parameter_layout()
    robust = HorizonPlanner(model, form, criterion="ED", n_samples=5, **kw).parameter_layout()
    assert local["theta"] == (0, 7) and local["fim_past"][1] - local["fim_past"][0] == 49
    assert robust["theta"][1] - robust["theta"][0] == 35
    assert robust["fim_past"][1] - robust["fim_past"][0] == 5 * 49
    with pytest.raises(ConfigError, match="theta_samples"):
        HorizonPlanner(model, form, criterion="ED", n_samples=3, **kw).parameters(
            [0, 0, 0], 0.0, THETA, None)
