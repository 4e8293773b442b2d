"""When is a fit good enough to steer by? Trust rules for the hand-over from exploring to D-optimal
ascent.

A mission explores (a lawnmower sweep) until its fit is *trusted*, then ascends the D-optimal
criterion. The rule that decides must not depend on the plume's numbers: the ascent is what buys
information on D, C0 and t0, so it must start as soon as the fit can steer it, not when every
parameter is already known to a fixed percentage (a rule that asks t0 to 10 % asks 2 s of a release
at 20 s and 10 s of one at 100 s). Two rules:

* ``"localised"`` (the default): the source is localised and the fit is consistent with the data:

  - the Cramér–Rao std of ``x0`` and of ``y0`` is below ``length`` (m): a length the formation
    can resolve, by default its size (the largest distance between two agents). The formation
    then knows where the plume is to within its own extent, so the gradient of the criterion
    points somewhere meaningful;
  - every parameter is identified (a finite std);
  - the weighted residuals pass a chi-square test: ``2 cost = sum((y - C) / sigma)^2`` is below
    the ``1 - alpha`` quantile of the chi-square distribution with ``n - p`` degrees of freedom.
    With Gaussian noise of the stated std and a model that fits, this fails with probability
    ``alpha``; a fit to the noise alone, or to the wrong basin, fails it. It uses only the
    noise level the robots were given, not the truth.

* ``"relative-std"``: the previous rule: every Cramér–Rao std below ``rel_std`` times the
  parameter's scale. Kept for reproducing earlier results.

See docs/robust.md (the hand-over rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError

__all__ = ["TRUST_RULES", "TrustRule", "TrustDecision", "chi2_upper"]

#: The rules :class:`TrustRule` understands.
TRUST_RULES = ("localised", "relative-std")


def chi2_upper(dof: int, alpha: float) -> float:
    """The ``1 - alpha`` quantile of the chi-square distribution with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(1.0 - float(alpha), int(dof)))


@dataclass(frozen=True)
class TrustDecision:
    """The outcome of a trust rule: ``trusted`` and why (one short phrase per failed test)."""

    trusted: bool
    reason: str
    localised: bool = False
    consistent: bool = False


@dataclass(frozen=True)
class TrustRule:
    """A documented hand-over rule (module notes).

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
    """

    kind: str = "localised"
    length: float | None = None
    alpha: float = 1e-3
    rel_std: float = 0.1

    def __post_init__(self) -> None:
        if self.kind not in TRUST_RULES:
            raise ConfigError(f"fit.trust.rule must be one of {list(TRUST_RULES)}, got {self.kind!r}")
        if self.length is not None and not (math.isfinite(self.length) and self.length > 0):
            raise ConfigError(f"fit.trust.length_m must be > 0 (or null for the formation's size), "
                              f"got {self.length}")
        if not (0 < self.alpha < 1):
            raise ConfigError(f"fit.trust.alpha must be in (0, 1), got {self.alpha}")
        if not (math.isfinite(self.rel_std) and self.rel_std > 0):
            raise ConfigError(f"fit.trust.rel_std must be > 0, got {self.rel_std}")

    def decide(self, *, param_names, theta, covariance, scale, cost: float, n_samples: int,
               formation_size: float | None = None) -> TrustDecision:
        """Whether an accepted fit is trusted.

        Parameters
        ----------
        param_names : sequence of str, the model's (3.9).
        theta : (p,) the estimate; covariance : (p, p) its CRLB (6.3).
        scale : (p,) parameter scale (:func:`~optsample.estimation.parameter_scale`).
        cost : ``0.5 sum(((y - C) / sigma)^2)`` at the estimate (the fit's cost).
        n_samples : samples in the fit.
        formation_size : m, the default ``length``.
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
            consistent = 2.0 * float(cost) <= limit
            if not consistent:
                reasons.append(f"chi-square {2 * cost:.4g} > {limit:.4g} ({dof} dof)")
        ok = localised and consistent
        return TrustDecision(ok, "; ".join(reasons), localised=localised, consistent=consistent)
