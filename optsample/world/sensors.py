"""Sensor models: what a concentration sensor returns for the true concentration at its inlet.

A :class:`SensorModel` is a chain of optional stages applied in the order of :data:`STAGE_ORDER`
(lag, noise, outliers, saturation, detection limit, dropouts); :func:`sensor_from_config` builds
one from a plain mapping, :class:`SensedField` and :class:`SensorBank` carry its lag from reading
to reading. Every random draw comes from the ``rng`` passed to :meth:`SensorModel.read`, the same
number of draws per call whatever the stages' parameters. The stages are described in
docs/sensors-and-baselines.md ("Sensor models") and docs/world.md ("The sensors").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError

__all__ = ["SENSOR_KEYS", "STAGE_ORDER", "SensorModel", "SensorReading", "SensedField", "SensorBank",
           "sensor_from_config", "gaussian_sensor"]

#: The stages in the order they act on a reading.
STAGE_ORDER = ("lag", "noise", "outliers", "saturation", "detection_limit", "dropouts")

#: Keys of a sensor configuration mapping (all optional) and their defaults.
SENSOR_KEYS = {
    "noise_std": 0.0, "noise_rel": 0.0, "lag_tau": 0.0, "outlier_rate": 0.0, "outlier_size": 0.0,
    "saturation": math.inf, "detection_limit": -math.inf, "below_limit": "limit",
    "dropout_rate": 0.0,
}
_BELOW = ("limit", "zero")
_FIELDS = ("values", "censored", "saturated", "dropped", "outlier")


@dataclass(frozen=True, eq=False)
class SensorReading:
    """What the sensors returned at one sampling instant (or over a batch of readings).

    Attributes
    ----------
    values : (n,) array
        Reported readings (concentration units); NaN where ``dropped``.
    censored : (n,) bool
        Below the detection limit: ``values`` holds the limit or zero, the truth was below the limit.
    saturated : (n,) bool
        At the saturation value: the truth was at or above it.
    dropped : (n,) bool
        No reading.
    outlier : (n,) bool
        A gross error was added (known to the simulation only, for the log).
    """

    values: np.ndarray
    censored: np.ndarray
    saturated: np.ndarray
    dropped: np.ndarray
    outlier: np.ndarray

    def __post_init__(self) -> None:
        for name in _FIELDS:
            arr = np.array(getattr(self, name), dtype=float if name == "values" else bool)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def usable(self) -> np.ndarray:
        """(n,) bool: a finite reading that is neither censored nor dropped (it may be saturated
        or an outlier: the robots cannot tell an outlier)."""
        return ~(self.censored | self.dropped)


def _nonneg(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"sensor.{name} must be a number >= 0, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"sensor.{name} must be a finite number >= 0, got {value!r}")
    return v


def _rate(name: str, value) -> float:
    v = _nonneg(name, value)
    if v > 1:
        raise ConfigError(f"sensor.{name} must be a probability in [0, 1], got {value!r}")
    return v


@dataclass(frozen=True)
class SensorModel:
    """A chain of sensor stages (their order and effects: docs/sensors-and-baselines.md).

    Parameters
    ----------
    noise_std : float, >= 0, concentration units.
    noise_rel : float, >= 0, noise std per unit reading (proportional noise).
    lag_tau : float, >= 0, s; 0: no lag.
    outlier_rate : float in [0, 1]; outlier_size : float >= 0, concentration units.
    saturation : float, the largest reading (inf: none).
    detection_limit : float, the smallest reading reported as such (-inf: none).
    below_limit : {"limit", "zero"}, what a reading below the limit reports.
    dropout_rate : float in [0, 1].
    """

    noise_std: float = 0.0
    noise_rel: float = 0.0
    lag_tau: float = 0.0
    outlier_rate: float = 0.0
    outlier_size: float = 0.0
    saturation: float = math.inf
    detection_limit: float = -math.inf
    below_limit: str = "limit"
    dropout_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("noise_std", "noise_rel", "lag_tau", "outlier_size"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))
        for name in ("outlier_rate", "dropout_rate"):
            object.__setattr__(self, name, _rate(name, getattr(self, name)))
        for name in ("saturation", "detection_limit"):
            try:
                v = float(getattr(self, name))
            except (TypeError, ValueError):
                raise ConfigError(f"sensor.{name} must be a number, got {getattr(self, name)!r}") from None
            if math.isnan(v):
                raise ConfigError(f"sensor.{name} must be a number, got nan")
            object.__setattr__(self, name, v)
        if math.isinf(self.saturation) and self.saturation < 0:
            raise ConfigError("sensor.saturation must be finite or +inf, got -inf")
        if math.isinf(self.detection_limit) and self.detection_limit > 0:
            raise ConfigError("sensor.detection_limit must be finite or -inf, got inf")
        if not self.detection_limit < self.saturation:
            raise ConfigError(f"sensor.detection_limit ({self.detection_limit}) must be below "
                              f"sensor.saturation ({self.saturation})")
        if self.below_limit not in _BELOW:
            raise ConfigError(f"sensor.below_limit must be one of {list(_BELOW)}, got "
                              f"{self.below_limit!r}")
        if self.outlier_rate > 0 and self.outlier_size == 0:
            raise ConfigError("sensor.outlier_size must be > 0 when sensor.outlier_rate > 0")

    # ---------------------------------------------------------------- stages
    def lag_step(self, u: np.ndarray, state: np.ndarray | None, dt: float) -> np.ndarray:
        """One exact zero-order-hold step of the first-order lag: the sensor's output (n,) for
        the input ``u`` (n,) held over the last ``dt`` s, from the previous output ``state``
        (None: start at ``u``)."""
        u = np.asarray(u, dtype=float)
        if state is None or self.lag_tau == 0:
            return u.copy()
        a = 1.0 - math.exp(-dt / self.lag_tau)
        return state + a * (u - state)

    def read(self, clean, rng: np.random.Generator, *, dt: float = 1.0,
             state: np.ndarray | None = None) -> tuple[SensorReading, np.ndarray]:
        """The readings of ``n`` sensors for true concentrations ``clean`` at one instant.

        Parameters
        ----------
        clean : (n,) array
            True concentration at each sensor.
        rng : numpy Generator
            Four arrays of ``n`` draws are taken per call (noise, outlier, outlier sign, dropout).
        dt : float
            Time since the previous reading, s (the lag's step).
        state : (n,) array or None
            The lag's output after the previous call (the second value it returned); None at the
            first reading.

        Returns
        -------
        reading : SensorReading
        state : (n,) array
            Pass it to the next call.
        """
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        u = np.atleast_1d(np.asarray(clean, dtype=float))
        if u.ndim != 1:
            raise ConfigError(f"clean must be a 1-D array of concentrations, got shape {u.shape}")
        if state is not None:
            state = np.asarray(state, dtype=float)
            if state.shape != u.shape:
                raise ConfigError(f"state must have shape {u.shape}, got {state.shape}")
        if self.lag_tau > 0 and state is not None and not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be > 0 s, got {dt!r}")
        n = u.size
        z = rng.standard_normal(n)
        r_out = rng.random(n)
        r_sign = rng.random(n)
        r_drop = rng.random(n)
        lagged = self.lag_step(u, state, dt)
        x = lagged + (self.noise_std + self.noise_rel * np.abs(lagged)) * z
        outlier = r_out < self.outlier_rate
        x = x + np.where(outlier, np.where(r_sign < 0.5, -1.0, 1.0) * self.outlier_size, 0.0)
        saturated = x >= self.saturation
        x = np.where(saturated, self.saturation, x)
        censored = x < self.detection_limit
        if censored.any():
            x = np.where(censored, self.detection_limit if self.below_limit == "limit" else 0.0, x)
        dropped = r_drop < self.dropout_rate
        x = np.where(dropped, np.nan, x)
        keep = ~dropped
        reading = SensorReading(values=x, censored=censored & keep, saturated=saturated & keep,
                                dropped=dropped, outlier=outlier & keep)
        return reading, lagged

    def read_series(self, clean, rng: np.random.Generator, *, dt: float = 1.0) -> SensorReading:
        """Readings of one sensor over a time series ``clean`` (m,) sampled every ``dt`` s (the lag
        carried from one sample to the next). Returns a SensorReading of ``m`` readings."""
        u = np.asarray(clean, dtype=float).reshape(-1)
        parts, state = [], None
        for uk in u:
            r, state = self.read(np.array([uk]), rng, dt=dt, state=state)
            parts.append(r)
        return SensorReading(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in _FIELDS})

    @property
    def is_gaussian(self) -> bool:
        """True when the model is plain additive Gaussian noise."""
        return (self.noise_rel == 0 and self.lag_tau == 0 and self.outlier_rate == 0
                and math.isinf(self.saturation) and math.isinf(self.detection_limit)
                and self.dropout_rate == 0)

    def as_dict(self) -> dict:
        """The configuration mapping that rebuilds this model (plain values)."""
        return {k: getattr(self, k) for k in SENSOR_KEYS}


def sensor_from_config(cfg: Mapping | None, where: str = "sensor") -> SensorModel:
    """A :class:`SensorModel` from a plain mapping with keys among :data:`SENSOR_KEYS` (missing
    keys take their defaults; None gives the noiseless sensor). Raises ConfigError naming the key."""
    if cfg is None:
        return SensorModel()
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"{where} must be a mapping of sensor settings, got {type(cfg).__name__}")
    for key in cfg:
        if key not in SENSOR_KEYS:
            raise ConfigError(f"{where}.{key} is not a sensor setting; expected one of "
                              f"{sorted(SENSOR_KEYS)}")
    try:
        return SensorModel(**{k: cfg[k] for k in cfg})
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("sensor.", f"{where}.", 1)) from None


def gaussian_sensor(noise_std: float) -> SensorModel:
    """The plain sensor: additive Gaussian noise of standard deviation ``noise_std`` only."""
    return SensorModel(noise_std=noise_std)


class SensorBank:
    """One :class:`SensorModel` fitted to every agent of a fleet: the lag's state and the time of
    the last reading per agent, indexed by the agent's index in the starting fleet.

    Parameters
    ----------
    sensor : SensorModel.
    n_agents : int, the fleet's size at the start.
    """

    def __init__(self, sensor: SensorModel, n_agents: int) -> None:
        if not isinstance(sensor, SensorModel):
            raise ConfigError(f"sensor must be a SensorModel, got {type(sensor).__name__}")
        self.sensor = sensor
        self.n_agents = int(n_agents)
        self._state = np.full(self.n_agents, np.nan)  # the lag's output; NaN: no reading yet
        self._t = np.full(self.n_agents, np.nan)

    def read(self, clean, rng: np.random.Generator, t: float, agents=None) -> SensorReading:
        """The readings of the ``agents`` (n_a,) original indices (None: all) for the true
        concentrations ``clean`` (n_a,) at time ``t`` s; four arrays of ``n_a`` draws from ``rng``
        (:meth:`SensorModel.read`). An agent's first reading starts its lag at the input."""
        idx = np.arange(self.n_agents) if agents is None else np.asarray(agents, dtype=int)
        u = np.atleast_1d(np.asarray(clean, dtype=float))
        if u.shape != idx.shape:
            raise ConfigError(f"clean must have one entry per agent ({idx.size}), got shape {u.shape}")
        prev, t_prev = self._state[idx], self._t[idx]
        seen = np.isfinite(prev)
        if seen.any():
            dt = float(t) - float(np.max(t_prev[seen]))
            if not dt > 0:
                raise ConfigError(f"sensor readings must move forward in time, got t = {t} after "
                                  f"{float(np.max(t_prev[seen]))}")
            state = np.where(seen, prev, u)  # a new agent's lag starts at its input
        else:
            dt, state = 1.0, None
        reading, lagged = self.sensor.read(u, rng, dt=dt, state=state)
        self._state[idx] = lagged
        self._t[idx] = float(t)
        return reading


class SensedField:
    """A truth field seen through a sensor model: :meth:`concentration` returns what the sensors
    report (the chain of a :class:`SensorModel`, NaN for dropouts), :meth:`wind` the field's wind.

    For a loop that samples the same agents in the same order once per step: the lag's state is
    carried between calls (``dt`` from their times); every :class:`SensorReading` is kept in
    :attr:`readings`. A loop that adds its own noise should be given a negligible noise level.

    Parameters
    ----------
    field : a Field (``concentration(xy, t)``, ``wind(xy, t)``).
    sensor : SensorModel.
    rng : numpy Generator, the sensor's own draws.
    """

    def __init__(self, field, sensor: SensorModel, rng: np.random.Generator) -> None:
        if not isinstance(sensor, SensorModel):
            raise ConfigError(f"sensor must be a SensorModel, got {type(sensor).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        self.field = field
        self.sensor = sensor
        self.rng = rng
        self.readings: list[SensorReading] = []
        self.times: list[float] = []
        self._state = None

    def __getattr__(self, name):  # region, maximum, ... of the wrapped field
        if name == "field":
            raise AttributeError(name)
        return getattr(self.field, name)

    def concentration(self, xy, t) -> np.ndarray:
        clean = np.asarray(self.field.concentration(xy, t), dtype=float).reshape(-1)
        state = self._state if self._state is not None and self._state.shape == clean.shape else None
        dt = float(t) - self.times[-1] if (self.times and state is not None) else 1.0
        if state is not None and not dt > 0:
            state, dt = None, 1.0
        reading, self._state = self.sensor.read(clean, self.rng, dt=dt, state=state)
        self.readings.append(reading)
        self.times.append(float(t))
        return np.array(reading.values)

    def wind(self, xy, t) -> np.ndarray:
        return self.field.wind(xy, t)

    def flags(self) -> dict[str, np.ndarray]:
        """The recorded readings and flags stacked over the calls: each (n_calls, n_agents)."""
        return {k: np.array([getattr(r, k) for r in self.readings]) for k in _FIELDS}
