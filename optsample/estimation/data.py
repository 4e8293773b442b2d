"""The data of a fit, validated once: :class:`FitData` (samples, noise, masks, the lag), shared by
the plain (:mod:`~optsample.estimation.nls`) and the robust (:mod:`~optsample.estimation.robust`)
estimators, with the rules both apply to it: box bounds and the latest admissible release time.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from optsample.checks import integer
from optsample.errors import ConfigError, DataError
from optsample.estimation.fisher import noise_weights

__all__ = ["FitData", "check_settings", "fit_data", "fit_start", "parse_bounds", "t0_upper_bound"]


def t0_upper_bound(q: np.ndarray, y: np.ndarray, noise_std, *, threshold: float = 5.0,
                   margin: float = 1e-3) -> float:
    """Latest admissible release time: just before the first sample that sees the plume.

    A sample "sees the plume" when ``y > threshold * noise_std`` (5 sigma: a false alarm has
    probability 3e-7 per sample); nothing is measured before the release: ``t0 <= t_seen - margin``.

    Parameters
    ----------
    q : (n, q_dim) array, last column the time (s)
    y : (n,) array
    noise_std : float or (n,) array
    threshold : float
        In units of ``noise_std``.
    margin : float
        Seconds kept between the bound and the first detection.

    Returns
    -------
    float
        ``inf`` when no sample sees the plume.
    """
    sig = np.broadcast_to(np.asarray(noise_std, dtype=float), np.shape(y))
    seen = y > threshold * sig
    if not np.any(seen):
        return math.inf
    return float(np.min(q[seen, -1]) - margin)


def parse_bounds(model, bounds) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)``, each (p,), from ``None``, a ``(lower, upper)`` pair of (p,) arrays or a
    dict ``{name: (low, high)}`` (parameter units; ``-inf`` / ``inf`` where none is given)."""
    p = model.n_params
    lo = np.full(p, -np.inf)
    hi = np.full(p, np.inf)
    if bounds is None:
        return lo, hi
    if isinstance(bounds, Mapping):
        for key, val in bounds.items():
            if key not in model.param_names:
                raise ConfigError(f"bounds has unknown parameter {key!r}; expected names "
                                  f"{list(model.param_names)}")
            try:
                a, b = (float(v) for v in val)
            except (TypeError, ValueError):
                raise ConfigError(f"bounds[{key!r}] must be a (low, high) pair, got {val!r}") from None
            i = model.param_names.index(key)
            lo[i], hi[i] = a, b
    else:
        try:
            a, b = bounds
        except (TypeError, ValueError):
            raise ConfigError("bounds must be a (lower, upper) pair of (p,) arrays or a dict "
                              "{name: (low, high)}") from None
        lo = np.broadcast_to(np.asarray(a, dtype=float), (p,)).copy()
        hi = np.broadcast_to(np.asarray(b, dtype=float), (p,)).copy()
    bad = ~(lo < hi) | np.isnan(lo) | np.isnan(hi)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ConfigError(f"bounds for {model.param_names[i]} must satisfy low < high, got "
                          f"({lo[i]}, {hi[i]})")
    return lo, hi


@dataclass(frozen=True, eq=False)
class FitData:
    """A fit's samples after validation: the ``n`` rows with a residual, out of the ``N`` given.

    Attributes
    ----------
    q : (n, q_dim) sample points ``[x, y, t]`` (m, m, s), eq. (3.10).
    y : (n,) readings (a censored one holds the detection limit).
    sigma : (n,) noise std of each residual (a weight ``w`` divides it by ``sqrt(w)``; ``inf``
        leaves the sample out of the cost).
    censored, saturated : (n,) bool, readings below a detection limit / at a saturation.
    keep : (N,) bool, the given rows that are in ``q``.
    n_dropped : int, rows dropped for a NaN or inf in ``y`` or ``q``.
    q_all : (N, q_dim) every given row (a lag-aware fit needs the whole sequence).
    lag : LagOperator over the N rows, or None.
    """

    q: np.ndarray
    y: np.ndarray
    sigma: np.ndarray
    censored: np.ndarray
    saturated: np.ndarray
    keep: np.ndarray
    n_dropped: int
    q_all: np.ndarray
    lag: object | None = None

    @property
    def n(self) -> int:
        return int(self.y.size)

    @property
    def sw(self) -> np.ndarray:
        """``1 / sigma`` (n,): the residuals' multipliers."""
        return 1.0 / self.sigma

    def weighted(self, w: np.ndarray) -> FitData:
        """The same data with each residual's square multiplied by ``w`` (n,) >= 0 (an
        iteratively reweighted fit's step)."""
        with np.errstate(divide="ignore"):
            sigma = (1.0 / self.sw) / np.sqrt(w)
        return replace(self, sigma=sigma)


def check_settings(noise_std, max_iter, tol) -> np.ndarray:
    """Validate an estimator's iteration settings (``max_iter`` an integer >= 1, ``tol`` > 0) and
    return ``noise_std`` as a float array (a scalar or one entry per sample, each > 0, finite)."""
    integer("max_iter", max_iter, 1)
    if not (np.isfinite(tol) and tol > 0):
        raise ConfigError(f"tol must be > 0, got {tol!r}")
    sig = np.asarray(noise_std, dtype=float)
    noise_weights(sig, sig.size if sig.ndim else 1)  # validates > 0, finite
    return sig


def _mask(name: str, mask, n: int) -> np.ndarray:
    if mask is None:
        return np.zeros(n, dtype=bool)
    m = np.asarray(mask)
    if m.shape != (n,) or m.dtype != bool:
        raise ConfigError(f"{name} must be a boolean array with one entry per sample ({n}), got "
                          f"shape {m.shape} and dtype {m.dtype}")
    return m


def fit_data(model, q, y, noise_std: np.ndarray, *, weights=None, lag=None, censored=None,
             saturated=None, drop_censored: bool = False) -> FitData:
    """Validate a fit's inputs into :class:`FitData`.

    Parameters
    ----------
    model : PlumeModel
    q : (N, q_dim) array; y : (N,) array. Rows with a NaN or inf are dropped (counted, and
        warned about unless the lag is modelled: then a dropout still advances the lag).
    noise_std : float array, () or (N,), already checked > 0 (:func:`~optsample.estimation.
        fisher.noise_weights`).
    weights : (N,) finite numbers >= 0, optional; each residual's square is multiplied by its
        weight.
    lag : LagOperator over the N rows, optional (then every row of ``q`` must be finite).
    censored, saturated : (N,) bool arrays, optional; ``drop_censored`` leaves them out.

    Raises
    ------
    ConfigError
        Bad shapes, or fewer rows than parameters.
    DataError
        Fewer usable (finite, uncensored) samples than parameters among enough rows.
    """
    p = model.n_params
    q = model._q_array(q)
    y = np.asarray(y, dtype=float).reshape(-1)
    N = y.size
    if N != q.shape[0]:
        raise ConfigError(f"y must have one entry per row of q ({q.shape[0]}), got {N}")
    cen, sat = _mask("censored", censored, N), _mask("saturated", saturated, N)
    if (cen & sat).any():
        raise ConfigError("a reading cannot be both censored and saturated")
    if noise_std.ndim and noise_std.size != N:
        raise ConfigError(f"noise_std has {noise_std.size} entries but there are {N} samples")
    keep = np.isfinite(y) & np.all(np.isfinite(q), axis=1)
    n_dropped = int(np.sum(~keep))
    if lag is not None:
        if getattr(lag, "n", None) != N:
            raise ConfigError(f"lag must be a LagOperator over the {N} samples, got "
                              f"{type(lag).__name__} of {getattr(lag, 'n', '?')}")
        if not np.all(np.isfinite(q)):
            raise ConfigError("q must be finite for a lag-aware fit (every sample advances the lag)")
    elif n_dropped:
        warnings.warn(f"fit: dropped {n_dropped} of {N} samples with NaN or inf values",
                      RuntimeWarning, stacklevel=3)
    if drop_censored:
        keep &= ~(cen | sat)
    sig = noise_std[keep] if noise_std.ndim else np.full(int(keep.sum()), float(noise_std))
    if weights is not None:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.size != N or not np.all(np.isfinite(w) & (w >= 0)):
            raise ConfigError(f"weights must be {N} finite numbers >= 0 (one per sample), got "
                              f"shape {np.shape(weights)}")
        with np.errstate(divide="ignore"):
            sig = sig / np.sqrt(w[keep])  # 1 / sig = 0 where the weight is 0
    data = FitData(q=q[keep], y=y[keep], sigma=sig, censored=cen[keep], saturated=sat[keep],
                   keep=keep, n_dropped=n_dropped, q_all=q, lag=lag)
    n_exact = int(np.sum(~(data.censored | data.saturated)))
    if n_exact < p:
        # fewer rows than parameters is bad input; too few left after dropping non-finite
        # samples is a condition of the data (optsample.errors)
        what = "finite" if censored is None and saturated is None else "finite, uncensored"
        raise (ConfigError if N < p else DataError)(
            f"fit needs at least {p} {what} samples (one per parameter {list(model.param_names)}), "
            f"got {n_exact}")
    return data


def fit_start(model, data: FitData, theta0, lower: np.ndarray, upper: np.ndarray,
              threshold: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(theta_start, lo, hi)``: copies of the box bounds with ``t0`` cut just before the first
    reading that sees the plume (:func:`t0_upper_bound`; a censored reading is no detection;
    unchanged with ``threshold=None`` or a model without ``t0``), and the start ``theta0`` (p,)
    clipped into them.

    Raises
    ------
    ConfigError
        When ``theta0`` is not admissible, in the bounds or before.
    DataError
        When the ``t0`` cut leaves no release time above the lower bound.
    """
    theta0 = model.check_theta(theta0, name="theta0")
    lo, hi = lower.copy(), upper.copy()
    if threshold is not None and "t0" in model.param_names:
        it0 = model.param_names.index("t0")
        y_seen = np.where(data.censored, -np.inf, data.y) if data.censored.any() else data.y
        hi[it0] = min(hi[it0], t0_upper_bound(data.q, y_seen, data.sigma, threshold=threshold))
        if not lo[it0] < hi[it0]:
            raise DataError(f"bounds for t0 ({lo[it0]}, {upper[it0]}) leave no release time "
                            f"before the first sample that sees the plume (t0 <= {hi[it0]:g})")
    theta_start = np.clip(theta0, lo, hi)
    if not model.is_admissible(theta_start):
        raise ConfigError(f"theta0 clipped into the bounds is not admissible: {theta_start.tolist()}")
    return theta_start, lo, hi
