"""Step 2 of the loop (Section 6.1): when the leader fits (6.1), from which starts, and whether the
result is kept and trusted: :class:`FitPolicy`, :func:`fit_due`, :func:`fit_once`, :func:`fit_step`.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError, SolverError
from optsample.estimation import global_start, parameter_scale
from optsample.estimation.belief import Belief
from optsample.recorder import FitRecord, MissionRecorder, _frozen

if TYPE_CHECKING:  # pragma: no cover
    from optsample.models import PlumeModel

__all__ = ["FitPolicy", "fit_due", "fit_once", "fit_step"]


@dataclass(frozen=True)
class FitPolicy:
    """When and how the leader fits (6.1); the reasons are in docs/mission.md.

    Parameters
    ----------
    every : int, the estimator period ``p`` in sampling steps (a fit after every p-th sample).
    min_samples : int, no fit before this many exact readings.
    global_start : mapping or None. Keyword arguments of
        :func:`optsample.estimation.global_start` (``x_range``, ``y_range``, ``t0_range``, grid
        options). While not trusted, fits also start from it; the lower-cost fit is kept. None:
        warm starts only (the thesis's (6.1)).
    trust_rel_std : float. A fit is trusted once it succeeded and every parameter's Cramér–Rao
        std is below ``trust_rel_std`` times its scale
        (:func:`optsample.estimation.parameter_scale`); once trusted, warm starts only.
    detect_sigma : float. No fit until some sample exceeds ``detect_sigma * noise_std`` (0: fit
        from the first period on).
    global_every : int. While not trusted, the global search runs at the first fit after the
        plume is seen and then at every ``global_every``-th fit.
    every_trusted : int or None. While trusted, a fit after every ``every_trusted``-th sample and
        after the last one. None: ``every`` throughout (the thesis's (6.1)).
    trust : :class:`~optsample.estimation.trust.TrustRule` or None (the relative-std rule). A
        rule without a ``length`` gets the formation's size.
    warm_from_prior : bool. False: before a fit is accepted, no local fit from the a-priori
        value (the fits between global searches are skipped).
    """

    every: int = 10
    min_samples: int = 8
    global_start: Mapping[str, Any] | None = None
    trust_rel_std: float = 0.1
    detect_sigma: float = 0.0
    global_every: int = 1
    every_trusted: int | None = None
    trust: Any = None
    warm_from_prior: bool = True

    def __post_init__(self) -> None:
        for key in ("every", "min_samples", "global_every", "every_trusted"):
            value = getattr(self, key)
            if not (value is None and key == "every_trusted") and (int(value) != value or value < 1):
                raise ConfigError(f"fit.{key} must be an integer >= 1, got {value}")
        if not (self.detect_sigma >= 0):
            raise ConfigError(f"fit.detect_sigma must be >= 0, got {self.detect_sigma}")
        positive("fit.trust_rel_std", self.trust_rel_std, allow_inf=True)


def fit_due(policy: FitPolicy, belief: Belief, step: int, n_steps: int | None = None) -> bool:
    """Step 2's schedule (6.1): after every ``policy.every``-th sample, once the plume has been
    seen and there are ``policy.min_samples`` samples; while trusted, with
    ``policy.every_trusted`` set, after every ``every_trusted``-th sample and the last one (step
    ``n_steps - 1``). Samples are counted as exact readings (neither dropped nor censored)."""
    every_trusted = policy.every_trusted if belief.trusted else None
    if every_trusted:
        due = (step + 1) % every_trusted == 0 or (n_steps is not None and step == n_steps - 1)
    else:
        due = (step + 1) % policy.every == 0
    return belief.detected and due and belief.n_exact >= policy.min_samples


def _fitter_for(estimator: Any, wind: np.ndarray, measured_wind: bool) -> Any:
    """The estimator to fit with: with the measured wind, a shallow copy carrying the new wind
    (the wind is an input of the Estimator's graphs, so the copy reuses them)."""
    if not measured_wind:
        return estimator
    fitter = copy.copy(estimator)
    fitter.wind = np.asarray(wind, dtype=float).copy()
    return fitter


def fit_once(model: PlumeModel, estimator: Any, policy: FitPolicy, belief: Belief, *, step: int,
             t: float, noise_std: float, measured_wind: bool) -> tuple[FitRecord, Any]:
    """Step 2: one fit of (6.1) from the warm start and, on the global search's schedule, from a
    global start; the lower-cost admissible result wins. Returns (FitRecord, the winning Estimate
    or None); changes ``belief`` only in its schedule counter.

    A solver's failure (``success=False`` or :class:`~optsample.errors.SolverError`) is logged in
    the record; any other exception propagates.
    """
    messages: list[str] = []
    starts, errors = _starts(model, policy, belief, noise_std, messages)
    rejected = False
    fitter = _fitter_for(estimator, belief.wind, measured_wind)
    q, y, fit_kw = belief.fit_data(fitter)
    n_fit = len(y) if "lag" not in fit_kw else int(np.count_nonzero(np.isfinite(y)))
    attempts = []
    for label, theta_start in starts:
        try:
            e = fitter.fit(q, y, theta_start, **fit_kw)
        except SolverError as exc:
            errors = True
            messages.append(f"{label}: {type(exc).__name__}: {exc}")
            continue
        # an infinite covariance: the data cannot identify the estimate (docs/mission.md)
        ok = (bool(e.success) and model.is_admissible(np.asarray(e.theta))
              and bool(np.all(np.isfinite(np.asarray(e.covariance)))))
        if e.success and not ok:
            rejected = True
        messages.append(f"{label}: {e.message}" if ok or not e.success
                        else f"{label}: {e.message} (rejected: not identifiable)")
        if ok:
            attempts.append((float(e.cost), label, e))
    p = model.n_params
    if not attempts:
        status = "rejected" if rejected else ("error" if errors else "failed")
        return FitRecord(step=step, t=t, n_samples=n_fit, theta=_frozen(np.full(p, np.nan)),
                         covariance=_frozen(np.full((p, p), np.nan)), success=False,
                         accepted=False, trusted=False, message="; ".join(messages), start="",
                         n_iter=0, cost=math.nan, wall_time_s=0.0, status=status), None
    attempts.sort(key=lambda a: a[0])
    cost, label, e = attempts[0]
    cov = np.asarray(e.covariance, dtype=float)
    trusted = _trusted(policy, model, e, cov, cost, messages)
    return FitRecord(step=step, t=t, n_samples=n_fit, theta=_frozen(e.theta),
                     covariance=_frozen(cov), success=True, accepted=True, trusted=trusted,
                     message="; ".join(messages), start=label, n_iter=int(e.n_iter), cost=cost,
                     wall_time_s=0.0, status="accepted"), e


def _starts(model: PlumeModel, policy: FitPolicy, belief: Belief, noise_std: float,
            messages: list[str]) -> tuple[list[tuple[str, np.ndarray]], bool]:
    """The starts of :func:`fit_once` (``[(label, theta (p,))]``: the warm start and, on the
    global search's schedule, its start) and whether the search failed (its message appended to
    ``messages``). Counts the fit in the belief's schedule."""
    use_global = (not belief.trusted) and belief.n_untrusted_fits % policy.global_every == 0
    belief.n_untrusted_fits = 0 if belief.trusted else belief.n_untrusted_fits + 1
    starts = [("warm", belief.theta_hat)]
    if policy.global_start is None or not use_global:
        return starts, False
    q, y = belief.exact_data()  # dropouts and censored readings: no global search on them
    try:
        # the prior as reference, not the estimate (which may sit in a degenerate basin)
        g = global_start(model, q, y, theta_ref=belief.theta_prior, wind=belief.wind,
                         noise_std=noise_std, **dict(policy.global_start))
    except SolverError as exc:
        messages.append(f"global start failed: {exc}")
        return starts, True
    starts.append(("global", np.asarray(g, dtype=float)))
    if not policy.warm_from_prior and belief.estimate is None:
        del starts[0]  # no estimate yet: the search's start only (see FitPolicy)
    return starts, False


def _trusted(policy: FitPolicy, model: PlumeModel, e: Any, cov: np.ndarray, cost: float,
             messages: list[str]) -> bool:
    """Whether the accepted estimate ``e`` (covariance ``cov`` (p, p)) is trusted, by the
    policy's rule (:class:`FitPolicy`); a rule's reason not to is appended to ``messages``."""
    new_scale = np.asarray(parameter_scale(model, np.asarray(e.theta)), dtype=float)
    if policy.trust is None:
        return _rel_std_ok(cov, new_scale, policy.trust_rel_std)
    decision = policy.trust.decide(param_names=model.param_names, theta=np.asarray(e.theta),
                                   covariance=cov, scale=new_scale, cost=cost,
                                   n_samples=int(e.n_samples))
    if not decision.trusted:
        messages.append(f"not trusted: {decision.reason}")
    return decision.trusted


def fit_step(model: PlumeModel, estimator: Any, policy: FitPolicy, belief: Belief, rec: MissionRecorder,
             *, step: int, t: float, noise_std: float, measured_wind: bool,
             n_steps: int | None = None) -> float:
    """Step 2 on its schedule: when a fit is due, :func:`fit_once`, record it, and update the
    belief (a failed fit keeps the previous estimate; trust follows the fit). Returns the seconds
    spent (0 when no fit was due)."""
    if not fit_due(policy, belief, step, n_steps):
        return 0.0
    if (not policy.warm_from_prior and belief.estimate is None and policy.global_start is not None
            and belief.n_untrusted_fits % policy.global_every != 0):
        belief.n_untrusted_fits += 1  # a round with the a-priori warm start only: skipped
        return 0.0
    tic = time.perf_counter()
    record, estimate = fit_once(model, estimator, policy, belief, step=step, t=t,
                                noise_std=noise_std, measured_wind=measured_wind)
    seconds = time.perf_counter() - tic
    rec.fit(replace(record, wall_time_s=float(seconds)))
    if record.accepted:
        belief.accept(estimate, model, noise_std)
    belief.trusted = record.trusted
    return seconds


def _rel_std_ok(cov: np.ndarray, s: np.ndarray, threshold: float) -> bool:
    d = np.diag(cov)
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        return False
    return bool(np.all(np.sqrt(d) < threshold * s))
