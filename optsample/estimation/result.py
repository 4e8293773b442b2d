"""The frozen result of a fit."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optsample.estimation.fisher import crlb

__all__ = ["Estimate", "estimate_at"]


@dataclass(frozen=True, eq=False)
class Estimate:
    """Result of a nonlinear least-squares fit, eq. (6.1).

    Attributes
    ----------
    theta : (p,) array
        Estimated parameters in ``param_names`` order (eq. (3.9)).
    covariance : (p, p) array
        Inverse Fisher information at ``theta`` (6.2)-(6.3), prior included, with the noise level
        the estimator was given; ``inf`` for parameters the samples cannot identify.
    covariance_residual : (p, p) array
        The same with the noise variance estimated from the residuals,
        ``sigma_hat^2 / sigma^2 = sum(((y - C) / sigma)^2) / (n - p)``.
    success : bool
        Whether the solver converged. A failed fit does not raise: ``theta`` is then the last
        admissible iterate (or the start) and ``message`` says why.
    message : str
    n_iter : int
        Iterations taken.
    cost : float
        ``0.5 sum(((y - C(theta)) / sigma)^2)`` plus the prior's
        ``0.5 (theta - m)^T P (theta - m)``, at ``theta``.
    method : str
    n_samples : int
        Samples used (after dropping non-finite ones).
    n_dropped : int
        Samples dropped because ``y`` or ``q`` was NaN or inf.
    param_names : tuple of str
    fim : (p, p) array
        Fisher information at ``theta`` (prior included), unscaled.
    """

    theta: np.ndarray
    covariance: np.ndarray
    covariance_residual: np.ndarray
    success: bool
    message: str
    n_iter: int
    cost: float
    method: str
    n_samples: int
    n_dropped: int
    param_names: tuple[str, ...]
    fim: np.ndarray

    def __post_init__(self) -> None:
        for name in ("theta", "covariance", "covariance_residual", "fim"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def std(self) -> np.ndarray:
        """Cramér–Rao standard deviations ``sqrt(diag(covariance))``, ``(p,)``."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def std_residual(self) -> np.ndarray:
        """Standard deviations from :attr:`covariance_residual`, ``(p,)``."""
        return np.sqrt(np.maximum(np.diag(self.covariance_residual), 0.0))

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` of the estimate."""
        return {k: float(v) for k, v in zip(self.param_names, self.theta)}

    def __repr__(self) -> str:
        vals = ", ".join(f"{k}={v:.6g}" for k, v in self.as_dict().items())
        return (f"Estimate({vals}; success={self.success}, method={self.method!r}, "
                f"n_iter={self.n_iter}, cost={self.cost:.6g})")


def estimate_at(theta, H, Pz, s, *, cost: float, data_cost: float, dof: int, success: bool,
                message: str, **fields) -> Estimate:
    """The :class:`Estimate` at ``theta`` (p,) from the Gauss–Newton information in scaled
    parameters ``H = J^T W J + Pz`` (p, p) (``Pz`` the prior's, ``s`` (p,) the scale): the CRLB
    (6.3) with the stated noise and with the noise variance estimated from the residuals,
    ``2 data_cost / dof`` (``inf`` for ``dof <= 0``). A non-finite cost or ``H`` makes a failed
    fit. ``fields``: ``n_iter``, ``method``, ``n_samples``, ``n_dropped``, ``param_names``."""
    p = s.size
    if not (math.isfinite(cost) and np.isfinite(H).all()):
        success, message = False, message + "; non-finite residuals at the result"
        H = np.nan_to_num(H)
    cov = s[:, None] * crlb(H) * s[None, :]
    ratio = 2.0 * data_cost / dof if dof > 0 else math.inf
    if math.isfinite(ratio) and ratio > 0:
        cov_res = s[:, None] * crlb((H - Pz) / ratio + Pz) * s[None, :]
    else:
        cov_res = np.full((p, p), np.inf)
    fim = H / (s[:, None] * s[None, :])
    return Estimate(theta=theta, covariance=cov, covariance_residual=cov_res, success=bool(success),
                    message=message, cost=cost, fim=0.5 * (fim + fim.T), **fields)
