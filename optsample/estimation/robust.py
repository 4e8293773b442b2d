"""Robust nonlinear least squares: the fit (6.1) with a robust loss, and censored readings.

:class:`RobustEstimator` minimises ``0.5 f_scale^2 sum_i rho((f_i / f_scale)^2)`` (+ prior) in the
noise-normalised residuals ``f_i``, with scipy's losses ``linear``, ``huber``, ``soft_l1``,
``cauchy``, by iteratively reweighted least squares on :class:`~optsample.estimation.estimator.Estimator`.
Censored / saturated readings are dropped or kept as one-sided residuals (``censored_mode``). Its
FIM is ``J^T diag(rho'(u_i)) J`` (+ prior). The losses' table, the majorise–minimise argument,
the censoring model and the FIM's limits are in docs/estimation.md; see also
docs/sensors-and-baselines.md.
"""

from __future__ import annotations

import math

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.data import FitData, check_settings, fit_data, fit_start, parse_bounds
from optsample.estimation.estimator import Estimator
from optsample.estimation.fisher import parameter_scale
from optsample.estimation.lag import LagContext
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate, estimate_at

__all__ = ["LOSSES", "CENSORED_MODES", "RobustEstimator", "loss_rho", "robust_fit"]

LOSSES = ("linear", "huber", "soft_l1", "cauchy")
CENSORED_MODES = ("drop", "bound")


def loss_rho(loss: str, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``rho(u)`` and ``rho'(u)`` of a loss (scipy.optimize.least_squares's definitions), ``u >= 0``.

    Parameters
    ----------
    loss : one of :data:`LOSSES`
    u : (n,) array, squared scaled residuals ``(f / f_scale)^2``.

    Returns
    -------
    rho, drho : (n,) arrays
    """
    u = np.asarray(u, dtype=float)
    if loss == "linear":
        return u.copy(), np.ones_like(u)
    if loss == "huber":
        big = u > 1.0
        su = np.sqrt(np.where(big, u, 1.0))
        return np.where(big, 2.0 * su - 1.0, u), np.where(big, 1.0 / su, 1.0)
    if loss == "soft_l1":
        t = np.sqrt(1.0 + u)
        return 2.0 * (t - 1.0), 1.0 / t
    if loss == "cauchy":
        return np.log1p(u), 1.0 / (1.0 + u)
    raise ConfigError(f"loss must be one of {list(LOSSES)}, got {loss!r}")


class RobustEstimator:
    """A robust (and censoring-aware) nonlinear least-squares estimator (docs/estimation.md).

    Parameters
    ----------
    model : PlumeModel
    wind : (wind_dim,) array, optional
        Known constant wind, m/s.
    noise_std : float or (n,) array
        Noise standard deviation (the residuals are divided by it).
    loss : one of :data:`LOSSES`
    f_scale : float
        Soft threshold between inlier and outlier residuals, in noise standard deviations.
    bounds, prior, scale
        As for :class:`~optsample.estimation.nls.Estimator`.
    max_iter, tol
        Reweightings at most, and the relative decrease of the robust cost below which they stop
        (with a small step).
    method : {"gauss-newton", "levenberg-marquardt"}
        The plain fit's solver for each weighted problem (Gauss–Newton is the faster: LM
        restarts its damping at every reweighting); ``inner_max_iter`` its iterations.
    plume_threshold : float or None
        As for the Estimator, but off by default: one gross outlier before the plume arrives
        would fix the ``t0`` bound.
    censored_mode : {"drop", "bound"}
        What to do with censored and saturated readings (docs/estimation.md).
    """

    def __init__(self, model, *, wind=None, noise_std, loss: str = "huber", f_scale: float = 1.0,
                 bounds=None, prior: Prior | None = None, max_iter: int = 200, tol: float = 1e-12,
                 scale=None, plume_threshold: float | None = None, censored_mode: str = "bound",
                 method: str = "gauss-newton", inner_max_iter: int = 100) -> None:
        if loss not in LOSSES:
            raise ConfigError(f"loss must be one of {list(LOSSES)}, got {loss!r}")
        if not (isinstance(f_scale, int | float | np.floating) and math.isfinite(f_scale)
                and f_scale > 0):
            raise ConfigError(f"f_scale must be a number > 0 (noise stds), got {f_scale!r}")
        if censored_mode not in CENSORED_MODES:
            raise ConfigError(f"censored_mode must be one of {list(CENSORED_MODES)}, got "
                              f"{censored_mode!r}")
        if method == "ipopt":
            raise ConfigError("method 'ipopt' has no robust loss or censoring; expected "
                              "'gauss-newton' or 'levenberg-marquardt'")
        self.noise_std = check_settings(noise_std, max_iter, tol)
        self.model = model
        self.loss = loss
        self.f_scale = float(f_scale)
        self.censored_mode = censored_mode
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.plume_threshold = plume_threshold
        self.wind = model._wind_array(wind)
        self.lower, self.upper = parse_bounds(model, bounds)
        # the weighted problem of each reweighting: the plain fit's solver (this estimator sets
        # the bounds and scale of every solve); it checks the prior and the scale
        self._inner = Estimator(model, wind=self.wind, noise_std=1.0, method=method, prior=prior,
                                max_iter=inner_max_iter, tol=1e-14, plume_threshold=None)
        self.prior = prior
        self._P = self._inner._prior_info
        self._m = self._inner._prior_mean
        self.scale = None if scale is None else self._inner._check_scale(scale)

    @property
    def method(self) -> str:
        return f"irls-{self._inner.method}/{self.loss}"

    # ------------------------------------------------------------------ numerics
    def _terms(self, theta, data: FitData, lagged):
        """The robust cost's parts at ``theta``: normalised residuals ``f`` (n,) (zero where a
        one-sided residual is satisfied), the active mask, the weights ``rho'(u)`` (zero where
        inactive) and the cost (data part, prior part). ``lagged``: the lag's
        :class:`~optsample.estimation.lag.LagContext`, None without a lag."""
        if lagged is None:
            c = self.model.value(data.q, theta, self.wind)
        else:
            c = lagged.predict(theta)[0]
        f = data.sw * (data.y - c)
        active = ~((data.censored & (f > 0)) | (data.saturated & (f < 0)))
        f = np.where(active, f, 0.0)
        fs2 = self.f_scale ** 2
        rho, w = loss_rho(self.loss, f * f / fs2)
        dm = theta - self._m
        c_data = 0.5 * fs2 * float(rho.sum())
        return f, active, np.where(active, w, 0.0), c_data, 0.5 * float(dm @ self._P @ dm)

    def _solve(self, theta, s, lo, hi, data: FitData, lagged):
        """IRLS from ``theta`` (docs/estimation.md). Returns ``(theta, n_iter, success, message,
        terms at theta)``."""
        cur = self._terms(theta, data, lagged)
        cost = cur[3] + cur[4]
        if not math.isfinite(cost):
            return theta, 0, False, "non-finite residuals at the start", cur
        for it in range(1, self.max_iter + 1):
            start = np.clip(theta, lo, hi)
            z = self._inner._solve(data.weighted(cur[2]), start, s, lo, hi)[0]
            step = z * s - theta
            trial, ct = None, math.inf
            for _ in range(30):  # halve along the segment until the robust cost decreases
                if self._admissible(theta + step, lo, hi):
                    trial = self._terms(theta + step, data, lagged)
                    ct = trial[3] + trial[4]
                    if ct <= cost:
                        break
                step = 0.5 * step
            dz = np.abs(step / s).max()
            zmax = np.abs(theta / s).max()
            if trial is None or not ct <= cost:
                if dz <= 1e-10 * (1.0 + zmax):
                    return theta, it, True, "converged: no further decrease possible", cur
                return theta, it, False, "reweighted fit could not decrease the robust cost", cur
            dcost = cost - ct
            theta, cur, cost = theta + step, trial, ct
            if dz <= 1e-13 * (1.0 + zmax) or (dcost <= self.tol * max(cost, np.finfo(float).tiny)
                                               and dz <= 1e-9 * (1.0 + zmax)):
                return theta, it, True, "converged", cur
        return theta, self.max_iter, False, (f"no convergence in max_iter={self.max_iter} "
                                             f"reweightings"), cur

    def _admissible(self, theta, lo, hi) -> bool:
        return bool(np.all(np.isfinite(theta)) and (theta >= lo).all() and (theta <= hi).all()
                    and self.model.is_admissible(theta))

    # ------------------------------------------------------------------ the fit
    def fit(self, q, y, theta0, *, censored=None, saturated=None, lag=None) -> Estimate:
        """Fit the model to ``(q, y)`` with the robust loss, from ``theta0``.

        Parameters
        ----------
        q : (n, q_dim) array
            Sample points ``[x, y, t]`` (m, m, s), eq. (3.10).
        y : (n,) array
            Readings; NaN/inf (dropouts) are dropped and counted in ``n_dropped`` (warned about).
            A censored reading holds the detection limit, a saturated one the saturation value.
        theta0 : (p,) array or dict
            Start, clipped into the bounds.
        censored, saturated : (n,) bool arrays, optional
            Readings below the detection limit / at the saturation (see ``censored_mode``).
        lag : :class:`~optsample.estimation.lag.LagOperator` over the n rows, optional
            The sensor's lag, modelled: every prediction (the censoring rule's too) is the lagged
            ``L C(Q, theta)``; rows left out (dropouts, NaN; censored ones with ``"drop"``) still
            advance the lag. None: unchanged.

        Returns
        -------
        Estimate
            ``method`` is ``"irls-lm/<loss>"``; ``fim`` and ``covariance`` from the weights at the
            solution (docs/estimation.md); ``cost`` the robust cost.
        """
        m = self.model
        p = m.n_params
        data = fit_data(m, q, y, self.noise_std, lag=lag, censored=censored, saturated=saturated,
                        drop_censored=self.censored_mode == "drop")
        theta_start, lo, hi = fit_start(m, data, theta0, self.lower, self.upper,
                                        self.plume_threshold)
        s = self.scale if self.scale is not None else parameter_scale(m, theta0)  # of theta0, unclipped
        lagged = None if lag is None else LagContext(m, data.q_all, lag, data.keep, data.y,
                                                      data.sw, s, self.wind)
        try:
            theta, n_iter, ok, msg, at = self._solve(theta_start, s, lo, hi, data, lagged)
        except (RuntimeError, np.linalg.LinAlgError, FloatingPointError) as exc:
            theta, n_iter, ok, msg = theta_start, 0, False, f"solver failed: {exc}"
            at = self._terms(theta, data, lagged)
        _f, active, w, c_data, c_prior = at
        cost = c_data + c_prior
        # the information at the solution, the loss's weights there: J^T diag(w / sigma^2) J + P
        jac = m.jacobian(data.q, theta, self.wind) if lagged is None else lagged.predict(theta)[1]
        Jz = jac * (data.sw * np.sqrt(w))[:, None] * s[None, :]
        Pz = s[:, None] * self._P * s[None, :]
        H = Jz.T @ Jz + Pz
        return estimate_at(theta, H, Pz, s, cost=cost, data_cost=c_data, dof=int(active.sum()) - p,
                           success=ok, message=msg, n_iter=int(n_iter), method=self.method,
                           n_samples=data.n, n_dropped=int(data.keep.size - data.n),
                           param_names=m.param_names)


def robust_fit(model, q, y, theta0, *, wind=None, noise_std, loss: str = "huber",
               f_scale: float = 1.0, censored=None, saturated=None, censored_mode: str = "bound",
               **options) -> Estimate:
    """One-off form of :class:`RobustEstimator`."""
    est = RobustEstimator(model, wind=wind, noise_std=noise_std, loss=loss, f_scale=f_scale,
                          censored_mode=censored_mode, **options)
    return est.fit(q, y, theta0, censored=censored, saturated=saturated)
