"""Robust greedy D-optimal ascent: (6.5)-(6.6) on the ED or maximin criterion over parameter samples.

The local greedy planner (:mod:`optsample.planning.greedy`) ascends
``log det(S (F_past + F_next(chi)) S + ridge I)`` at the estimate. This one ascends the robust
criterion of :mod:`optsample.estimation.robust_design` over samples ``theta_1 .. theta_S``:

    J(chi) = combine_k  log det( S (F_past(theta_k) + F_next(chi; theta_k)) S + ridge I )

with ``combine`` the mean (ED) or the smoothed minimum (maximin). ``F_past(theta_k)`` is the
information of the samples taken so far *at the sample* ``theta_k``, not at the estimate (the
past design is as uncertain as the next one), kept by :class:`SampleSet`. One graph takes the
samples and their past FIMs as inputs; the gradient is exact (CasADi AD). See docs/robust.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError
from optsample.estimation import fim_expression, fisher_information, parameter_scale
from optsample.estimation.robust_design import (
    ROBUST_CRITERIA,
    laplace_samples,
    robust_expression,
    standard_draws,
)
from optsample.planning.greedy import ascent_decision, formation_points
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.robots import Formation

__all__ = ["RobustGreedyDOptimal", "robust_greedy_function", "SampleSet"]


class SampleSet:
    """Parameter samples and the past samples' FIM at each, kept up to date along a mission.

    The samples are redrawn (the same standard-normal draws: common random numbers) when the
    estimate or its covariance changes, and the past FIMs are then recomputed from all samples so
    far; between fits only the new rows are added. Before the first fit, or while the covariance
    is not finite, it is capped (``max_rel_std``). Shared by the robust greedy and horizon planners.

    Parameters
    ----------
    model : PlumeModel; noise_std : float (6.2).
    draws : (S, p) standard-normal draws (:func:`~optsample.estimation.robust_design.standard_draws`),
        or None with ``prior_samples``.
    prior_samples : (S, p) a user's prior as samples (used as they are), optional.
    max_rel_std : cap of :func:`~optsample.estimation.robust_design.laplace_samples`.
    """

    def __init__(self, model, noise_std: float, *, draws=None, prior_samples=None,
                 max_rel_std: float = 1.0) -> None:
        self.model = model
        self.noise_std = float(noise_std)
        self.draws = draws
        self.prior_samples = prior_samples
        self.max_rel_std = float(max_rel_std)
        self.thetas: np.ndarray | None = None
        self.F_past: np.ndarray | None = None
        self._key: tuple | None = None
        self._n_rows = 0

    def samples(self, theta_hat, covariance) -> np.ndarray:
        """(S, p) samples for an estimate and its covariance (or the prior samples)."""
        if self.prior_samples is not None:
            return np.array(self.prior_samples, dtype=float)
        return laplace_samples(self.model, theta_hat, covariance, self.draws,
                               max_rel_std=self.max_rel_std)

    def update(self, ctx: PlanContext) -> None:
        """Bring the samples and past FIMs up to the context (its estimate and samples so far)."""
        theta = np.asarray(ctx.theta_hat, dtype=float)
        est = ctx.estimate
        cov = (np.asarray(est.covariance, dtype=float) if est is not None
               else np.full((theta.size, theta.size), np.inf))
        # the wind is not part of the key: like the mission's own FIM, the past rows keep the wind
        # they were added with, and only new rows see a new (measured) wind
        key = (theta.tobytes(), cov.tobytes())
        q = np.asarray(ctx.q, dtype=float)
        wind = np.asarray(ctx.wind_model, dtype=float)

        def fims(rows):
            return np.array([fisher_information(self.model, rows, th, noise_std=self.noise_std,
                                                wind=wind) for th in self.thetas])

        if key != self._key:
            self._key = key
            self.thetas = self.samples(theta, cov)
            self.F_past = fims(q)
        elif len(q) > self._n_rows:
            self.F_past = self.F_past + fims(q[self._n_rows:])
        else:
            return
        self._n_rows = len(q)


def robust_greedy_function(model, formation: Formation, *, noise_std: float, ridge: float,
                           n_samples: int, criterion: str, smoothing: float) -> ca.Function:
    """The CasADi function ``robust_greedy_dopt``.

    Inputs: ``chi`` (2,) m, ``heading`` rad, ``thetas`` (p, S) parameter samples, ``F_past``
    (p, p S) unscaled FIMs of the samples so far at each sample (blocks side by side), ``scale``
    (p,), ``t`` (s) time of the next samples, ``wind`` (2,) m/s.
    Outputs: ``J`` (the robust criterion), ``dJ_dchi`` (2,), ``logdets`` (S,) per sample.
    """
    p = model.n_params
    S = int(n_samples)
    chi = ca.SX.sym("chi", 2)
    heading = ca.SX.sym("heading")
    thetas = ca.SX.sym("thetas", p, S)
    F_past = ca.SX.sym("F_past", p, p * S)
    s = ca.SX.sym("scale", p)
    t = ca.SX.sym("t")
    wind = ca.SX.sym("wind", 2)
    q = formation_points(formation, chi, heading, t)
    Sd = ca.diag(s)
    F_tot = []
    for k in range(S):
        F_next = fim_expression(model, q, thetas[:, k], wind, noise_std=noise_std, scale=s)
        Fp = F_past[:, k * p:(k + 1) * p]
        F_tot.append(ca.mtimes([Sd, Fp, Sd]) + F_next + ridge * ca.SX.eye(p))
    J, lds = robust_expression(F_tot, criterion, smoothing=smoothing, floor=ridge * 1e-6)
    grad = ca.gradient(J, chi)
    return ca.Function("robust_greedy_dopt", [chi, heading, thetas, F_past, s, t, wind],
                       [J, grad, ca.vertcat(*lds)],
                       ["chi", "heading", "thetas", "F_past", "scale", "t", "wind"],
                       ["J", "dJ_dchi", "logdets"])


@dataclass(eq=False)
class RobustGreedyDOptimal:
    """Greedy ascent (6.6) of a robust D-optimal criterion (Planner protocol).

    Parameters
    ----------
    model : PlumeModel the leader fits.
    formation : the formation whose sensor positions take the next samples.
    noise_std : measurement noise standard deviation (concentration units), > 0 — (6.2).
    epsilon : gain of (6.6), m^2/s per unit of J, > 0.
    v_sat : saturation speed of the virtual centre (6.6), m/s, > 0.
    Ts : sampling time in s: the next samples are taken at ``ctx.t + Ts``.
    ridge : added to the scaled FIM before the log det, > 0.
    criterion : "ED" (mean of log det), "maximin" (smoothed minimum) or "local" (the estimate
        only: then the planner equals :class:`~optsample.planning.greedy.GreedyDOptimal`).
    n_samples : odd number of parameter samples S (the estimate plus antithetic pairs).
    smoothing : beta of the smoothed minimum (1 / log det units), > 0; the smoothed value is
        within ``log(S) / beta`` of the exact minimum.
    seed : seed of the fixed standard-normal draws (common random numbers).
    max_rel_std : cap on a parameter's sampled std, in units of its scale.
    prior_samples : (S, p) array, optional. A user's prior as samples: used instead of the
        Laplace samples of the fit's covariance (then ``n_samples`` is their number).
    """

    model: object
    formation: Formation
    noise_std: float
    epsilon: float
    v_sat: float
    Ts: float
    ridge: float = 1e-6
    criterion: str = "ED"
    n_samples: int = 9
    smoothing: float = 10.0
    seed: int = 0
    max_rel_std: float = 1.0
    prior_samples: np.ndarray | None = None
    name: str = "robust-greedy"
    _fn: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for key in ("noise_std", "epsilon", "v_sat", "Ts", "ridge", "smoothing", "max_rel_std"):
            setattr(self, key, positive(f"robust.{key}", getattr(self, key)))
        if self.criterion not in ROBUST_CRITERIA:
            raise ConfigError(f"robust.criterion must be one of {list(ROBUST_CRITERIA)}, "
                              f"got {self.criterion!r}")
        p = self.model.n_params
        if self.prior_samples is not None:
            ps = np.asarray(self.prior_samples, dtype=float)
            if ps.ndim != 2 or ps.shape[1] != p or ps.shape[0] < 1 or not np.isfinite(ps).all():
                raise ConfigError(f"robust.prior_samples must be a finite (S, {p}) array, got "
                                  f"shape {ps.shape}")
            self.prior_samples = ps
            self.n_samples = ps.shape[0]
            self._draws = None
        else:
            self._draws = standard_draws(self.n_samples, p, self.seed)
        self.n_samples = int(self.n_samples)
        self._fn = robust_greedy_function(self.model, self.formation, noise_std=self.noise_std,
                                          ridge=self.ridge, n_samples=self.n_samples,
                                          criterion=self.criterion, smoothing=self.smoothing)
        self.reset()

    @property
    def function(self) -> ca.Function:
        """The ``robust_greedy_dopt`` CasADi function (built once)."""
        return self._fn

    def reset(self) -> None:
        """Forget the cached samples and past FIMs (called at the start of every mission)."""
        self._set = SampleSet(self.model, self.noise_std, draws=self._draws,
                              prior_samples=self.prior_samples, max_rel_std=self.max_rel_std)

    def samples(self, theta_hat, covariance) -> np.ndarray:
        """(S, p) parameter samples for an estimate and its covariance (or the prior samples)."""
        return self._set.samples(theta_hat, covariance)

    def objective(self, chi, heading: float, thetas, F_past, scale, t: float, wind=None
                  ) -> tuple[float, np.ndarray, np.ndarray]:
        """``(J, dJ/dchi, per-sample log dets)`` for samples ``thetas`` (S, p) and their unscaled
        past FIMs ``F_past`` (S, p, p)."""
        th = np.asarray(thetas, dtype=float)
        Fp = np.asarray(F_past, dtype=float)
        S, p = th.shape
        w = np.zeros(2) if wind is None else np.asarray(wind, dtype=float)
        J, g, lds = self._fn(np.asarray(chi, float), float(heading), th.T,
                             np.hstack(list(Fp)) if S > 1 else Fp[0], np.asarray(scale, float),
                             float(t), w)
        return float(J), np.asarray(g, dtype=float).reshape(2), np.asarray(lds).reshape(-1)

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """Eq. (6.6) on the robust criterion at the context's centre."""
        self._set.update(ctx)
        s = parameter_scale(self.model, ctx.theta_hat)
        J, g, lds = self.objective(ctx.centre, ctx.heading, self._set.thetas, self._set.F_past, s,
                                   ctx.t + self.Ts, ctx.wind_model)
        return ascent_decision(J, g, self.epsilon, self.v_sat, logdet_min=float(np.min(lds)),
                               logdet_mean=float(np.mean(lds)))
