"""The closed loop with a sensor model (``mission(sensor=...)``): readings, flags, dropouts and
censored readings in the belief and the fits (docs/sensors-and-baselines.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.estimation import Estimate, Estimator, fisher_information
from optsample.mission import Belief, FitPolicy, Sample, mission
from optsample.models import plume_model
from optsample.planning.base import Hold
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region
from optsample.world.sensors import SensorBank, SensorModel

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])
MODEL = plume_model("advection-diffusion-2d")
FIELD = ImpulsePlumeField(*TRUTH)
CTRL = FormationController(Formation.square(6.0), CommunicationGraph.ring(4), gamma=1.0, alpha=1.0,
                           k=0.5, d=0.5, v_max=2.0, omega_max=3.0)
REGION = Region.rectangle(160.0, 160.0)


class Recording:
    """A stub estimator that records what each fit was given and returns the truth (optionally
    with a ``censored_mode``, so the loop hands it censored readings and their masks)."""

    def __init__(self, censored_mode=None):
        self.calls = []
        if censored_mode is not None:
            self.censored_mode = censored_mode

    def fit(self, q, y, theta0, **kw):
        self.calls.append((np.array(q), np.array(y), dict(kw)))
        cov = np.eye(7) * 1e-6 * TRUTH ** 2
        return Estimate(theta=TRUTH.copy(), covariance=cov, covariance_residual=cov, success=True,
                        message="ok", n_iter=1, cost=1.0, method="stub", n_samples=len(y),
                        n_dropped=0, param_names=MODEL.param_names, fim=np.linalg.inv(cov))


def _run(sensor, *, estimator=None, n_steps=40, seed=5, start=(80.0, 80.0), t_start=200.0,
         noise_std=0.1, fit=None, dropouts=None, theta0=PRIOR):
    return mission(field=FIELD, model=MODEL, planner=Hold(), controller=CTRL, start=start,
                   theta0=theta0, noise_std=noise_std, Ts=1.0, n_steps=n_steps,
                   rng=np.random.default_rng(seed), estimator=estimator or Recording(),
                   fit=fit or FitPolicy(every=10), region=REGION, t_start=t_start, substeps=5,
                   sensor=sensor, dropouts=dropouts)


def test_no_sensor_is_the_gaussian_path_bit_for_bit():
    """Oracle: second computation of the old path. Without a sensor the readings are the truth at
    the logged sample points plus ``rng.normal(0, sigma)`` drawn step by step from the mission's
    generator (its only use), bit for bit, and no reading is flagged."""
    log = _run(None, n_steps=30, seed=11)
    rng = np.random.default_rng(11)
    expect = np.concatenate([FIELD.concentration(log.q[log.sample_step == k, :2], log.t[k])
                             + rng.normal(0.0, 0.1, size=4) for k in range(30)])
    np.testing.assert_array_equal(log.y, expect)
    for name in ("sensor_dropped", "sensor_censored", "sensor_saturated", "sim_outlier_injected"):
        assert getattr(log, name).shape == (log.n_samples,) and not getattr(log, name).any()


def test_log_flags_replay_the_sensor_on_the_truth():
    """Oracle: second computation. The sensor model applied directly (a fresh SensorBank, a
    generator of the same seed) to the truth at the logged sample points, step by step, gives the
    logged readings and flags exactly; one agent leaves the fleet mid-mission, so the per-agent lag
    state is checked too. Flags obey their definitions: NaN exactly where dropped, the limit where
    censored, the saturation where saturated."""
    sensor = SensorModel(noise_std=0.1, lag_tau=3.0, detection_limit=0.2, below_limit="limit",
                         saturation=1.0, outlier_rate=0.1, outlier_size=5.0, dropout_rate=0.2)
    # at (100, 80) from t = 200 s the truth is ~0.01-1: readings on both sides of both limits
    log = _run(sensor, n_steps=40, seed=3, dropouts=[(3, 215.0)], start=(100.0, 80.0))
    bank = SensorBank(sensor, 4)
    rng = np.random.default_rng(3)
    vals, flags = [], []
    for k in range(40):
        rows = log.sample_step == k
        clean = FIELD.concentration(log.q[rows, :2], log.t[k])
        r = bank.read(clean, rng, log.t[k], log.sample_agent[rows])
        vals.append(r.values)
        flags.append(np.vstack([r.dropped, r.censored, r.saturated, r.outlier]))
    np.testing.assert_array_equal(log.y, np.concatenate(vals))
    f = np.hstack(flags)
    np.testing.assert_array_equal(log.sensor_dropped, f[0])
    np.testing.assert_array_equal(log.sensor_censored, f[1])
    np.testing.assert_array_equal(log.sensor_saturated, f[2])
    np.testing.assert_array_equal(log.sim_outlier_injected, f[3])
    assert log.n_samples == 4 * 15 + 3 * 25  # agent 3 left at t = 215 s (step 15)
    np.testing.assert_array_equal(np.isnan(log.y), log.sensor_dropped)
    np.testing.assert_array_equal(log.y[log.sensor_censored], 0.2)
    np.testing.assert_array_equal(log.y[log.sensor_saturated], 1.0)
    counts = log.sensor_counts()
    assert counts["n_dropped"] > 0 and counts["n_censored"] > 0 and counts["n_outliers_injected"] > 0
    assert counts["n_saturated"] > 0


def test_dropouts_are_nan_in_the_log_and_skipped_by_the_fit():
    """Oracle: second method. With 30 % dropouts and the real estimator (warm starts only), the
    log holds NaN for the dropped readings; each fit receives exactly the kept readings so far,
    and its result equals the estimator's own handling of the full log rows (NaN included, which
    it drops with a warning) from the same warm start."""
    sensor = SensorModel(noise_std=0.1, dropout_rate=0.3)
    inner = Estimator(MODEL, noise_std=0.1, method="levenberg-marquardt")

    class Delegate(Recording):
        def fit(self, q, y, theta0, **kw):
            super().fit(q, y, theta0, **kw)
            e = inner.fit(q, y, theta0, **kw)
            self.results.append((np.array(theta0), e))
            return e

    rec = Delegate()
    rec.results = []
    log = _run(sensor, estimator=rec, n_steps=60, t_start=300.0, start=(70.0, 75.0),
               fit=FitPolicy(every=20, trust_rel_std=1e-9), theta0=TRUTH * 1.05)
    drop = log.sensor_dropped
    assert drop.mean() > 0.15 and np.isnan(log.y[drop]).all() and np.isfinite(log.y[~drop]).all()
    assert len(rec.calls) == len(log.fits) == 3
    for (q, y, _kw), (start, e), f in zip(rec.calls, rec.results, log.fits):
        upto = log.sample_step <= f.step
        np.testing.assert_array_equal(q, log.q[upto & ~drop])
        np.testing.assert_array_equal(y, log.y[upto & ~drop])
        with pytest.warns(RuntimeWarning, match="dropped"):
            again = inner.fit(log.q[upto], log.y[upto], start)
        np.testing.assert_array_equal(e.theta, again.theta)
        assert again.n_samples == e.n_samples == int((upto & ~drop).sum())


@pytest.mark.parametrize("below", ["limit", "zero"])
def test_censored_readings_as_documented(below):
    """Oracle: the documented rule (Belief.fit_data, docs/sensors-and-baselines.md). A plain
    fitter gets only the exact readings (censored ones dropped, no masks); a fitter with a
    ``censored_mode`` gets every non-dropped reading, the censored ones at the detection limit
    (whatever the sensor reports below it) with the ``censored`` mask, and never the simulator's
    outlier flag."""
    sensor = SensorModel(noise_std=0.1, detection_limit=2.0, below_limit=below, dropout_rate=0.1,
                         outlier_rate=0.05, outlier_size=3.0)
    plain, aware = Recording(), Recording(censored_mode="bound")
    # at (100, 80) from t = 300 s the truth is ~0.5-5: readings on both sides of the limit
    log = _run(sensor, estimator=plain, n_steps=40, t_start=300.0, start=(100.0, 80.0))
    log2 = _run(sensor, estimator=aware, n_steps=40, t_start=300.0, start=(100.0, 80.0))
    np.testing.assert_array_equal(log.y, log2.y)  # the estimator does not change the readings
    cen, drop = log.sensor_censored, log.sensor_dropped
    assert cen.any() and (~cen & ~drop).any() and len(plain.calls) == len(log.fits) == 4
    for (q, y, kw), (q2, y2, kw2), f in zip(plain.calls, aware.calls, log.fits):
        upto = log.sample_step <= f.step
        exact = upto & ~cen & ~drop
        assert kw == {}
        np.testing.assert_array_equal(q, log.q[exact])
        np.testing.assert_array_equal(y, log.y[exact])
        kept = upto & ~drop
        assert set(kw2) <= {"censored", "saturated"}
        np.testing.assert_array_equal(q2, log.q[kept])
        np.testing.assert_array_equal(kw2["censored"], cen[kept])
        np.testing.assert_array_equal(y2, np.where(cen[kept], 2.0, log.y[kept]))


def test_belief_fim_leaves_out_dropped_and_censored_readings():
    """Oracle: definition (6.2) over the exact readings. Belief.add with a flagged sample adds the
    Fisher information of the rows neither dropped nor censored, and a censored reading at the
    limit does not count as seeing the plume."""
    b = Belief.prior(MODEL, TRUTH, np.zeros(2), detected=False)
    q = np.array([[78.0, 80.0, 300.0], [82.0, 80.0, 300.0], [80.0, 78.0, 300.0], [80.0, 82.0, 300.0]])
    s = Sample(q=q, y=np.array([np.nan, 1.0, 9.0, 9.0]), wind=np.zeros((4, 2)),
               dropped=np.array([True, False, False, False]),
               censored=np.array([False, True, False, False]),
               saturated=np.zeros(4, dtype=bool), outlier_injected=np.array([False, False, True, False]))
    b.add(s, MODEL, 0.1, measured_wind=False, detect_level=10.0)
    np.testing.assert_allclose(b.F, fisher_information(MODEL, q[2:], TRUTH, noise_std=0.1), rtol=1e-12)
    assert not b.detected and b.n_exact == 2
    b.add(Sample(q=q, y=np.array([np.nan, 20.0, 1.0, 1.0]), wind=np.zeros((4, 2)),
                 dropped=np.array([True, False, False, False]),
                 censored=np.array([False, True, False, False])),
          MODEL, 0.1, measured_wind=False, detect_level=10.0)
    assert not b.detected  # the only reading above the level is a censored one


def test_bad_sensor_argument():
    """Oracle: specification: a sensor that is not a SensorModel is a one-line ConfigError."""
    with pytest.raises(ConfigError, match="sensor must be"):
        _run({"noise_std": 0.1}, n_steps=2)


def test_sensor_bank_lag_per_agent():
    """Oracle: the exact zero-order-hold lag (module docstring of optsample.world.sensors), per
    agent: an agent's state starts at its first input, and a step input decays by exp(-dt/tau)."""
    bank = SensorBank(SensorModel(lag_tau=2.0), 3)
    rng = np.random.default_rng(0)
    r = bank.read(np.array([1.0, 2.0]), rng, 0.0, [0, 2])
    np.testing.assert_array_equal(r.values, [1.0, 2.0])
    r = bank.read(np.array([0.0, 5.0, 0.0]), rng, 1.0)
    a = 1.0 - math.exp(-0.5)
    np.testing.assert_allclose(r.values, [1.0 - a, 5.0, 2.0 - 2.0 * a], rtol=1e-14)
    with pytest.raises(ConfigError, match="forward in time"):
        bank.read(np.zeros(3), rng, 1.0)
