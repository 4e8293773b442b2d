"""Nonlinear least-squares fits of a plume model to samples, eq. (6.1): the one-off :func:`fit`.

The estimators are :class:`~optsample.estimation.estimator.Estimator` (plain, reusable; its
methods and numerics are described there) and
:class:`~optsample.estimation.robust.RobustEstimator` (a robust loss, censored readings);
:func:`fit` builds the one the arguments ask for and fits once.
"""

from __future__ import annotations

from optsample.errors import ConfigError
from optsample.estimation.data import t0_upper_bound
from optsample.estimation.estimator import METHODS, Estimator
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate
from optsample.estimation.robust import robust_fit

__all__ = ["METHODS", "Estimator", "fit", "t0_upper_bound"]


def fit(model, q, y, theta0, *, wind=None, noise_std, method: str = "gauss-newton", bounds=None,
        prior: Prior | None = None, max_iter: int = 100, tol: float = 1e-10, scale=None,
        loss: str = "linear", f_scale: float = 1.0, censored=None, saturated=None,
        censored_mode: str = "bound", **options) -> Estimate:
    """Fit ``model`` to samples ``(q, y)``, eq. (6.1). One-off form of :class:`Estimator`.

    Parameters
    ----------
    model : PlumeModel
    q : (n, model.q_dim) array
        Sample points, rows ``[x, y, t]`` (m, m, s), eq. (3.10).
    y : (n,) array
        Measured concentrations.
    theta0 : (p,) array or dict keyed by parameter name
        Start.
    wind : (2,) array, optional
        Known constant wind (m/s).
    noise_std : float or (n,) array
        Measurement noise standard deviation.
    method : {"gauss-newton", "levenberg-marquardt", "ipopt"}
    bounds, prior, max_iter, tol, scale, **options
        See :class:`Estimator`.
    loss : {"linear", "huber", "soft_l1", "cauchy"}
        Robust loss on the noise-normalised residuals, as ``scipy.optimize.least_squares`` names
        them; anything but ``"linear"``, or ``censored`` / ``saturated`` given, fits with
        :class:`optsample.estimation.robust.RobustEstimator` (iteratively reweighted
        Levenberg–Marquardt; ``method`` is then ignored, ``"ipopt"`` refused).
    f_scale : float
        The loss's soft threshold, in noise standard deviations.
    censored, saturated : (n,) bool arrays, optional
        Readings below a detection limit / at a saturation; ``censored_mode`` ``"drop"`` or
        ``"bound"`` (one-sided residuals), see :mod:`optsample.estimation.robust`.

    Returns
    -------
    Estimate

    Notes
    -----
    Inside a loop, make one :class:`Estimator` and call its ``fit``: this function builds the
    graphs every time it is called.

    Examples
    --------
    Noise-free samples of the Table 7.1 plume, a start 10 % off: the fit recovers the truth.

    >>> import numpy as np
    >>> import optsample
    >>> model = optsample.plume_model("advection-diffusion-2d")
    >>> theta = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])
    >>> x, y, t = np.meshgrid(np.linspace(65, 95, 5), np.linspace(65, 95, 5), [400.0, 900.0, 1400.0])
    >>> q = np.column_stack([x.ravel(), y.ravel(), t.ravel()])
    >>> est = optsample.fit(model, q, model.value(q, theta), theta * 1.1, noise_std=1.0,
    ...                     method="levenberg-marquardt")
    >>> bool(est.success), bool(np.allclose(est.theta, theta, rtol=1e-6))
    (True, True)
    """
    if loss != "linear" or censored is not None or saturated is not None:
        if method == "ipopt":
            raise ConfigError(f"method 'ipopt' has no robust loss or censoring; got loss={loss!r}")
        return robust_fit(model, q, y, theta0, wind=wind, noise_std=noise_std, loss=loss,
                          f_scale=f_scale, censored=censored, saturated=saturated,
                          censored_mode=censored_mode, bounds=bounds, prior=prior, scale=scale,
                          **{k: v for k, v in options.items() if k == "plume_threshold"})
    est = Estimator(model, wind=wind, noise_std=noise_std, method=method, bounds=bounds,
                    prior=prior, max_iter=max_iter, tol=tol, scale=scale, **options)
    return est.fit(q, y, theta0)
