"""Robust nonlinear least squares: the fit (6.1) with a robust loss, and censored readings.

The cost, in the noise-normalised residuals ``f_i = (y_i - C(Q_i, theta)) / sigma_i``, is

    cost = 0.5 f_scale^2 sum_i rho((f_i / f_scale)^2)  [+ 0.5 (theta - m)^T P (theta - m)]

with the losses named as in ``scipy.optimize.least_squares`` (``f_scale`` in noise standard
deviations, ``u = (f / f_scale)^2``):

=========== ================================ ==========================
loss        rho(u)                           rho'(u)
=========== ================================ ==========================
linear      u                                1
huber       u if u <= 1 else 2 sqrt(u) - 1   1 if u <= 1 else u^-1/2
soft_l1     2 (sqrt(1 + u) - 1)              (1 + u)^-1/2
cauchy      log(1 + u)                       1 / (1 + u)
=========== ================================ ==========================

(scipy's bounded ``"arctan"`` loss is not offered: from a start 5 % off the Table 7.1 plume the
reweighted iteration stopped at a cost four times scipy's, in a flat region where the weights of
almost every sample vanish.)

Algorithm: iteratively reweighted least squares (IRLS), each weighted problem solved by the
plain fit's own solver, :meth:`optsample.estimation.nls.Estimator.fit` with ``weights=`` (its
trust-region Gauss–Newton or Levenberg–Marquardt in scaled parameters ``z = theta / s`` on the exact
AD Jacobian). At the iterate ``theta_k`` the weights ``w_i = rho'(u_i)`` define the surrogate
``0.5 f_scale^2 sum_i [rho(u_i^k) + w_i (u_i - u_i^k)]``, which touches the robust cost at
``theta_k`` with the same gradient ``J^T W f`` and, every ``rho`` here being concave in ``u``, lies
above it (a majorise–minimise step: the robust cost cannot increase). The weighted fit minimises
the surrogate; a step whose robust cost does not decrease (possible only through the one-sided
residuals below) is halved along the segment (the admissible set is convex). A fixed point has
``J^T W f = 0``: the stationarity condition that ``scipy.optimize.least_squares`` solves with the same
loss (its rescaling trick changes the Hessian model, not the gradient), so both find the same
minimiser from the same start.

Censored readings (below a detection limit, ``censored=``; at a saturation, ``saturated=``):

* ``censored_mode="drop"``: they are left out (simple; loses the information that the plume was
  weak there, and biases the fit towards the plume's strong part).
* ``censored_mode="bound"``: each is an inequality, kept as a one-sided residual. A censored
  reading ``y_i`` (the limit ``L``) says ``C_i <= L``: its residual is ``min(f_i, 0)``, zero while
  the model predicts below the limit and quadratic (through the loss) beyond it. A saturated
  reading says ``C_i >= y_i``: its residual is ``max(f_i, 0)``. This is the limit of a censored
  (Tobit) likelihood for small noise, kept in least-squares form so the same solver and Fisher
  information apply. With ``below_limit="zero"`` sensors the caller must pass the limit as ``y``.

Fisher information of a robust fit (stated, used for the covariance and for planning): the
IRLS weights at the solution, ``F = J^T diag(rho'(u_i)) J`` (+ prior), in parameter units, with
the one-sided residuals of inactive bounds contributing nothing. For the linear loss this is
(6.2). It is the information of a Gaussian fit that down-weights each sample as the loss does;
it does not include the sandwich correction ``H^-1 (J^T diag(rho'^2 f^2) J) H^-1``.

See docs/sensors-and-baselines.md.
"""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.fisher import crlb, noise_weights, parameter_scale
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate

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


def _mask(name: str, mask, n: int) -> np.ndarray:
    if mask is None:
        return np.zeros(n, dtype=bool)
    m = np.asarray(mask)
    if m.shape != (n,) or m.dtype != bool:
        raise ConfigError(f"{name} must be a boolean array with one entry per sample ({n}), got "
                          f"shape {m.shape} and dtype {m.dtype}")
    return m


class RobustEstimator:
    """A robust (and censoring-aware) nonlinear least-squares estimator, see the module docstring.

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
        The plain fit's solver for each weighted problem (the trust-region Gauss–Newton needed
        half the time of Levenberg–Marquardt on 4000 Problem 1 samples: LM restarts its damping
        at every reweighting); ``inner_max_iter`` its iterations.
    plume_threshold : float or None
        As for the Estimator, but off by default: the bound ``t0 <= first reading above the
        threshold`` rests on a single reading, and one gross outlier before the plume arrives
        then fixes the release time (seen with 1 % outliers on Problem 1: the bound fell to
        6-51 s after the release instead of 381 s, and the fit ended at the bound).
    censored_mode : {"drop", "bound"}
        What to do with censored and saturated readings (module docstring).
    """

    def __init__(self, model, *, wind=None, noise_std, loss: str = "huber", f_scale: float = 1.0,
                 bounds=None, prior: Prior | None = None, max_iter: int = 200, tol: float = 1e-12,
                 scale=None, plume_threshold: float | None = None, censored_mode: str = "bound",
                 method: str = "gauss-newton", inner_max_iter: int = 100) -> None:
        from optsample.estimation.nls import Estimator, _parse_bounds  # the plain fit's rules

        if loss not in LOSSES:
            raise ConfigError(f"loss must be one of {list(LOSSES)}, got {loss!r}")
        if not (isinstance(f_scale, int | float | np.floating) and math.isfinite(f_scale)
                and f_scale > 0):
            raise ConfigError(f"f_scale must be a number > 0 (noise stds), got {f_scale!r}")
        if censored_mode not in CENSORED_MODES:
            raise ConfigError(f"censored_mode must be one of {list(CENSORED_MODES)}, got "
                              f"{censored_mode!r}")
        if not (isinstance(max_iter, int | np.integer) and max_iter >= 1):
            raise ConfigError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        if method == "ipopt":
            raise ConfigError("method 'ipopt' has no robust loss or censoring; expected "
                              "'gauss-newton' or 'levenberg-marquardt'")
        if not (np.isfinite(tol) and tol > 0):
            raise ConfigError(f"tol must be > 0, got {tol!r}")
        self.model = model
        self.loss = loss
        self.f_scale = float(f_scale)
        self.censored_mode = censored_mode
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.plume_threshold = plume_threshold
        self.wind = model._wind_array(wind)
        sig = np.asarray(noise_std, dtype=float)
        noise_weights(sig, sig.size if sig.ndim else 1)
        self.noise_std = sig
        self.lower, self.upper = _parse_bounds(model, bounds)
        # the weighted problem of each reweighting: the plain fit, without its own t0 bound
        # (this estimator sets the bounds of every fit); it checks the prior and the scale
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
    def _terms(self, theta, data):
        """The robust cost's parts at ``theta``: normalised residuals ``f`` (n,) (zero where a
        one-sided residual is satisfied), the active mask, the weights ``rho'(u)`` (zero where
        inactive) and the cost (data part, prior part)."""
        q, y, sw, cen, sat = data[:5]
        c = self._predict(theta, data)[0] if len(data) > 5 else self.model.value(q, theta, self.wind)
        f = sw * (y - c)
        active = ~((cen & (f > 0)) | (sat & (f < 0)))
        f = np.where(active, f, 0.0)
        fs2 = self.f_scale ** 2
        rho, w = loss_rho(self.loss, f * f / fs2)
        dm = theta - self._m
        c_data = 0.5 * fs2 * float(rho.sum())
        return f, active, np.where(active, w, 0.0), c_data, 0.5 * float(dm @ self._P @ dm)

    def _predict(self, theta, data) -> tuple[np.ndarray, np.ndarray]:
        """Lag-aware data ``(..., q_all, lag, keep, vj)`` (``vj`` the model's values and
        sensitivities at ``q_all``): the lagged prediction ``(L C)[keep]`` and its sensitivities
        ``(L J)[keep]`` (optsample.estimation.lag)."""
        _q_all, lag, keep, vj = data[5:]
        c, jac = vj(theta)
        both = lag.apply(np.column_stack([c, jac]))[keep]
        return both[:, 0], both[:, 1:]

    def _solve(self, theta, s, lo, hi, data):
        """IRLS from ``theta`` (module docstring). Returns ``(theta, n_iter, success, message,
        terms at theta)``."""
        cur = self._terms(theta, data)
        cost = cur[3] + cur[4]
        if not math.isfinite(cost):
            return theta, 0, False, "non-finite residuals at the start", cur
        inner = copy.copy(self._inner)  # this fit's bounds, scale, wind and noise
        inner.lower, inner.upper, inner.scale = lo, hi, s
        inner.wind, inner.noise_std = self.wind, 1.0 / data[2]
        q, y = data[0], data[1]
        n_inner = 0
        for it in range(1, self.max_iter + 1):
            if len(data) > 5:  # the whole sequence, no residual outside keep (weight 0)
                q_all, lag, keep, _vj = data[5:]
                y_all = np.full(keep.size, np.nan)
                y_all[keep] = y
                w_all = np.zeros(keep.size)
                w_all[keep] = cur[2]
                inner.noise_std = np.ones(keep.size)
                inner.noise_std[keep] = 1.0 / data[2]
                e = inner.fit(q_all, y_all, theta, weights=w_all, lag=lag)
            else:
                e = inner.fit(q, y, theta, weights=cur[2])
            n_inner += int(e.n_iter)
            new = np.asarray(e.theta, dtype=float)
            step = new - theta
            trial, ct = None, math.inf
            for _ in range(30):  # halve along the segment until the robust cost decreases
                if self._admissible(theta + step, lo, hi):
                    trial = self._terms(theta + step, data)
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
            solution (module docstring); ``cost`` the robust cost.
        """
        from optsample.estimation.nls import t0_upper_bound

        m = self.model
        p = m.n_params
        q = m._q_array(q)
        y = np.asarray(y, dtype=float).reshape(-1)
        n_all = y.size
        if n_all != q.shape[0]:
            raise ConfigError(f"y must have one entry per row of q ({q.shape[0]}), got {n_all}")
        cen = _mask("censored", censored, n_all)
        sat = _mask("saturated", saturated, n_all)
        if (cen & sat).any():
            raise ConfigError("a reading cannot be both censored and saturated")
        sig = self.noise_std
        if sig.ndim and sig.size != n_all:
            raise ConfigError(f"noise_std has {sig.size} entries but there are {n_all} samples")
        sig = sig if sig.ndim else np.full(n_all, float(sig))
        keep = np.isfinite(y) & np.all(np.isfinite(q), axis=1)
        n_dropped = int(np.sum(~keep))
        q_all = q
        if lag is not None:
            if getattr(lag, "n", None) != n_all:
                raise ConfigError(f"lag must be a LagOperator over the {n_all} samples, got "
                                  f"{type(lag).__name__} of {getattr(lag, 'n', '?')}")
            if not np.all(np.isfinite(q)):
                raise ConfigError("q must be finite for a lag-aware fit (every sample advances the lag)")
        elif n_dropped:
            warnings.warn(f"fit: dropped {n_dropped} of {n_all} samples with NaN or inf values",
                          RuntimeWarning, stacklevel=2)
        if self.censored_mode == "drop":
            keep &= ~(cen | sat)
        q, y, sig, cen, sat = q[keep], y[keep], sig[keep], cen[keep], sat[keep]
        n = y.size
        n_exact = int(np.sum(~(cen | sat)))
        if n_exact < p:
            raise ConfigError(f"fit needs at least {p} finite, uncensored samples (one per parameter "
                              f"{list(m.param_names)}), got {n_exact}")
        theta0 = m.check_theta(theta0, name="theta0")
        s = self.scale if self.scale is not None else parameter_scale(m, theta0)
        lo, hi = self.lower.copy(), self.upper.copy()
        if self.plume_threshold is not None and "t0" in m.param_names:
            it0 = m.param_names.index("t0")
            # a censored reading is no detection; a saturated one is
            y_seen = np.where(cen, -np.inf, y)
            hi[it0] = min(hi[it0], t0_upper_bound(q, y_seen, sig, threshold=self.plume_threshold))
            if not lo[it0] < hi[it0]:
                raise ConfigError(f"bounds for t0 ({lo[it0]}, {self.upper[it0]}) leave no release time "
                                  f"before the first sample that sees the plume (t0 <= {hi[it0]:g})")
        theta_start = np.clip(theta0, lo, hi)
        if not m.is_admissible(theta_start):
            raise ConfigError(f"theta0 clipped into the bounds is not admissible: {theta_start.tolist()}")
        data = (q, y, 1.0 / sig, cen, sat)
        if lag is not None:
            from optsample.estimation.lag import ValueJacobian

            data = data + (q_all, lag, keep, ValueJacobian(m, q_all, self.wind))
        try:
            theta, n_iter, ok, msg, at = self._solve(theta_start, s, lo, hi, data)
        except (RuntimeError, np.linalg.LinAlgError, FloatingPointError) as exc:
            theta, n_iter, ok, msg = theta_start, 0, False, f"solver failed: {exc}"
            at = self._terms(theta, data)
        _f, active, w, c_data, c_prior = at
        cost = c_data + c_prior
        # the information at the solution, the loss's weights there: J^T diag(w / sigma^2) J + P
        jac = self._predict(theta, data)[1] if lag is not None else m.jacobian(q, theta, self.wind)
        Jz = jac * (data[2] * np.sqrt(w))[:, None] * s[None, :]
        Pz = s[:, None] * self._P * s[None, :]
        H = Jz.T @ Jz + Pz
        if not (math.isfinite(cost) and np.isfinite(H).all()):
            ok, msg = False, msg + "; non-finite residuals at the result"
            H = np.nan_to_num(H)
        cov = s[:, None] * crlb(H) * s[None, :]
        dof = int(active.sum()) - p
        ratio = 2.0 * c_data / dof if dof > 0 else math.inf
        if math.isfinite(ratio) and ratio > 0:
            cov_res = s[:, None] * crlb((H - Pz) / ratio + Pz) * s[None, :]
        else:
            cov_res = np.full((p, p), np.inf)
        fim = H / (s[:, None] * s[None, :])
        return Estimate(theta=theta, covariance=cov, covariance_residual=cov_res, success=bool(ok),
                        message=msg, n_iter=int(n_iter), cost=cost, method=self.method,
                        n_samples=int(n), n_dropped=int(n_all - n), param_names=m.param_names,
                        fim=0.5 * (fim + fim.T))


def robust_fit(model, q, y, theta0, *, wind=None, noise_std, loss: str = "huber",
               f_scale: float = 1.0, censored=None, saturated=None, censored_mode: str = "bound",
               **options) -> Estimate:
    """One-off form of :class:`RobustEstimator` (see the module docstring)."""
    est = RobustEstimator(model, wind=wind, noise_std=noise_std, loss=loss, f_scale=f_scale,
                          censored_mode=censored_mode, **options)
    return est.fit(q, y, theta0, censored=censored, saturated=saturated)
