"""When is a fit good enough to steer by? Trust rules for the hand-over from exploring to D-optimal
ascent.

:class:`TrustRule` decides (:class:`TrustDecision`): ``"localised"`` (default: Cramér–Rao std of
``x0`` and ``y0`` below ``length``, every parameter identified, and a chi-square test of the
weighted residuals, :func:`chi2_upper`, optionally with a relative model error,
:func:`model_error_chi2`) or ``"relative-std"`` (every std below ``rel_std`` times its scale).
Why these rules and the model-error form: docs/estimation.md; the hand-over in docs/robust.md,
the switch's model error in docs/problem2.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError

__all__ = ["TRUST_RULES", "TrustRule", "TrustDecision", "chi2_upper", "model_error_chi2"]

#: The rules :class:`TrustRule` understands.
TRUST_RULES = ("localised", "relative-std")


def chi2_upper(dof: int, alpha: float) -> float:
    """The ``1 - alpha`` quantile of the chi-square distribution with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(1.0 - float(alpha), int(dof)))


def model_error_chi2(residuals, predicted, noise_std: float, kappa: float) -> float:
    """The residuals' chi-square statistic with a relative model error (docs/estimation.md).

    ``sum(r_i^2 / (sigma^2 + (kappa C_i)^2))``: with ``kappa = 0`` it is ``sum((r / sigma)^2)``,
    twice the plain fit's cost (6.1).

    Parameters
    ----------
    residuals : (n,) ``y - C(theta)`` at the fit's samples (concentration units).
    predicted : (n,) ``C(theta)`` there, the fit's prediction (concentration units).
    noise_std : float, the stated noise std ``sigma`` (> 0, concentration units).
    kappa : float, the relative model error (>= 0, dimensionless).
    """
    r = np.asarray(residuals, dtype=float).reshape(-1)
    c = np.asarray(predicted, dtype=float).reshape(-1)
    if r.shape != c.shape:
        raise ValueError(f"residuals {r.shape} and predicted {c.shape} must have the same shape")
    var = float(noise_std) ** 2 + (float(kappa) * c) ** 2
    return float(np.sum(r * r / var))


@dataclass(frozen=True)
class TrustDecision:
    """The outcome of a trust rule: ``trusted`` and why (one short phrase per failed test)."""

    trusted: bool
    reason: str
    localised: bool = False
    consistent: bool = False


@dataclass(frozen=True)
class TrustRule:
    """A documented hand-over rule (docs/estimation.md).

    Parameters
    ----------
    kind : {"localised", "relative-std"}
    length : float, m, optional
        ``"localised"``: the bound on the CRLB std of ``x0`` and ``y0``; None: the formation's size,
        passed to :meth:`decide`.
    alpha : float
        ``"localised"``: the chi-square test's level (probability of rejecting a good fit).
    rel_std : float
        ``"relative-std"``: the bound on each CRLB std relative to the parameter's scale.
    model_error : float
        ``"localised"``: the relative model error ``kappa`` (>= 0) of the chi-square test
        (docs/estimation.md); 0, the default, is the test against the stated noise alone. Above 0,
        :meth:`decide` needs the fit's ``residuals``, ``predicted`` and ``noise_std``.
    """

    kind: str = "localised"
    length: float | None = None
    alpha: float = 1e-3
    rel_std: float = 0.1
    model_error: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in TRUST_RULES:
            raise ConfigError(f"fit.trust.rule must be one of {list(TRUST_RULES)}, got {self.kind!r}")
        if self.length is not None and not (math.isfinite(self.length) and self.length > 0):
            raise ConfigError(f"fit.trust.length_m must be > 0 (or null for the formation's size), "
                              f"got {self.length}")
        if not (0 < self.alpha < 1):
            raise ConfigError(f"fit.trust.alpha must be in (0, 1), got {self.alpha}")
        positive("fit.trust.rel_std", self.rel_std)
        try:
            kappa = float(self.model_error)
        except (TypeError, ValueError):
            kappa = math.nan
        if not (math.isfinite(kappa) and kappa >= 0):
            raise ConfigError(f"model_error (the relative model error kappa of the residual test) "
                              f"must be a finite number >= 0, got {self.model_error!r}")

    def decide(self, *, param_names, theta, covariance, scale, cost: float, n_samples: int,
               formation_size: float | None = None, residuals=None, predicted=None,
               noise_std: float | None = None) -> TrustDecision:
        """Whether an accepted fit is trusted.

        Parameters
        ----------
        param_names : sequence of str, the model's (3.9).
        theta : (p,) the estimate; covariance : (p, p) its CRLB (6.3).
        scale : (p,) parameter scale (:func:`~optsample.estimation.parameter_scale`).
        cost : ``0.5 sum(((y - C) / sigma)^2)`` at the estimate (the fit's cost).
        n_samples : samples in the fit.
        formation_size : m, the default ``length``.
        residuals, predicted : (n_samples,) ``y - C`` and ``C`` at the fit's samples, and
        noise_std : the stated noise std: needed only with ``model_error > 0`` (the test then
            reads :func:`model_error_chi2` instead of ``2 cost``).
        """
        cov = np.asarray(covariance, dtype=float)
        d = np.diag(cov)
        finite = bool(np.all(np.isfinite(d)) and np.all(d >= 0))
        if self.kind == "relative-std":
            ok = finite and bool(np.all(np.sqrt(np.where(finite, d, 0.0))
                                        < self.rel_std * np.asarray(scale, float)))
            return TrustDecision(ok, "" if ok else f"a CRLB std >= {self.rel_std:g} x its scale",
                                 localised=ok, consistent=ok)
        names = list(param_names)
        if "x0" not in names or "y0" not in names:
            raise ConfigError(f"fit.trust.rule 'localised' needs parameters x0 and y0; the model "
                              f"has {names}")
        length = self.length if self.length is not None else formation_size
        if length is None or not (math.isfinite(length) and length > 0):
            raise ConfigError(f"fit.trust.length_m is needed (no formation size given), got {length}")
        reasons = []
        if not finite:
            reasons.append("a parameter is not identified")
        sx = math.sqrt(d[names.index("x0")]) if finite else math.inf
        sy = math.sqrt(d[names.index("y0")]) if finite else math.inf
        localised = finite and sx < length and sy < length
        if finite and not localised:
            reasons.append(f"source std ({sx:.3g}, {sy:.3g}) m >= {length:g} m")
        dof = int(n_samples) - len(names)
        consistent = False
        if dof < 1:
            reasons.append("no residual degrees of freedom")
        elif not math.isfinite(cost):
            reasons.append("cost not finite")
        else:
            limit = chi2_upper(dof, self.alpha)
            if self.model_error > 0:
                if residuals is None or predicted is None or noise_std is None:
                    raise ValueError("a trust rule with model_error > 0 needs the fit's residuals, "
                                     "predicted values and noise_std")
                stat = model_error_chi2(residuals, predicted, noise_std, self.model_error)
            else:
                stat = 2.0 * float(cost)
            consistent = stat <= limit
            if not consistent:
                reasons.append(f"chi-square {stat:.4g} > {limit:.4g} ({dof} dof)")
        ok = localised and consistent
        return TrustDecision(ok, "; ".join(reasons), localised=localised, consistent=consistent)
