"""The ``sensor`` section and the robust-fit keys of the Problem 1 and Problem 2 schemas.

``sensor.preset`` is ``gaussian`` (default: the plain Gaussian path, ``mission(sensor=None)``) or
``realistic`` (:func:`realistic_problem1`; Problem 2 uses
:func:`optsample.experiments.common.realistic_sensor`); each setting of
:data:`optsample.world.sensors.SENSOR_KEYS` may be overridden. ``fit.loss``, ``fit.loss_scale``,
``fit.censored`` choose the estimator (:func:`estimator_for`), ``fit.sensor_lag`` whether it models
the lag (:func:`model_lag`). See ``docs/experiments.md``, "The sensor section", and
docs/sensors-and-baselines.md.
"""

from __future__ import annotations

import math

from optsample.config import Field
from optsample.errors import ConfigError

__all__ = ["PRESETS", "SENSOR_LAG", "sensor_schema", "fit_loss_fields", "sensor_lag_field",
           "model_lag", "realistic_problem1", "sensor_settings",
           "sensor_model", "estimator_for", "check_sensor"]

PRESETS = ("gaussian", "realistic")


def realistic_problem1(noise_std: float) -> dict:
    """A realistic sensor for Problem 1's plume at the study's ``noise_std``: detection limit 5
    noise stds (reported as zero), lag 2 s, 1 % outliers of 50 stds, 5 % dropouts, no saturation;
    each number argued from the problem in ``docs/experiments.md``, "The sensor section"."""
    s = float(noise_std)
    return {"noise_std": s, "detection_limit": 5.0 * s, "below_limit": "zero", "lag_tau": 2.0,
            "outlier_rate": 0.01, "outlier_size": 50.0 * s, "dropout_rate": 0.05}


def _opt(doc: str, **kw) -> Field:
    return Field(None, type=kw.pop("type", float), nullable=True, doc=doc, **kw)


def sensor_schema(realistic_doc: str) -> dict:
    """The ``sensor`` section: ``preset`` and one nullable override per sensor setting."""
    return {
        "preset": Field("gaussian", choices=PRESETS,
                        doc="gaussian: today's noise at measurement.noise_std (the thesis's); "
                            + realistic_doc),
        "noise_std": _opt("noise std of the sensor; null: measurement.noise_std", gt=0.0),
        "noise_rel": _opt("noise std per unit reading (proportional noise); null: the preset's",
                          ge=0.0),
        "lag_tau": _opt("first-order lag time constant, s (0: none); null: the preset's", ge=0.0,
                        unit="s"),
        "outlier_rate": _opt("share of readings with a gross error; null: the preset's", ge=0.0,
                             le=1.0),
        "outlier_size": _opt("size of a gross error, concentration units; null: the preset's",
                             ge=0.0),
        "saturation": _opt("largest reading; null: the preset's (none)", gt=0.0),
        "detection_limit": _opt("smallest reading reported as such; null: the preset's",
                                ge=0.0),
        "below_limit": _opt("what a reading below the limit reports; null: the preset's",
                            type=str, choices=("limit", "zero")),
        "dropout_rate": _opt("share of missing readings; null: the preset's", ge=0.0, le=1.0),
    }


def fit_loss_fields() -> dict:
    """``fit.loss``, ``fit.loss_scale`` and ``fit.censored``."""
    from optsample.estimation.robust import CENSORED_MODES, LOSSES

    return {
        "loss": Field("linear", choices=LOSSES,
                      doc="the fit's loss, as scipy.optimize.least_squares names them (linear: "
                          "the thesis's least squares (6.1))"),
        "loss_scale": Field(1.0, gt=0.0,
                            doc="the robust loss's soft threshold, in noise stds (f_scale)"),
        "censored": Field("bound", choices=CENSORED_MODES,
                          doc="readings below the detection limit: bound = one-sided residuals "
                              "(C <= limit), drop = left out"),
    }


#: What the fit does with the sensor's lag (``fit.sensor_lag``).
SENSOR_LAG = ("model", "ignore")


def sensor_lag_field() -> dict:
    """``fit.sensor_lag``: model the sensor's lag in the fit (its data sheet's time constant,
    :mod:`optsample.estimation.lag`) or ignore it. No effect without a lag."""
    return {"sensor_lag": Field("model", choices=SENSOR_LAG,
                                doc="the sensor's lag (sensor.lag_tau): model = the fit predicts the "
                                    "lagged reading along each agent's samples and the FIM is the "
                                    "lagged readings'; ignore = fitted as if there were none")}


def model_lag(cfg: dict, sensor) -> bool:
    """True when the study's fit models its sensor's lag: ``fit.sensor_lag: model`` and a
    sensor with ``lag_tau`` > 0 (``mission(model_lag=...)``)."""
    return sensor is not None and sensor.lag_tau > 0 and cfg["fit"]["sensor_lag"] == "model"


def sensor_settings(cfg: dict, realistic) -> dict | None:
    """The sensor settings of a resolved study (a mapping for
    :func:`~optsample.world.sensors.sensor_from_config`), or None for the plain Gaussian noise at
    ``measurement.noise_std`` (the preset ``gaussian`` with no override, or overrides that change
    nothing). ``realistic(noise_std)`` gives the problem's realistic preset."""
    sec = cfg["sensor"]
    noise = float(cfg["measurement"]["noise_std"])
    base = {"noise_std": noise} if sec["preset"] == "gaussian" else dict(realistic(noise))
    for key, value in sec.items():
        if key != "preset" and value is not None:
            base[key] = value
    plain = {"noise_std": noise}
    defaults = {"noise_rel": 0.0, "lag_tau": 0.0, "outlier_rate": 0.0, "outlier_size": 0.0,
                "saturation": math.inf, "detection_limit": -math.inf, "below_limit": "limit",
                "dropout_rate": 0.0}
    if all(base.get(k, defaults.get(k)) == v for k, v in {**defaults, **plain}.items()):
        return None
    return base


def sensor_model(cfg: dict, realistic):
    """The :class:`~optsample.world.sensors.SensorModel` of a resolved study, or None (see
    :func:`sensor_settings`). Bad combinations (a limit above the saturation, an outlier rate
    without a size) are ConfigErrors naming the ``sensor.`` key."""
    from optsample.world.sensors import sensor_from_config

    settings = sensor_settings(cfg, realistic)
    return None if settings is None else sensor_from_config(settings, where="sensor")


def estimator_for(model, cfg: dict, *, wind, noise_std: float, sensor, **options):
    """The fit of a study: the plain :class:`~optsample.estimation.Estimator` for the linear
    loss and the plain Gaussian sensor, else a
    :class:`~optsample.estimation.robust.RobustEstimator` with ``fit.loss``, ``fit.loss_scale``
    (noise stds) and ``fit.censored`` (so a plain and a robust fit of the same readings differ
    only in the loss). ``options``: the Estimator's (``method``, ``max_iter``)."""
    from optsample.estimation import Estimator
    from optsample.estimation.robust import RobustEstimator

    f = cfg["fit"]
    if f["loss"] == "linear" and sensor is None:
        return Estimator(model, wind=wind, noise_std=noise_std, **options)
    if "max_iter" in options:  # the plain fit's iterations: those of each weighted problem
        options["inner_max_iter"] = options.pop("max_iter")
    return RobustEstimator(model, wind=wind, noise_std=noise_std, loss=f["loss"],
                           f_scale=float(f["loss_scale"]), censored_mode=f["censored"], **options)


def check_sensor(realistic):
    """A cross-field check for a schema's CHECKS: the sensor builds (its own rules, e.g. a
    detection limit below the saturation), errors naming the ``sensor.`` key; a robust loss or a
    sensor model needs a solver of the reweighted fit (not ``fit.method: ipopt``)."""
    def _check_sensor(cfg: dict) -> None:
        sensor = sensor_model(cfg, realistic)
        f = cfg["fit"]
        if f.get("method") == "ipopt" and (f["loss"] != "linear" or sensor is not None):
            raise ConfigError(f"fit.method 'ipopt' has no robust loss or censored readings "
                              f"(fit.loss {f['loss']!r}, sensor.preset {cfg['sensor']['preset']!r}); "
                              f"expected 'gauss-newton' or 'levenberg-marquardt'")

    return _check_sensor
