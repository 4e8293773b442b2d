"""Sensor models (optsample.world.sensors) against their definitions on constructed signals."""

import math

import numpy as np
import pytest
from scipy import stats

from optsample.errors import ConfigError
from optsample.world.sensors import SensedField, SensorModel, sensor_from_config

N = 20000


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_lag_step_response_is_exact_first_order():
    """Oracle: the exact discrete response of tau y' = u - y to a unit step held between samples,
    y_k = 1 - exp(-k dt / tau), from y_0 = 0 (closed form of the ZOH discretisation)."""
    tau, dt = 3.0, 0.5
    s = SensorModel(lag_tau=tau)
    u = np.r_[0.0, np.ones(40)]
    r = s.read_series(u, _rng(), dt=dt)
    k = np.arange(41)
    np.testing.assert_allclose(r.values, 1.0 - np.exp(-k * dt / tau), rtol=0, atol=1e-14)


def test_lag_zero_tau_passes_through():
    """Property: tau = 0 is no lag; without noise the reading is the input itself."""
    u = np.sin(np.linspace(0, 6, 30))
    r = SensorModel().read_series(u, _rng())
    np.testing.assert_array_equal(r.values, u)


def test_noise_moments():
    """Oracle: N(0, s^2) noise; the sample mean within 5 standard errors of 0 and the sample std
    within 5 standard errors (s / sqrt(2N)) of s, seed 0, N = 20000."""
    s = 2.5
    r, _ = SensorModel(noise_std=s).read(np.zeros(N), _rng())
    e = r.values
    assert abs(e.mean()) < 5 * s / math.sqrt(N)
    assert abs(e.std(ddof=1) - s) < 5 * s / math.sqrt(2 * N)


def test_relative_noise_scales_with_reading():
    """Property: the noise std is noise_rel * |x| for noise_std = 0 (checked at two levels)."""
    m = SensorModel(noise_rel=0.1)
    for level in (10.0, 100.0):
        r, _ = m.read(np.full(N, level), _rng())
        assert abs(r.values.std(ddof=1) / (0.1 * level) - 1) < 5 / math.sqrt(2 * N)


@pytest.mark.parametrize("below, reported", [("limit", 2.0), ("zero", 0.0)])
def test_detection_limit(below, reported):
    """Definition: readings below the limit report the limit (or 0) and are flagged censored; the
    others are unchanged (noiseless constructed ramp)."""
    u = np.linspace(0.0, 4.0, 41)
    r, _ = SensorModel(detection_limit=2.0, below_limit=below).read(u, _rng())
    low = u < 2.0
    np.testing.assert_array_equal(r.censored, low)
    np.testing.assert_array_equal(r.values[low], reported)
    np.testing.assert_array_equal(r.values[~low], u[~low])


def test_saturation():
    """Definition: readings at or above the saturation report it and are flagged."""
    u = np.linspace(0.0, 10.0, 11)
    r, _ = SensorModel(saturation=6.0).read(u, _rng())
    np.testing.assert_array_equal(r.saturated, u >= 6.0)
    np.testing.assert_array_equal(r.values, np.minimum(u, 6.0))


def _binom_bounds(n, p, alpha=1e-6):
    return stats.binom.ppf(alpha / 2, n, p), stats.binom.ppf(1 - alpha / 2, n, p)


def test_dropout_rate_and_values():
    """Oracle: the number of dropouts among N = 20000 readings (seed 0) lies within the two-sided
    1e-6 binomial(N, 0.05) quantiles; dropped readings are NaN, the others untouched."""
    u = np.full(N, 3.0)
    r, _ = SensorModel(dropout_rate=0.05).read(u, _rng())
    lo, hi = _binom_bounds(N, 0.05)
    assert lo <= r.dropped.sum() <= hi
    assert np.isnan(r.values[r.dropped]).all()
    np.testing.assert_array_equal(r.values[~r.dropped], 3.0)
    # a 7 % rate would lie outside those bounds: the test can tell the rates apart
    assert stats.binom.ppf(1e-6, N, 0.07) > hi


def test_outlier_rate_and_size():
    """Oracle: binomial(N, 0.01) 1e-6 quantiles for the count (seed 0); each outlier moved by
    exactly +-size, the signs binomial(k, 1/2) within the same quantiles."""
    u = np.full(N, 5.0)
    r, _ = SensorModel(outlier_rate=0.01, outlier_size=40.0).read(u, _rng())
    k = int(r.outlier.sum())
    lo, hi = _binom_bounds(N, 0.01)
    assert lo <= k <= hi
    d = r.values - 5.0
    np.testing.assert_array_equal(np.abs(d[r.outlier]), 40.0)
    np.testing.assert_array_equal(d[~r.outlier], 0.0)
    lo, hi = _binom_bounds(k, 0.5)
    assert lo <= (d[r.outlier] > 0).sum() <= hi


def test_same_draws_whatever_the_rates():
    """Property: the rng is consumed identically by models that differ in a rate, so the noise of
    the non-outlier readings is the same."""
    u = np.zeros(100)
    a, _ = SensorModel(noise_std=1.0).read(u, _rng(3))
    b, _ = SensorModel(noise_std=1.0, outlier_rate=0.2, outlier_size=9.0).read(u, _rng(3))
    np.testing.assert_array_equal(a.values[~b.outlier], b.values[~b.outlier])


def test_chain_order_flags():
    """Definition of the order: an outlier that pushes a reading over the saturation is reported
    saturated; a dropped reading carries no other flag."""
    m = SensorModel(outlier_rate=1.0, outlier_size=100.0, saturation=50.0)
    r, _ = m.read(np.full(200, 10.0), _rng())
    up = r.values > 0
    assert r.saturated[up].all() and (r.values[up] == 50.0).all()
    m = SensorModel(dropout_rate=1.0, detection_limit=1.0)
    r, _ = m.read(np.zeros(5), _rng())
    assert r.dropped.all() and not r.censored.any()


def test_from_config_and_errors():
    """Config: a plain mapping builds the model; bad values give a ConfigError naming the key."""
    m = sensor_from_config({"noise_std": 1, "detection_limit": 2.0, "lag_tau": 3.0,
                            "outlier_rate": 0.01, "outlier_size": 50, "dropout_rate": 0.05})
    assert m.lag_tau == 3.0 and not m.is_gaussian
    assert sensor_from_config({"noise_std": 1.0}).is_gaussian
    assert sensor_from_config(m.as_dict()) == m
    with pytest.raises(ConfigError, match="sensor.dropout_rate"):
        sensor_from_config({"dropout_rate": 1.5})
    with pytest.raises(ConfigError, match="room.sensor.noise_sd is not"):
        sensor_from_config({"noise_sd": 1.0}, where="room.sensor")
    with pytest.raises(ConfigError, match="below_limit"):
        sensor_from_config({"below_limit": "nan"})
    with pytest.raises(ConfigError, match="outlier_size"):
        sensor_from_config({"outlier_rate": 0.1})
    with pytest.raises(ConfigError, match="detection_limit"):
        sensor_from_config({"detection_limit": 5.0, "saturation": 4.0})


class _Step:
    """A constructed field: 0 before t = 10 s, 1 after, everywhere; wind (1, 0)."""

    def concentration(self, xy, t):
        return np.full(len(np.atleast_2d(xy)), 1.0 if t >= 10 else 0.0)

    def wind(self, xy, t):
        return np.tile([1.0, 0.0], (len(np.atleast_2d(xy)), 1))


def test_sensed_field_carries_the_lag_between_calls():
    """Oracle: the exact ZOH step response 1 - exp(-(t - 10) / tau) at two agents sampled every
    2 s, the lag carried across concentration() calls; flags recorded per call."""
    f = SensedField(_Step(), SensorModel(lag_tau=4.0), _rng())
    ts = np.arange(0.0, 30.0, 2.0)
    out = np.array([f.concentration(np.zeros((2, 2)), t) for t in ts])
    # the input read at a sample is held over the interval before it (module docstring): the
    # 10 s sample has seen 1 for 2 s
    ref = np.where(ts >= 10, 1 - np.exp(-(ts - 8) / 4.0), 0.0)
    np.testing.assert_allclose(out[:, 0], ref, atol=1e-14)
    np.testing.assert_array_equal(out[:, 0], out[:, 1])
    assert f.flags()["values"].shape == (len(ts), 2)
    np.testing.assert_array_equal(f.wind(np.zeros((1, 2)), 0.0), [[1.0, 0.0]])
