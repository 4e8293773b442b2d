"""The ``sensor`` section and ``fit.loss`` keys of the Problem 1 and 2 schemas
(optsample.experiments.sensing), and a closed-loop Problem 1 mission with the realistic sensor."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.experiments import problem1, sensing
from optsample.study import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
P1 = str(STUDIES / "problem1_table72.yaml")
P2 = str(STUDIES / "problem2_room1.yaml")


@pytest.mark.parametrize("study", [P1, P2])
@pytest.mark.parametrize("overrides, match", [
    (["sensor.preset=realistc"], r"^sensor.preset must be 'gaussian' or 'realistic', got "
                                 r"'realistc'; did you mean 'realistic'\?$"),
    (["sensor.dropout_rate=1.5"], r"^sensor.dropout_rate must be >= 0 and <= 1, got 1.5$"),
    (["sensor.lag_tau=-2"], r"^sensor.lag_tau must be >= 0 s, got -2"),
    (["sensor.below_limit=half"], r"^sensor.below_limit must be 'limit' or 'zero', got 'half'$"),
    (["sensor.detection_limit=5", "sensor.saturation=1"],
     r"^sensor.detection_limit \(5.0\) must be below sensor.saturation \(1.0\)$"),
    (["sensor.outlier_rate=0.1"], r"^sensor.outlier_size must be > 0 when sensor.outlier_rate > 0$"),
    (["sensor.lagtau=2"], r"sensor.lagtau.*lag_tau"),
    (["fit.loss=arctan"], r"^fit.loss must be one of 'linear', 'huber', 'soft_l1', 'cauchy', got "
                          r"'arctan'$"),
    (["fit.loss_scale=0"], r"^fit.loss_scale must be > 0, got 0"),
    (["fit.censored=keep"], r"^fit.censored must be 'drop' or 'bound', got 'keep'$"),
    (["fit.loss=huber", "fit.method=ipopt"], r"^fit.method 'ipopt' has no robust loss .*; expected "
                                             r"'gauss-newton' or 'levenberg-marquardt'$"),
])
def test_bad_sensor_and_loss_values(study, overrides, match):
    """Oracle: specification: one line of ConfigError naming the field, the value and what was
    expected, in both problems' schemas."""
    with pytest.raises(ConfigError, match=match) as info:
        load_study(study, overrides)
    assert "\n" not in str(info.value)


def test_presets_resolve_as_documented():
    """Oracle: the documented presets. The default section is today's Gaussian sensor (None: the
    mission's plain path); an override equal to it changes nothing; Problem 1's realistic preset
    is the one of sensing.realistic_problem1 at measurement.noise_std (a 5-std limit reported as
    zero, a 2 s lag, 1 % outliers of 50 stds, 5 % dropouts); overrides replace single keys."""
    cfg = load_study(P1).config
    assert sensing.sensor_settings(cfg, sensing.realistic_problem1) is None
    cfg = load_study(P1, ["sensor.noise_std=0.1"]).config
    assert sensing.sensor_settings(cfg, sensing.realistic_problem1) is None
    cfg = load_study(P1, ["sensor.noise_std=0.2"]).config
    assert sensing.sensor_model(cfg, sensing.realistic_problem1).noise_std == 0.2
    cfg = load_study(P1, ["sensor.preset=realistic", "measurement.noise_std=0.2",
                          "sensor.lag_tau=0"]).config
    m = sensing.sensor_model(cfg, sensing.realistic_problem1)
    assert (m.noise_std, m.detection_limit, m.below_limit, m.lag_tau, m.outlier_rate,
            m.outlier_size, m.dropout_rate, m.saturation) == (0.2, 1.0, "zero", 0.0, 0.01, 10.0,
                                                              0.05, math.inf)
    from optsample.experiments.baselines import realistic_sensor
    cfg = load_study(P2, ["sensor.preset=realistic"]).config
    assert sensing.sensor_settings(cfg, realistic_sensor) == realistic_sensor(0.01)


def test_estimator_follows_the_loss():
    """Oracle: specification (sensing.estimator_for): the plain Estimator for the linear loss and
    the Gaussian sensor; otherwise the robust estimator with fit.loss, fit.loss_scale and
    fit.censored."""
    from optsample.estimation import Estimator
    from optsample.estimation.robust import RobustEstimator

    b = problem1.build(load_study(P1).config, "static")
    assert type(b["estimator"]) is Estimator and b["sensor"] is None
    cfg = load_study(P1, ["sensor.preset=realistic", "fit.loss=cauchy", "fit.loss_scale=2.385",
                          "fit.censored=drop"]).config
    e = problem1.build(cfg, "static")["estimator"]
    assert isinstance(e, RobustEstimator)
    assert (e.loss, e.f_scale, e.censored_mode) == ("cauchy", 2.385, "drop")
    cfg = load_study(P1, ["sensor.preset=realistic"]).config
    e = problem1.build(cfg, "static")["estimator"]
    assert (e.loss, e.censored_mode) == ("linear", "bound")  # plain loss, same censoring


def test_closed_loop_with_the_realistic_sensor_uses_the_robust_fit():
    """Oracle: specification. A short Problem 1 mission near the plume with the realistic sensor
    and the Huber loss completes; its readings were dropped, censored and (simulator's flag)
    corrupted as the sensor says, and its accepted fits are the robust estimator's."""
    cfg = load_study(P1, ["sensor.preset=realistic", "fit.loss=huber", "fit.loss_scale=1.345",
                          "mission.steps=80", "mission.t_start=300", "starts=[[72, 72]]",
                          "fit.global_start.enabled=false", "fit.trust.rule=relative-std",
                          "plume.prior.x0=76", "plume.prior.y0=76", "plume.prior.t0=20"]).config
    rec = problem1.run_one({"cfg": cfg, "strategy": "greedy", "start": [72.0, 72.0], "seed": 0,
                            "keep_log": True})
    log = rec["log"]
    assert rec["fit_loss"] == "huber"
    counts = rec["sensor_counts"]
    assert counts["n_readings"] == 320 and counts["n_dropped"] > 0 and counts["n_censored"] > 0
    assert np.isnan(log.y[log.sensor_dropped]).all()
    assert any(f.accepted for f in log.fits)
    assert log.final_estimate.method == "irls-gauss-newton/huber"
