"""Bayesian source-term estimation on the computed flow (optsample.planning.ste)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _small_room import small_room
from scipy import stats

from optsample.errors import ConfigError
from optsample.mission import PlanContext
from optsample.planning.ste import FlowSTEPlanner, log_likelihood, mutual_information
from optsample.world.adjoint import SourceReceptor, TransientSourceReceptor, inflow_source
from optsample.world.transport import inlet_inflow, transport

K = 0.05
NOISE = 0.01


@pytest.fixture(scope="module")
def room():
    """16 x 8 cells of 0.5 m, a wall stub, inlets "contaminated" (left) and "A" (floor), an outlet
    on the right (tests/_small_room.py)."""
    grid, problem, flow = small_room()
    openings = {k: inflow_source(problem, flow, K, {k: 1.0}) for k in ("contaminated", "A")}
    centres = {"contaminated": (0.0, 2.0), "A": (1.75, 0.0)}
    return grid, problem, flow, openings, centres


def _planner(sr, grid, source_xy, rates, **kw):
    return FlowSTEPlanner(grid, sr, source_xy, rates, NOISE, speed=0.2, dt=1.0,
                          rng=np.random.default_rng(0), **kw)


def test_posterior_update_is_bayes(room):
    """Oracle: direct Bayes with scipy.stats.norm, looping over (source, rate): log p(j, q | y) =
    sum_i log N(y_i; q G_ij, sigma^2 + (e q G_ij)^2) + const, one censored reading contributing
    log Phi((L - q G) / s); compared after normalisation (rel. 1e-9)."""
    grid, _, flow, openings, centres = room
    sr = SourceReceptor(grid, flow.u, flow.v, K, openings)
    xy = sr.source_xy(centres)
    rates = np.array([0.5, 1.0, 2.0])
    pl = _planner(sr, grid, xy, rates, rel_error=0.1, detection_limit=0.02)
    sensors = np.array([[6.2, 1.3], [2.1, 2.8]])
    y = np.array([0.31, 0.015])  # the second is censored (below the limit 0.02)
    pl.observe(sensors, y, 10.0)
    G = sr.rows(grid.world_to_cell(sensors))
    ref = np.zeros((sr.n_sources, 3))
    for j in range(sr.n_sources):
        for r, q in enumerate(rates):
            mu = q * G[:, j]
            sd = np.sqrt(NOISE ** 2 + (0.1 * mu) ** 2)
            ref[j, r] = stats.norm.logpdf(y[0], mu[0], sd[0]) + stats.norm.logcdf(0.02, mu[1], sd[1])
    ref = np.exp(ref - ref.max())
    np.testing.assert_allclose(pl.posterior(), ref / ref.sum(), rtol=1e-9, atol=1e-300)


def test_log_likelihood_missing_and_shapes():
    """Definition: the log-likelihood sums the readings' Gaussian log-densities (scipy.stats), and
    with outliers the log of the mixture density."""
    mean = np.ones((2, 3, 4))
    ll = log_likelihood(np.array([1.0, 2.0]), mean, 1.0, 0.0)
    assert ll.shape == (3, 4)
    assert ll[0, 0] == pytest.approx(stats.norm.logpdf(1, 1, 1) + stats.norm.logpdf(2, 1, 1))
    # the outlier mixture: log((1 - e) N(y; m, s) + e u), summed (definition)
    e, u = 0.01, 0.5
    ll = log_likelihood(np.array([1.0, 9.0]), mean, 1.0, 0.0, outlier_prob=e, outlier_density=u)
    ref = sum(math.log((1 - e) * stats.norm.pdf(v, 1, 1) + e * u) for v in (1.0, 9.0))
    assert ll[0, 0] == pytest.approx(ref, rel=1e-12)


def test_mutual_information_against_analytic_values():
    """Oracle: analytic mutual information. A reading y = h + N(0, s^2) of h ~ N(0, t^2) has
    I = 0.5 log(1 + t^2 / s^2) (Gaussian channel; 1000 draws, within 0.08 nats); two equally
    likely hypotheses that the reading separates perfectly have I = log 2 (within 1e-6); equal
    predictions give I = 0 (to round-off, 1e-12)."""
    rng = np.random.default_rng(1)
    M = 1000
    t, s = 3.0, 1.0
    mu = t * rng.standard_normal((M, 1))
    I = mutual_information(mu, np.full((M, 1), s), rng.standard_normal((M, 1)))
    assert I == pytest.approx(0.5 * math.log(1 + t * t / (s * s)), abs=0.08)
    mu = np.repeat([[0.0], [100.0]], M // 2, axis=0)
    I = mutual_information(mu, np.ones((M, 1)), rng.standard_normal((M, 1)))
    assert I == pytest.approx(math.log(2), abs=1e-6)
    assert abs(mutual_information(np.zeros((M, 2)), np.ones((M, 2)), rng.standard_normal((M, 2)))) < 1e-12


def test_locates_the_inlet_from_forward_transport_readings(room):
    """Oracle: the source that made the data. Readings from a forward transport run of a release
    of 1.0 on inlet "A" (van Leer limiter, the truth's scheme, not the model's upwind), at six
    fixed sensors every 10 s up to 60 s, with N(0, 0.01^2) noise (seed 3): the most probable
    candidate among every fluid cell and both openings lies within 1 m of A's centre, and the
    "contaminated" inlet has posterior below 1e-3."""
    grid, problem, flow, openings, centres = room
    tsr = TransientSourceReceptor(grid, flow.u, flow.v, K, snapshot_dt=10.0, t_max=60.0,
                                  openings=openings)
    xy = tsr.source_xy(centres)
    rates = np.geomspace(0.05, 20, 12)
    pl = _planner(tsr, grid, xy, rates)
    sensors = np.array([[1.2, 1.8], [3.1, 0.6], [5.3, 1.1], [6.6, 3.1], [2.2, 3.4], [4.6, 0.4]])
    times = 10.0 * np.arange(1, 7)
    iu, iv = inlet_inflow(problem, {"A": 1.0})
    fwd = transport(grid, flow.u, flow.v, K, times, inflow_u=iu, inflow_v=iv, limiter="van_leer")
    cells = grid.world_to_cell(sensors)
    rng = np.random.default_rng(3)
    for k, t in enumerate(times):
        y = fwd.c[k][cells[:, 0], cells[:, 1]] + rng.normal(0, NOISE, len(cells))
        pl.observe(sensors, y, t)
    assert np.hypot(*(pl.estimate() - np.array(centres["A"]))) <= 1.0
    p = pl.source_posterior()
    assert p[tsr.cells.size + 0] < 1e-3  # "contaminated"


def test_plan_protocol_and_moves(room):
    """Protocol: plan(ctx) returns a PlanDecision within the speed, its target the estimate; the
    move chosen is one of the reachable king moves (free cells of the no-fly grid)."""
    grid, _, flow, openings, centres = room
    sr = SourceReceptor(grid, flow.u, flow.v, K, openings)
    pl = _planner(sr, grid, sr.source_xy(centres), np.geomspace(0.1, 10, 8), step=1.0)
    centre = np.array([4.25, 2.25])
    ctx = PlanContext(t=5.0, step=5, centre=centre, heading=0.0, fleet=None,
                      sensor_xy=centre[None] + np.array([[0.3, 0.0], [-0.3, 0.0]]),
                      q=np.zeros((0, 3)), y=np.zeros(0), theta_hat=np.zeros(7), estimate=None,
                      fim=np.eye(7), wind_at_agents=np.zeros((2, 2)),
                      concentration_at_agents=np.array([0.2, np.nan]))
    d = pl.plan(ctx)
    assert d.mode in ("ste", "seek")
    assert np.hypot(*d.velocity) <= 0.2 + 1e-12
    np.testing.assert_array_equal(d.target, pl.estimate())
    assert grid.is_free(pl._target)[0]


def test_bad_settings(room):
    """Bad input: ConfigErrors naming the setting."""
    grid, _, flow, openings, centres = room
    sr = SourceReceptor(grid, flow.u, flow.v, K, openings)
    with pytest.raises(ConfigError, match="ste.rates"):
        _planner(sr, grid, sr.source_xy(centres), np.array([1.0, -1.0]))
    with pytest.raises(ConfigError, match="ste.source_xy"):
        _planner(sr, grid, np.zeros((3, 2)), np.array([1.0]))
