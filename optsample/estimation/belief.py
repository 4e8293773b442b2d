"""What the leader of a mission knows (Section 6.1): the samples so far, their Fisher information
(6.2) at the current estimate, the estimate itself and whether it is trusted: :class:`Sample`,
:class:`Belief`. The loop that drives them is :mod:`optsample.mission`; docs/mission.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.fisher import (
    fim_increment,
    fisher_information,
    logdet_scaled,
    noise_weights,
    parameter_scale,
)
from optsample.estimation.lag import lag_operator, lagged_fisher_information

if TYPE_CHECKING:  # pragma: no cover
    from optsample.models import PlumeModel

__all__ = ["Belief", "Sample"]


@dataclass(frozen=True, eq=False)
class Sample:
    """One step's samples: ``q`` (n_a, 3) rows ``[x, y, t]``, ``y`` (n_a,) the readings the
    sensors reported (NaN for a dropout), ``wind`` (n_a, 2) m/s measured at the sensors.

    With a sensor model, its flags (n_a,) bool each (None: nothing flagged): ``dropped``,
    ``censored``, ``saturated``, and ``outlier_injected`` (the simulator's truth, for the log
    only); ``agent`` (n_a,) int, each row's index in the starting fleet."""

    q: np.ndarray
    y: np.ndarray
    wind: np.ndarray
    dropped: np.ndarray | None = None
    censored: np.ndarray | None = None
    saturated: np.ndarray | None = None
    outlier_injected: np.ndarray | None = None
    agent: np.ndarray | None = None


@dataclass
class Belief:
    """What the leader knows, updated in place by the loop: the samples so far ``q`` (N, 3) and
    ``y`` (N,), the estimate ``theta_hat`` (p,) (the a-priori value until a fit is accepted), the
    latest accepted ``estimate``, ``trusted``, the FIM ``F`` (p, p) (6.2) of the samples at
    ``theta_hat``, the parameter ``scale`` (p,), the model's ``wind`` (2,) m/s, and the fit
    schedule's state (``detected``, ``n_untrusted_fits``).

    With a sensor model: ``y`` NaN for a dropout, the masks ``dropped``, ``censored``,
    ``saturated`` (N,) and the sensor's ``detection_limit`` (-inf: none). With the lag modelled
    (``lag_tau`` > 0): ``agent`` (N,) each row's agent, ``F = (L J)^T W (L J)`` over the exact
    rows. ``q``, ``y`` and the masks are read-only views (docs/mission.md)."""

    theta_hat: np.ndarray
    theta_prior: np.ndarray
    scale: np.ndarray
    F: np.ndarray
    wind: np.ndarray
    q: np.ndarray
    y: np.ndarray
    estimate: Any = None
    trusted: bool = False
    detected: bool = False
    n_untrusted_fits: int = 0
    dropped: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    censored: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    detection_limit: float = -math.inf
    lag_tau: float = 0.0
    agent: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    _bufs: Any = field(default=None, repr=False)
    _sqrt_w: Any = field(default=None, repr=False)

    @classmethod
    def prior(cls, model: PlumeModel, theta0: np.ndarray, wind: np.ndarray, detected: bool) -> Belief:
        """No samples yet, the a-priori ``theta0`` (p,) as the estimate, the model's ``wind`` (2,)."""
        p = model.n_params
        return cls(theta_hat=theta0.copy(), theta_prior=theta0.copy(),
                   scale=np.asarray(parameter_scale(model, theta0), dtype=float),
                   F=np.zeros((p, p)), wind=np.asarray(wind, dtype=float).copy(),
                   q=np.zeros((0, 3)), y=np.zeros(0), detected=detected)

    def _append(self, sample: Sample, plain: bool) -> None:
        """The step's rows written after the first N of the buffers (grown by doubling), and the
        views ``q``, ``y``, ``dropped``, ``censored``, ``saturated`` moved on."""
        q, y = sample.q, sample.y
        n, m = len(self.y), len(y)
        old = (self.q, self.y, self.dropped, self.censored, self.saturated)
        if self._bufs is None or n + m > len(self._bufs[1]):
            cap = max(64, 2 * (n + m))
            bufs = (np.empty((cap, q.shape[1])), np.empty(cap), np.zeros(cap, dtype=bool),
                    np.zeros(cap, dtype=bool), np.zeros(cap, dtype=bool))
            for buf, arr in zip(bufs, old):
                buf[:n] = arr
            self._bufs = bufs
        bufs = self._bufs
        bufs[0][n:n + m] = q
        bufs[1][n:n + m] = y
        if not plain:  # the flag buffers start all False (np.zeros, grown by copying)
            for buf, flag in zip(bufs[2:], (sample.dropped, sample.censored, sample.saturated)):
                buf[n:n + m] = False if flag is None else np.asarray(flag, dtype=bool)
        views = tuple(b[:n + m] for b in bufs)
        for v in views:
            v.flags.writeable = False
        self.q, self.y, self.dropped, self.censored, self.saturated = views

    def add(self, sample: Sample, model: PlumeModel, noise_std: float, *, measured_wind: bool,
            detect_level: float) -> None:
        """Append a step's samples, take the measured wind (mean over the agents) when asked, add
        the information of the exact readings (neither dropped nor censored) to ``F`` and note
        whether the plume has been seen (an exact reading above ``detect_level``)."""
        n = len(sample.y)
        plain = sample.dropped is None and sample.censored is None and sample.saturated is None
        self._append(sample, plain)
        # no sensor model: every reading is exact; else this step's rows (the last n) that are
        exact = slice(None) if plain else ~(self.dropped[-n:] | self.censored[-n:])
        q_info, y_exact = sample.q[exact], sample.y[exact]
        if measured_wind:
            self.wind = sample.wind.mean(axis=0)
        if self.lag_tau > 0:  # the lagged readings' information, re-built over the sequence
            if sample.agent is None:
                raise ConfigError("a lag-aware belief needs each sample's agent (a sensor model's "
                                  "samples, take_sample with sensors)")
            self.agent = np.concatenate([self.agent, np.asarray(sample.agent, dtype=int)])
            self.F = self._lagged_fim(model, noise_std)
        else:
            m = len(q_info)
            if self._sqrt_w is None or self._sqrt_w[0] != (noise_std, m):
                self._sqrt_w = ((noise_std, m), np.sqrt(noise_weights(noise_std, m)))
            # fisher_information's numbers without its per-call checks (docs/performance.md)
            F = fim_increment(model, q_info, self.theta_hat, self._sqrt_w[1], self.wind) if m else None
            self.F = self.F + (F if F is not None else fisher_information(
                model, q_info, self.theta_hat, noise_std=noise_std, wind=self.wind))
        self.detected = self.detected or bool((y_exact > detect_level).any())

    def lag(self):
        """The lag operator of the rows so far (:func:`optsample.estimation.lag.lag_operator`),
        None when the lag is not modelled."""
        if not self.lag_tau > 0:
            return None
        return lag_operator(self.agent, self.q[:, -1], self.lag_tau)

    def _lagged_fim(self, model: PlumeModel, noise_std: float) -> np.ndarray:
        exact = self.exact
        if not exact.any():
            return np.zeros((model.n_params, model.n_params))
        return lagged_fisher_information(model, self.q, self.theta_hat, self.lag(), exact,
                                         noise_std=noise_std, wind=self.wind)

    @property
    def exact(self) -> np.ndarray:
        """(N,) bool: readings that are neither dropped nor censored."""
        return ~(self.dropped | self.censored)

    @property
    def n_exact(self) -> int:
        """Readings that are neither dropped nor censored."""
        return int(len(self.y) - np.count_nonzero(self.dropped | self.censored))

    def exact_data(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, y)`` of the exact readings (all of them without a sensor model's flags)."""
        if not (self.dropped.any() or self.censored.any()):
            return self.q, self.y
        keep = self.exact
        return self.q[keep], self.y[keep]

    def fit_data(self, fitter: Any) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(q, y, kwargs)`` for ``fitter.fit(q, y, theta0, **kwargs)``, dropouts skipped.

        A fitter with a ``censored_mode`` gets the censored readings at the detection limit and
        the ``censored`` / ``saturated`` masks; any other the exact readings only. With the lag
        modelled: every row, with ``lag`` in the kwargs, NaN where a row has no residual."""
        lag = self.lag_tau > 0
        if not lag and not (self.dropped.any() or self.censored.any() or self.saturated.any()):
            return self.q, self.y, {}
        kw = {"lag": self.lag()} if lag else {}
        if not hasattr(fitter, "censored_mode"):
            if lag:
                return self.q, np.where(self.exact, self.y, np.nan), kw
            q, y = self.exact_data()
            return q, y, kw
        keep = np.ones(len(self.y), dtype=bool) if lag else ~self.dropped
        cen, sat = self.censored[keep], self.saturated[keep]
        y = np.where(cen, self.detection_limit, self.y[keep])
        if cen.any():
            kw["censored"] = cen
        if sat.any():
            kw["saturated"] = sat
        return self.q[keep], y, kw

    def accept(self, estimate, model: PlumeModel, noise_std: float) -> None:
        """The fit's estimate replaces ``theta_hat``; the FIM of every exact sample is re-evaluated
        at it."""
        self.estimate = estimate
        self.theta_hat = np.asarray(estimate.theta, dtype=float).copy()
        self.scale = np.asarray(parameter_scale(model, self.theta_hat), dtype=float)
        if self.lag_tau > 0:
            self.F = self._lagged_fim(model, noise_std)
            return
        self.F = fisher_information(model, self.exact_data()[0], self.theta_hat,
                                    noise_std=noise_std, wind=self.wind)

    def logdet(self) -> float:
        """log det of the scaled FIM (-inf if singular): ``logdet_spd(scale_fim(F, scale))``."""
        return logdet_scaled(self.F, self.scale)
