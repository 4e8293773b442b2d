"""The sensor's lag modelled in the fit (optsample.estimation.lag): the operator, its Jacobian,
the fit on lagged readings and the Fisher information of lagged readings."""

from __future__ import annotations

import numpy as np
import pytest
from _bounds import central

from optsample.errors import ConfigError
from optsample.estimation import Estimator
from optsample.estimation.lag import lag_operator, lagged_fisher_information
from optsample.estimation.robust import RobustEstimator
from optsample.models import plume_model
from optsample.world.sensors import SensorModel

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1
TAU = 2.0  # s, the realistic Problem 1 sensor's lag
NOISE = 0.5


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


def _tracks(n_steps=150, dt=1.0, t_start=150.0):
    """Three agents crossing the plume at 0.3 m/s, one sample per agent every ``dt`` s, rows in
    time order (step by step, agents 0, 1, 2), as a mission stores them."""
    k = np.arange(n_steps)
    t = t_start + dt * k
    rows = []
    for a, (x0, y0, vx, vy) in enumerate([(60.0, 75.0, 0.3, 0.05), (100.0, 85.0, -0.3, -0.02),
                                          (75.0, 60.0, 0.04, 0.3)]):
        rows.append(np.column_stack([x0 + vx * dt * k, y0 + vy * dt * k, t, np.full(n_steps, a)]))
    q = np.stack(rows, axis=1).reshape(-1, 4)  # (step, agent) -> row
    return q[:, :3], q[:, 3].astype(int)


def test_operator_equals_sensor_model_lag():
    """Oracle (second method): SensorModel.read_series's own lag (noiseless sensor) applied to
    each agent's signal equals L applied to the interleaved rows, for uneven sampling times."""
    rng = np.random.default_rng(3)
    n = 40
    t = np.cumsum(rng.uniform(0.3, 3.0, n))
    sensor = SensorModel(lag_tau=TAU)
    agent = np.tile([0, 1], n)
    u = rng.uniform(0, 10, 2 * n)
    tt = np.repeat(t, 2)
    L = lag_operator(agent, tt, TAU)
    got = L.apply(u)
    for a in (0, 1):
        state, want = None, []
        for k in range(n):  # the sensor's step with each interval's own dt
            dt = t[k] - t[k - 1] if k else 1.0
            r, state = sensor.read(np.array([u[2 * k + a]]), np.random.default_rng(0), dt=dt,
                                   state=state)
            want.append(r.values[0])
        np.testing.assert_allclose(got[agent == a], want, rtol=1e-13, atol=1e-13)
    M = L.matrix()
    assert np.allclose(np.triu(M, 1), 0.0)  # property: lower triangular, rows sum to 1
    np.testing.assert_allclose(M.sum(axis=1), 1.0, rtol=1e-13)
    np.testing.assert_allclose(M @ u, got, rtol=1e-12)


def test_operator_bad_input():
    """Property: bad input is a ConfigError naming what was expected."""
    with pytest.raises(ConfigError, match="time constant"):
        lag_operator([0, 0], [0.0, 1.0], 0.0)
    with pytest.raises(ConfigError, match="forward in time"):
        lag_operator([0, 0], [1.0, 1.0], 2.0)


def test_lagged_jacobian_central_differences(model):
    """Oracle (second method): the lag-aware Jacobian L J (exact AD sensitivities, filtered)
    equals central differences of the lagged prediction L C(theta)."""
    q, agent = _tracks(60)
    L = lag_operator(agent, q[:, 2], TAU)
    _c, jac = model.value_and_jacobian(q, TRUTH)
    lj = L.apply(jac)
    # tolerance per parameter: 10 (truncation by Richardson + rounding eps max|L C| / h),
    # tests/_bounds.py (observed: 0.4 to 1.4 times the sum of the two estimates)
    fd, tol = central(lambda th: L.apply(model.value(q, th)), TRUTH, 1e-6 * np.abs(TRUTH))
    assert np.all(np.abs(lj - fd) <= tol[None, :]), np.abs(lj - fd).max(axis=0) / tol


def _lagged_data(model, drop_rate=0.05):
    q, agent = _tracks()
    L = lag_operator(agent, q[:, 2], TAU)
    y = L.apply(model.value(q, TRUTH))
    dropped = np.random.default_rng(11).random(y.size) < drop_rate
    return q, agent, L, np.where(dropped, np.nan, y), dropped


def test_fit_recovers_theta_on_noiseless_lagged_data(model):
    """Oracle (property): on noiseless lagged readings (5 % dropped, still advancing the lag)
    the lag-aware fit from a start 5 % off recovers the truth to 1e-6 relative, while the fit
    that ignores the lag is biased (measured on these tracks: Dxx +5.8 %, Dyy +8.6 %, C0 +15 %,
    t0 -58 %; asserted: Dxx more than 1 % off)."""
    q, _agent, L, y, dropped = _lagged_data(model)
    start = TRUTH * np.array([1.05, 0.95, 1.05, 0.95, 1.0, 1.0, 1.0]) + np.array([0, 0, 0, 0, 1, -1, 3])
    est = Estimator(model, noise_std=NOISE)
    e = est.fit(q, y, start, lag=L)
    # an exactly zero residual ends the trust region's iteration at a "collapsed" step (the
    # solver's stopping rule; the plain fit of noiseless unlagged data stops so too): judged on
    # theta and the cost
    assert e.cost < 1e-18, e.message
    np.testing.assert_allclose(e.theta, TRUTH, rtol=1e-6)
    tiny = est.fit(q, y + 1e-6 * np.random.default_rng(1).standard_normal(y.size), start, lag=L)
    assert tiny.success, tiny.message  # readings off by 2e-6 noise stds: converged
    np.testing.assert_allclose(tiny.theta, TRUTH, rtol=1e-6)
    assert e.n_samples == int(np.sum(~dropped))
    keep = ~dropped
    with pytest.warns(RuntimeWarning):  # the plain fit drops the NaN rows and says so
        plain = est.fit(q, y, start)
    rel = np.abs(plain.theta - TRUTH) / np.abs(TRUTH)
    assert rel[0] > 1e-2, rel  # the unmodelled lag's bias on Dxx
    # the robust fit with the same operator (one-sided residuals for the rows below a limit)
    limit = 1.0
    cen = keep & (y < limit)
    y_r = np.where(cen, limit, y)
    r = RobustEstimator(model, noise_std=NOISE, loss="huber", f_scale=1.345).fit(
        q, y_r, start, censored=cen, lag=L)
    np.testing.assert_allclose(r.theta, TRUTH, rtol=1e-6)
    assert est.fit(q[keep], y[keep], start).theta is not None  # the default path still runs


def test_fim_of_lagged_readings_by_finite_differences(model):
    """Oracle (second method): the FIM of the lagged readings equals G^T G / sigma^2 with G the
    central differences of the lagged prediction (dropped rows advance the lag, carry no
    information); also the lag-aware fit's own information at the truth."""
    q, _agent, L, y, dropped = _lagged_data(model)
    keep = ~dropped
    F = lagged_fisher_information(model, q, TRUTH, L, keep, noise_std=NOISE)
    fd, tol = central(lambda th: L.apply(model.value(q, th)), TRUTH, 1e-6 * np.abs(TRUTH))
    G = fd[keep]
    F_fd = G.T @ G / NOISE**2
    # every entry of column j of G is within tol_j (tests/_bounds.py), so its norm within
    # r_j = sqrt(n) tol_j, and |dF_ij| <= (|G_i| r_j + r_i |G_j| + r_i r_j) / sigma^2 (Cauchy-Schwarz)
    r = np.sqrt(keep.sum()) * tol
    g = np.linalg.norm(G, axis=0)
    bound = (np.outer(g, r) + np.outer(r, g) + np.outer(r, r)) / NOISE**2
    assert np.all(np.abs(F - F_fd) <= bound), np.abs(F - F_fd) / bound
    e = Estimator(model, noise_std=NOISE).fit(q, y, TRUTH, lag=L)
    # started at the truth on noiseless readings, the fit stays there (gradient zero), so the two
    # FIMs are one sum of n products G_ki G_kj / sigma^2 in two orders: each within
    # n eps sum_k |G_ki G_kj| / sigma^2 <= n eps sqrt(F_ii F_jj) (Cauchy-Schwarz) of the exact sum
    assert np.array_equal(e.theta, TRUTH), e.message
    d = np.sqrt(np.diag(F))
    assert np.all(np.abs(e.fim - F) <= 2 * keep.sum() * np.finfo(float).eps * np.outer(d, d))


def test_lag_argument_checked(model):
    """Property: a lag operator of the wrong size is a ConfigError naming ``lag``."""
    q, _agent, L, y, _d = _lagged_data(model)
    with pytest.raises(ConfigError, match="lag must be a LagOperator"):
        Estimator(model, noise_std=NOISE).fit(q[:-3], y[:-3], TRUTH, lag=L)


def test_mission_hands_the_fit_the_sequence_and_its_operator(model):
    """Oracle (second method): in a mission with a noiseless lagged sensor (10 % dropouts, one
    agent leaving the fleet), every fit gets all rows so far, NaN exactly at the dropouts, and a
    lag operator whose prediction from the truth at the logged points equals the readings the
    sensor itself reported (SensorBank's per-agent lag); the belief's FIM is the lagged readings'
    (lagged_fisher_information of the exact rows at the estimate)."""
    from optsample.estimation import Estimate
    from optsample.mission import Belief, FitPolicy, Sample, mission
    from optsample.planning.base import Hold
    from optsample.robots import CommunicationGraph, Formation, FormationController
    from optsample.world.analytic import ImpulsePlumeField
    from optsample.world.region import Region

    calls = []

    class Recording:
        def fit(self, q, y, theta0, **kw):
            calls.append((np.array(q), np.array(y), kw))
            cov = np.eye(7) * 1e-6 * TRUTH ** 2
            return Estimate(theta=TRUTH.copy(), covariance=cov, covariance_residual=cov,
                            success=True, message="ok", n_iter=1, cost=1.0, method="stub",
                            n_samples=int(np.isfinite(y).sum()), n_dropped=0,
                            param_names=model.param_names, fim=np.linalg.inv(cov))

    ctrl = FormationController(Formation.square(6.0), CommunicationGraph.ring(4), gamma=1.0,
                               alpha=1.0, k=0.5, d=0.5, v_max=2.0, omega_max=3.0)
    sensor = SensorModel(lag_tau=TAU, dropout_rate=0.1)
    field = ImpulsePlumeField(*TRUTH)
    log = mission(field=field, model=model, planner=Hold(), controller=ctrl, start=(95.0, 80.0),
                  theta0=TRUTH * 1.1, noise_std=NOISE, Ts=1.0, n_steps=40,
                  rng=np.random.default_rng(4), estimator=Recording(), fit=FitPolicy(every=10),
                  region=Region.rectangle(160.0, 160.0), t_start=200.0, substeps=5, sensor=sensor,
                  dropouts=[(3, 215.0)], model_lag=True)
    assert len(calls) >= 2
    truth = field.concentration(log.q[:, :2], log.q[:, 2])
    for q, y, kw in calls:
        n = len(y)
        np.testing.assert_array_equal(q, log.q[:n])
        np.testing.assert_array_equal(np.isnan(y), log.sensor_dropped[:n])
        pred = kw["lag"].apply(truth[:n])
        ok = ~log.sensor_dropped[:n]
        np.testing.assert_allclose(pred[ok], log.y[:n][ok], rtol=1e-12, atol=1e-14)
    assert log.sensor_dropped.any() and log.n_samples == 4 * 15 + 3 * 25
    # the belief's FIM: the lagged readings' at the estimate (the stub's: the truth), rebuilt
    # from the log by the operator of the logged agents and times
    b = Belief.prior(model, TRUTH, np.zeros(2), detected=True)
    b.lag_tau = TAU
    for k in range(40):
        rows = log.sample_step == k
        b.add(Sample(q=log.q[rows], y=log.y[rows], wind=np.zeros((rows.sum(), 2)),
                     dropped=log.sensor_dropped[rows], censored=log.sensor_censored[rows],
                     saturated=log.sensor_saturated[rows], agent=log.sample_agent[rows]),
              model, NOISE, measured_wind=False, detect_level=0.0)
    F = lagged_fisher_information(model, log.q, TRUTH,
                                  lag_operator(log.sample_agent, log.q[:, 2], TAU),
                                  ~log.sensor_dropped, noise_std=NOISE)
    np.testing.assert_allclose(b.F, F, rtol=1e-12)
    np.testing.assert_array_equal(b.agent, log.sample_agent)


def test_schema_key_sensor_lag():
    """Property: fit.sensor_lag takes model | ignore (a one-line ConfigError otherwise); model
    with a lagged sensor asks the mission to model it, ignore or no lag does not."""
    from optsample.experiments import sensing
    from optsample.study import load_study

    cfg = load_study("problem1_sensors").config
    sensor = sensing.sensor_model(cfg, sensing.realistic_problem1)
    assert cfg["fit"]["sensor_lag"] == "model" and sensor.lag_tau == 2.0
    assert sensing.model_lag(cfg, sensor)
    assert not sensing.model_lag({"fit": {"sensor_lag": "ignore"}}, sensor)
    assert not sensing.model_lag(cfg, SensorModel(noise_std=1.0))
    assert not sensing.model_lag(cfg, None)
    with pytest.raises(ConfigError, match="fit.sensor_lag must be 'model' or 'ignore', got 'maybe'"):
        load_study("problem1_sensors", ["fit.sensor_lag=maybe"])
