"""The source seekers of Problem 2's strategies: :class:`MappedSeeker` (the target is a
:class:`~optsample.models.source_map.SourceMap`'s source position) and :class:`TrustSeeker` (the
switching seeker with a trust rule on the fit's own CRLB and residuals,
:class:`optsample.estimation.trust.TrustRule`; :mod:`optsample.experiments.problem2`, "The
switch")."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from optsample.planning.seek import SourceSeeker

__all__ = ["MappedSeeker", "TrustSeeker"]


@dataclass(eq=False)
class MappedSeeker(SourceSeeker):
    """:class:`~optsample.planning.seek.SourceSeeker` whose target is ``source_map``'s source
    position (a model on the room's wall has no ``x0, y0`` of its own): estimation only."""

    source_map: object = None

    def target_of(self, theta, centre) -> np.ndarray:
        if self.source_map is None:
            return super().target_of(theta, centre)
        return self._space.project(self.source_map.position(theta), centre)


@dataclass(eq=False)
class TrustSeeker(MappedSeeker):
    """The switching seeker with a trust rule on the fit's own numbers (module notes, "The
    switch"): seek while ``rule`` trusts the latest accepted fit (``ctx.estimate``: its
    CRLB and its residual cost), anemotaxis otherwise and before any fit. ``model`` gives
    the parameter scale; ``formation_size`` (m) the rule's default length."""

    rule: object = None
    model: object = None
    formation_size: float = 1.0
    noise_std: float = 1.0
    _decided: tuple = field(default=(None, False), init=False, repr=False)
    n_trust_changes: int = field(default=0, init=False)

    def trusted(self, ctx) -> bool:
        e = ctx.estimate
        if e is None:
            return False
        if self._decided[0] is not e:
            from optsample.estimation import parameter_scale

            theta = np.asarray(e.theta, dtype=float)
            cov = np.asarray(e.covariance, dtype=float)
            scale = np.asarray(parameter_scale(self.model, theta), float)
            n = int(e.n_samples)
            sm = self.source_map
            if sm is not None and not sm.identity:
                # the rule reads x0, y0: the wall's point and its delta-method CRLB; it counts
                # the residual degrees of freedom as n_samples - len(names), and the names hold
                # one more entry (x0, y0 for s) than the model has parameters
                theta, cov = sm.transform(theta, cov)
                scale = np.concatenate([[scale[0], scale[0]], scale[1:]])
                n += len(sm.names) - self.model.n_params
            extra = {}
            if getattr(self.rule, "model_error", 0.0) > 0:
                extra = dict(zip(("residuals", "predicted"), self.residuals(ctx, e)),
                             noise_std=self.noise_std)
            d = self.rule.decide(param_names=self.param_names, theta=theta, covariance=cov,
                                 scale=scale, cost=float(e.cost), n_samples=n,
                                 formation_size=self.formation_size, **extra)
            self._decided = (e, bool(d.trusted))
        return self._decided[1]

    def residuals(self, ctx, e) -> tuple[np.ndarray, np.ndarray]:
        """``y - C`` and ``C`` (each ``(e.n_samples,)``) at the fit's samples, ``C`` the model at
        the fit's ``theta`` with the wind it was fitted with. The fit's samples are the last
        ``e.n_samples`` finite rows of the context's: the mission fits the samples so far (or
        the last ``window_s`` of them) and plans in the same step, and :meth:`trusted` decides
        a new estimate at the first step that sees it."""
        q = np.asarray(ctx.q, dtype=float)
        y = np.asarray(ctx.y, dtype=float).reshape(-1)
        keep = np.flatnonzero(np.isfinite(y) & np.all(np.isfinite(q), axis=1))
        keep = keep[len(keep) - int(e.n_samples):] if int(e.n_samples) > 0 else keep[:0]
        c = np.asarray(self.model.value(q[keep], np.asarray(e.theta, dtype=float),
                                        wind=np.asarray(ctx.wind_model, dtype=float)),
                       dtype=float).reshape(-1)
        return y[keep] - c, c
