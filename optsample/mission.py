"""The closed loop of Section 6.1, Fig. 6.1: sample, fit, plan, move, record.

A :class:`MissionRun` holds one mission (its settings, and its :class:`MissionState`) and takes one
sampling step per :meth:`~MissionRun.step`; :func:`mission` runs it to the end and returns the
frozen :class:`MissionLog`. Neither does file I/O or plotting. Step ``k`` (time
``t_k = t_start + k Ts``) is :meth:`~MissionRun.sense` then :meth:`~MissionRun.act`, each part a
small function of this module:

0. agents whose dropout time has come leave the fleet (:func:`drop_due`, checked in advance by
   :func:`check_dropouts`);
1. :func:`take_sample`: every agent samples the truth at its sensor point, with Gaussian noise or
   through a sensor model (:mod:`optsample.world.sensors`), and reads the wind there; the
   :class:`Belief` adds them and the Fisher information (6.2) of the readings that carry it;
2. :func:`fit_step`: on the schedule of :class:`FitPolicy` the leader fits the model to all
   samples so far (6.1), warm-started, and until the fit is *trusted* also from a global start
   (:func:`fit_once`). A solver's failure keeps the previous estimate and is logged;
3. :func:`plan_step`: the planner maps a :class:`PlanContext` to a :class:`PlanDecision`;
4. :func:`move_centre`: the virtual centre moves ``chi <- chi + Ts v``, projected so that the
   formation stays inside the region (the thesis keeps the previous position [18]; here each axis
   is tried alone first, so the formation slides along a wall instead of sticking);
5. :func:`move_fleet`: the consensus (4.1) + (4.8) + feedback linearisation (5.6) controller moves
   the unicycles over ``Ts`` towards the new reference;
6. the :class:`~optsample.recorder.MissionRecorder` records the step.

Planners follow the :class:`Planner` protocol (``name``, ``plan(ctx)``); a planner's ``reset()``,
if it has one, is called when a run is made. A planner reports a solver in its decision's ``info``
(keys ``solver_status``, ``n_iter``, ``fallback``, ``fallback_reason``); the log keeps them.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from optsample import estimation as est
from optsample.errors import ConfigError, SolverError
from optsample.estimation.fisher import fim_increment, logdet_scaled, noise_weights
from optsample.estimation.lag import lag_operator, lagged_fisher_information
from optsample.planning.protocol import PlanContext, PlanDecision, Planner
from optsample.recorder import FitRecord, MissionLog, MissionRecorder
from optsample.robots import CommunicationGraph, FleetState, FormationController
from optsample.world.field import Field, measure
from optsample.world.region import Region
from optsample.world.sensors import SensorBank, SensorModel

if TYPE_CHECKING:  # pragma: no cover
    from optsample.models import PlumeModel

__all__ = [
    "PlanContext", "PlanDecision", "Planner", "FitPolicy", "FitRecord", "MissionLog", "mission",
    "MissionRun", "MissionState", "region_contains", "Belief", "Sample", "take_sample", "fit_due",
    "fit_once", "fit_step", "plan_step", "move_centre", "move_fleet", "check_dropouts", "drop_due",
]


# ---- fitting policy and records --------------------------------------------------------------
@dataclass(frozen=True)
class FitPolicy:
    """When and how the leader fits (6.1).

    Parameters
    ----------
    every : int, the estimator period ``p`` in sampling steps (a fit after every p-th sample).
    min_samples : int, no fit before this many samples (a fit needs more samples than parameters).
    global_start : mapping or None. Keyword arguments of
        :func:`optsample.estimation.global_start` (``x_range``, ``y_range``, ``t0_range`` and its
        grid options). While the fit is not trusted, every fit also starts from the global start and
        the lower-cost successful fit is kept. None: warm starts only (the thesis's (6.1)).
    trust_rel_std : float. A fit is trusted once it succeeded and every parameter's Cramér–Rao
        standard deviation is below ``trust_rel_std`` times the parameter's scale
        (:func:`optsample.estimation.parameter_scale`). Once trusted, only warm starts are used:
        the estimate is then inside the basin of the local solver, and the global search would only
        cost time (and could jump to a noise-fitting local minimum). Trust is lost again when a fit
        fails or is no longer within the threshold.
    detect_sigma : float. No fit runs until some sample exceeds ``detect_sigma * noise_std``
        (0: fit from the first period on). Before the plume is seen the data are noise, and a fit
        (above all the global search, which costs seconds) can only fit the noise.
    global_every : int. While not trusted, the global search runs at the first fit after the
        plume is seen and then at every ``global_every``-th fit (warm starts in between).
    every_trusted : int or None. While the estimate is trusted, a fit after every
        ``every_trusted``-th sample (counted from the mission's start) and after the last one, so
        the final estimate uses every sample. None: ``every`` throughout (the thesis's (6.1)).
        See docs/performance.md.
    trust : :class:`~optsample.estimation.trust.TrustRule` or None. When given, it decides
        whether an accepted fit is trusted (docs/robust.md: the default ``"localised"`` rule asks
        for the source localised to the formation's size and a chi-square residual test), and
        ``trust_rel_std`` is not used; a rule without a ``length`` gets the formation's size from
        the mission. None: the relative-std rule with ``trust_rel_std``.
    warm_from_prior : bool. Before any fit has been accepted, the warm start is the a-priori
        value itself. True (the former schedule): a local fit from it at every fit, beside the
        global search's start in the search's rounds. False: no local fit from the a-priori
        value (the global search takes it as its reference for the parameters it does not
        search): the fits in between the global searches are skipped (the schedule's count goes
        on) and a search's round fits from the search's start alone (from the a-priori value
        only when the search itself fails). Such a local fit on a plume the a-priori value does
        not describe rarely converges and mostly runs out its iterations (docs/performance.md).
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
        if not (self.trust_rel_std > 0):
            raise ConfigError(f"fit.trust_rel_std must be > 0, got {self.trust_rel_std}")


# ---- the region ------------------------------------------------------------------------------
def region_contains(region: Any, xy: np.ndarray) -> np.ndarray:
    """(n,) bool: points (n, 2) m lie in the region's free space. ``region`` is a ``Region``
    (``contains``), an ``OccupancyGrid`` (``is_free``), or None (everything is inside)."""
    pts = np.atleast_2d(np.asarray(xy, dtype=float))
    if region is None:
        return np.ones(len(pts), dtype=bool)
    if hasattr(region, "contains"):
        return np.asarray(region.contains(pts), dtype=bool)
    if hasattr(region, "is_free"):
        return np.asarray(region.is_free(pts), dtype=bool)
    raise ConfigError(f"region must be a Region, an OccupancyGrid or None, got {type(region).__name__}")


# ---- the steps of Fig. 6.1, each a small function --------------------------------------------
@dataclass(frozen=True, eq=False)
class Sample:
    """One step's samples: ``q`` (n_a, 3) rows ``[x, y, t]``, ``y`` (n_a,) the readings the
    sensors reported (NaN for a dropout), ``wind`` (n_a, 2) m/s measured at the sensors.

    With a sensor model, its flags (n_a,) bool each (None: plain Gaussian noise, nothing flagged):
    ``dropped`` (no reading), ``censored`` (below the detection limit: ``y`` holds the limit or
    zero), ``saturated`` (at the saturation value) — what the robots know — and
    ``outlier_injected``, the simulator's truth that a gross error was added, which the robots
    cannot know: it goes to the log only, never to the belief or the estimator."""

    q: np.ndarray
    y: np.ndarray
    wind: np.ndarray
    dropped: np.ndarray | None = None
    censored: np.ndarray | None = None
    saturated: np.ndarray | None = None
    outlier_injected: np.ndarray | None = None
    agent: np.ndarray | None = None


def take_sample(field: Field, xy: np.ndarray, t: float, noise_std: float,
                rng: np.random.Generator, *, sensors: SensorBank | None = None,
                agents: np.ndarray | None = None) -> Sample:
    """Step 1: every agent samples the truth at its sensor point ``xy`` (n_a, 2) m at time ``t``
    s and reads the wind there. Without ``sensors``: Gaussian noise of std ``noise_std`` (the only
    use of ``rng``). With ``sensors`` (a :class:`~optsample.world.sensors.SensorBank`): the truth
    goes through its sensor model, drawing from ``rng``, the lag's state kept per agent
    (``agents`` (n_a,) the original indices of the rows); ``noise_std`` is then not used here."""
    n = len(xy)
    w = np.asarray(field.wind(xy, t), dtype=float).reshape(n, 2)
    q = np.empty((n, 3))
    q[:, :2] = xy
    q[:, 2] = t
    if sensors is None:
        c = measure(field, xy, t, noise_std, rng)
        return Sample(q=q, y=c, wind=w)
    clean = np.asarray(field.concentration(np.atleast_2d(np.asarray(xy, dtype=float)), t),
                       dtype=float).reshape(-1)
    r = sensors.read(clean, rng, t, agents)
    return Sample(q=q, y=np.array(r.values), wind=w, dropped=np.array(r.dropped),
                  censored=np.array(r.censored), saturated=np.array(r.saturated),
                  outlier_injected=np.array(r.outlier),
                  agent=np.arange(n) if agents is None else np.asarray(agents, dtype=int).copy())


@dataclass
class Belief:
    """What the leader knows, updated in place by the loop: the samples so far ``q`` (N, 3) and
    ``y`` (N,), the estimate ``theta_hat`` (p,) (the a-priori value until a fit is accepted), the
    latest accepted ``estimate``, ``trusted``, the FIM ``F`` (p, p) (6.2) of the samples at
    ``theta_hat``, the parameter ``scale`` (p,), the model's ``wind`` (2,) m/s, and the fit
    schedule's state (``detected``, ``n_untrusted_fits``).

    Readings of a sensor model (docs/sensors-and-baselines.md): ``y`` holds what the sensors
    reported, NaN for a dropout, with the masks ``dropped``, ``censored`` and ``saturated`` (N,).
    Dropouts enter no fit and no FIM. Censored readings carry no Fisher information at the
    estimate (the model predicts below the limit there) and are left out of ``F``; what a fit does
    with them is :meth:`fit_data`'s. ``detection_limit`` is the sensor's (-inf: none).

    The sensor's lag, modelled (``lag_tau`` > 0, :mod:`optsample.estimation.lag`): ``agent`` (N,)
    holds each row's agent (its index in the starting fleet; with the row's time, the lag's
    sequence), every fit gets the whole sequence with the lag operator, and ``F`` is the
    information of the lagged readings, ``(L J)^T W (L J)`` over the exact rows. ``lag_tau`` 0
    (default): the lag is not modelled and nothing of this is used.

    ``q``, ``y`` and the masks are read-only views of the first N rows of buffers that grow by
    doubling (appending a step's rows copies nothing else): a view handed out earlier keeps its
    rows."""

    theta_hat: np.ndarray
    theta_prior: np.ndarray
    scale: np.ndarray
    F: np.ndarray
    wind: np.ndarray
    q: np.ndarray
    y: np.ndarray
    estimate: Any = None
    trusted: bool = False
    detected: bool = False
    n_untrusted_fits: int = 0
    dropped: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    censored: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    detection_limit: float = -math.inf
    lag_tau: float = 0.0
    agent: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    _bufs: Any = field(default=None, repr=False)
    _sqrt_w: Any = field(default=None, repr=False)

    @classmethod
    def prior(cls, model: PlumeModel, theta0: np.ndarray, wind: np.ndarray, detected: bool) -> Belief:
        p = model.n_params
        return cls(theta_hat=theta0.copy(), theta_prior=theta0.copy(),
                   scale=np.asarray(est.parameter_scale(model, theta0), dtype=float),
                   F=np.zeros((p, p)), wind=np.asarray(wind, dtype=float).copy(),
                   q=np.zeros((0, 3)), y=np.zeros(0), detected=detected)

    def _append(self, sample: Sample, plain: bool) -> None:
        """The step's rows written after the first N of the buffers (grown by doubling), and the
        views ``q``, ``y``, ``dropped``, ``censored``, ``saturated`` moved on."""
        q, y = sample.q, sample.y
        n, m = len(self.y), len(y)
        old = (self.q, self.y, self.dropped, self.censored, self.saturated)
        if self._bufs is None or n + m > len(self._bufs[1]):
            cap = max(64, 2 * (n + m))
            bufs = (np.empty((cap, q.shape[1])), np.empty(cap), np.zeros(cap, dtype=bool),
                    np.zeros(cap, dtype=bool), np.zeros(cap, dtype=bool))
            for buf, arr in zip(bufs, old):
                buf[:n] = arr
            self._bufs = bufs
        bufs = self._bufs
        bufs[0][n:n + m] = q
        bufs[1][n:n + m] = y
        if not plain:  # the flag buffers start all False (np.zeros, grown by copying)
            for buf, flag in zip(bufs[2:], (sample.dropped, sample.censored, sample.saturated)):
                buf[n:n + m] = False if flag is None else np.asarray(flag, dtype=bool)
        views = tuple(b[:n + m] for b in bufs)
        for v in views:
            v.flags.writeable = False
        self.q, self.y, self.dropped, self.censored, self.saturated = views

    def add(self, sample: Sample, model: PlumeModel, noise_std: float, *, measured_wind: bool,
            detect_level: float) -> None:
        """Append a step's samples, take the measured wind (mean over the agents) when asked, add
        the information of the exact readings (neither dropped nor censored) to ``F`` and note
        whether the plume has been seen (an exact reading above ``detect_level``)."""
        n = len(sample.y)
        plain = sample.dropped is None and sample.censored is None and sample.saturated is None
        self._append(sample, plain)
        # no sensor model: every reading is exact; else this step's rows (the last n) that are
        exact = slice(None) if plain else ~(self.dropped[-n:] | self.censored[-n:])
        q_info, y_exact = sample.q[exact], sample.y[exact]
        if measured_wind:
            self.wind = sample.wind.mean(axis=0)
        if self.lag_tau > 0:  # the lagged readings' information, re-built over the sequence
            if sample.agent is None:
                raise ConfigError("a lag-aware belief needs each sample's agent (a sensor model's "
                                  "samples, take_sample with sensors)")
            self.agent = np.concatenate([self.agent, np.asarray(sample.agent, dtype=int)])
            self.F = self._lagged_fim(model, noise_std)
        else:
            m = len(q_info)
            if self._sqrt_w is None or self._sqrt_w[0] != (noise_std, m):
                self._sqrt_w = ((noise_std, m), np.sqrt(noise_weights(noise_std, m)))
            # fisher_information's numbers without its per-call checks (docs/performance.md)
            F = fim_increment(model, q_info, self.theta_hat, self._sqrt_w[1], self.wind) if m else None
            self.F = self.F + (F if F is not None else est.fisher_information(
                model, q_info, self.theta_hat, noise_std=noise_std, wind=self.wind))
        self.detected = self.detected or bool((y_exact > detect_level).any())

    def lag(self):
        """The lag operator of the rows so far (:func:`optsample.estimation.lag.lag_operator`),
        None when the lag is not modelled."""
        if not self.lag_tau > 0:
            return None
        return lag_operator(self.agent, self.q[:, -1], self.lag_tau)

    def _lagged_fim(self, model: PlumeModel, noise_std: float) -> np.ndarray:
        exact = self.exact
        if not exact.any():
            return np.zeros((model.n_params, model.n_params))
        return lagged_fisher_information(model, self.q, self.theta_hat, self.lag(), exact,
                                         noise_std=noise_std, wind=self.wind)

    @property
    def exact(self) -> np.ndarray:
        """(N,) bool: readings that are neither dropped nor censored."""
        return ~(self.dropped | self.censored)

    @property
    def n_exact(self) -> int:
        """Readings that are neither dropped nor censored."""
        return int(len(self.y) - np.count_nonzero(self.dropped | self.censored))

    def exact_data(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, y)`` of the exact readings (all of them without a sensor model's flags)."""
        if not (self.dropped.any() or self.censored.any()):
            return self.q, self.y
        keep = self.exact
        return self.q[keep], self.y[keep]

    def fit_data(self, fitter: Any) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(q, y, kwargs)`` for ``fitter.fit(q, y, theta0, **kwargs)``: dropouts skipped always.
        A fitter that takes censoring (one with a ``censored_mode``, such as
        :class:`~optsample.estimation.robust.RobustEstimator`) gets the censored readings at the
        detection limit with the ``censored`` and ``saturated`` masks (its ``censored_mode`` then
        drops them or keeps them as one-sided residuals); any other fitter gets the exact
        readings only (censored ones dropped, saturated ones at their reported value).

        With the lag modelled (``lag_tau`` > 0): every row, in order, with ``lag`` (the operator)
        in the kwargs; a row without a residual (a dropout; a censored reading for a fitter
        without censoring) has a NaN reading and still advances the lag."""
        lag = self.lag_tau > 0
        if not lag and not (self.dropped.any() or self.censored.any() or self.saturated.any()):
            return self.q, self.y, {}
        kw = {"lag": self.lag()} if lag else {}
        if not hasattr(fitter, "censored_mode"):
            if lag:
                return self.q, np.where(self.exact, self.y, np.nan), kw
            q, y = self.exact_data()
            return q, y, kw
        keep = np.ones(len(self.y), dtype=bool) if lag else ~self.dropped
        cen, sat = self.censored[keep], self.saturated[keep]
        y = np.where(cen, self.detection_limit, self.y[keep])
        if cen.any():
            kw["censored"] = cen
        if sat.any():
            kw["saturated"] = sat
        return self.q[keep], y, kw

    def accept(self, estimate, model: PlumeModel, noise_std: float) -> None:
        """The fit's estimate replaces ``theta_hat``; the FIM of every exact sample is re-evaluated
        at it."""
        self.estimate = estimate
        self.theta_hat = np.asarray(estimate.theta, dtype=float).copy()
        self.scale = np.asarray(est.parameter_scale(model, self.theta_hat), dtype=float)
        if self.lag_tau > 0:
            self.F = self._lagged_fim(model, noise_std)
            return
        self.F = est.fisher_information(model, self.exact_data()[0], self.theta_hat,
                                        noise_std=noise_std, wind=self.wind)

    def logdet(self) -> float:
        """log det of the scaled FIM (-inf if singular): ``logdet_spd(scale_fim(F, scale))``."""
        return logdet_scaled(self.F, self.scale)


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
    """Step 2: one fit of (6.1) from the warm start (the current estimate) and, while the fit is
    not trusted, at the schedule of ``policy.global_every`` also from a global start; the
    lower-cost admissible result wins.

    Only solver failures are caught: an attempt that returns ``success=False`` or raises
    :class:`~optsample.errors.SolverError` (also a global start that fails so) is logged in the
    record's message and status. A ConfigError or any other exception propagates: it is bad input
    or a bug, not a solver's failure. Does not change ``belief`` except for the schedule counter;
    returns (FitRecord, the winning Estimate or None).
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
        # An estimate whose covariance is infinite is one the data cannot identify (noise
        # fitted while the plume is out of sight): keep the previous estimate instead.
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
        # The search takes every parameter but (x0, y0, t0, C0) from its reference: the prior,
        # not the current estimate, which may sit in a degenerate basin (e.g. Dyy -> 0 after
        # a fit to the plume's edge) that the search is meant to escape.
        g = est.global_start(model, q, y, theta_ref=belief.theta_prior, wind=belief.wind,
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
    new_scale = np.asarray(est.parameter_scale(model, np.asarray(e.theta)), dtype=float)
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


def plan_step(planner: Planner, ctx: PlanContext) -> tuple[PlanDecision, np.ndarray, float]:
    """Step 3: the planner's decision, its velocity (2,) m/s checked, and the seconds it took.
    A non-finite or misshaped velocity is a planner bug: RuntimeError (nothing to fly)."""
    tic = time.perf_counter()
    decision = planner.plan(ctx)
    seconds = time.perf_counter() - tic
    v_cmd = np.asarray(decision.velocity, dtype=float).reshape(-1)
    if v_cmd.shape != (2,) or not np.isfinite(v_cmd).all():
        raise RuntimeError(f"planner {planner.name!r} returned velocity {decision.velocity!r}")
    return decision, v_cmd, seconds


def move_centre(controller: FormationController, region: Any, chi: np.ndarray,
                chi_new: np.ndarray, heading: float) -> tuple[np.ndarray, bool]:
    """Step 4, the projection of Sec. 6.1 on the virtual centre: accept ``chi_new`` when every
    agent's formation position about it is inside the region; else try moving along x only, then
    y only; else keep ``chi``. Returns (centre (2,) m, projected)."""
    if region is None:
        return chi_new, False
    rot = controller.formation.rotated_offsets(heading)  # positions(c) = c + rot
    box = getattr(region, "_box", None) if type(region) is Region else None
    if box is not None:
        lo_x, hi_x, lo_y, hi_y = controller.formation.rotated_extent(heading)
    for cand in (chi_new, np.array([chi_new[0], chi[1]]), np.array([chi[0], chi_new[1]])):
        if box is not None:
            # Region.contains's box test, without its per-call checks, on the extreme points:
            # rounding is monotone, so min_i fl(c + r_i) = fl(c + min_i r_i), and the box holds
            # every point c + r_i exactly when it holds those four sums
            cx, cy = float(cand[0]), float(cand[1])
            x0, x1, y0, y1 = cx + lo_x, cx + hi_x, cy + lo_y, cy + hi_y
            if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(y0)
                    and math.isfinite(y1)):
                region_contains(region, cand[None, :] + rot)  # its error message
            inside = x0 >= box[0] and x1 < box[2] and y0 >= box[1] and y1 < box[3]
        else:
            inside = region_contains(region, cand[None, :] + rot).all()
        if inside:
            return cand, bool(cand is not chi_new)
    return chi.copy(), True


def move_fleet(controller: FormationController, fleet: FleetState, chi: np.ndarray,
               v_applied: np.ndarray, heading: float, Ts: float, substeps: int):
    """Step 5: the consensus (4.1) + extended consensus (4.8) + feedback linearisation (5.6)
    controller moves the unicycles over ``Ts`` s in ``substeps`` control periods while the
    reference moves from ``chi`` at ``v_applied`` (2,) m/s. Returns (FleetState, PeriodInfo,
    saturated (n_a,) bool in any period)."""
    # the substeps of controller.step in one call; info is a PeriodInfo (the last period's v,
    # omega, tracking error)
    fleet, info = controller.advance(fleet, chi, v_applied, heading, Ts / substeps, substeps)
    return fleet, info, info.saturated


def check_dropouts(dropouts, graph: CommunicationGraph, *, name: str = "dropouts"
                   ) -> list[tuple[int, float]]:
    """The dropouts ``[(agent, t_s), ...]`` sorted by time, checked against the graph.

    An agent drops out before the first sample at or after ``t_s``; indices are those of the fleet
    at the start. Whether the formation can carry on is known in advance (the graph and the list
    are given), so it is checked here, before the mission: after every drop, every remaining agent
    must still have a directed path from a leader (a spanning tree rooted at a leader, which the
    consensus (4.1) needs to converge to the reference). Raises ConfigError otherwise, naming the
    agents cut off; ``name`` is the field named in the messages.
    """
    if dropouts is None:
        return []
    n = graph.n_agents
    if isinstance(dropouts, (str, bytes)) or not hasattr(dropouts, "__iter__"):
        raise ConfigError(f"{name} must be a list of [agent, t_s] pairs, got {dropouts!r}")
    out: list[tuple[int, float]] = []
    for i, d in enumerate(dropouts):
        try:
            agent, t_drop = d
        except (TypeError, ValueError):
            raise ConfigError(f"{name}[{i}] must be a pair [agent, t_s], got {d!r}") from None
        if not (isinstance(agent, int | np.integer) and not isinstance(agent, bool)
                and 0 <= agent < n):
            raise ConfigError(f"{name}[{i}]: agent must be an integer in [0, {n - 1}], got {agent!r}")
        if not (isinstance(t_drop, int | float | np.number) and not isinstance(t_drop, bool)
                and np.isfinite(t_drop)):
            raise ConfigError(f"{name}[{i}]: t_s must be a finite time in s, got {t_drop!r}")
        out.append((int(agent), float(t_drop)))
    agents = [a for a, _ in out]
    if len(set(agents)) != len(agents):
        raise ConfigError(f"{name}: each agent may drop out once, got agents {agents}")
    out.sort(key=lambda d: d[1])
    adj, lead = graph.adjacency, graph.leaders
    alive = np.arange(n)
    for agent, t_drop in out:
        alive = alive[alive != agent]
        if alive.size == 0:
            raise ConfigError(f"{name}: agent {agent} at t = {t_drop:g} s would be the last to "
                              f"drop out; expected at least one agent to remain")
        left = CommunicationGraph(adj[np.ix_(alive, alive)], lead[alive])
        bad = left.unreachable()
        if bad.size:
            raise ConfigError(
                f"{name}: after agent {agent} drops out at t = {t_drop:g} s, agents "
                f"{alive[bad].tolist()} have no directed path from a leader (leaders left: "
                f"{alive[left.leaders].tolist()}); expected the remaining graph to keep a spanning "
                f"tree rooted at a leader, so that the formation can carry on")
    return out


def drop_due(dropouts: list[tuple[int, float]], t: float, agents: np.ndarray,
             controller: FormationController, fleet: FleetState
             ) -> tuple[list[int], FormationController, FleetState, np.ndarray]:
    """The agents whose dropout time has come at ``t`` leave (``controller.drop_agent``); the
    rest keep their offsets, gains and estimates. ``agents`` (n_a,) are the original indices of
    the fleet's rows. Returns (dropped agents, controller, fleet, agents); ``dropouts`` loses the
    applied entries."""
    dropped = []
    while dropouts and dropouts[0][1] <= t:
        agent, _ = dropouts.pop(0)
        row = int(np.flatnonzero(agents == agent)[0])
        controller, fleet = controller.drop_agent(fleet, row)
        agents = np.delete(agents, row)
        dropped.append(agent)
    return dropped, controller, fleet, agents


def _frozen(a, dtype=float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


def _rel_std_ok(cov: np.ndarray, s: np.ndarray, threshold: float) -> bool:
    d = np.diag(cov)
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        return False
    return bool(np.all(np.sqrt(d) < threshold * s))


# ---- the loop, as a stepper ------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Sensed:
    """What :meth:`MissionRun.sense` found at one step, for :meth:`MissionRun.act`: the time
    ``t`` s, the sensor points ``xy`` (n_a, 2) m, the :class:`Sample`, the seconds the fit took
    and the log det of the scaled FIM after it."""

    t: float
    xy: np.ndarray
    sample: Sample
    fit_time_s: float
    logdet_fim: float


@dataclass(eq=False)
class MissionState:
    """Everything of a mission that changes from step to step but the planner's own state and
    the controller (which a dropout replaces, see :attr:`MissionRun.controller`).

    ``k`` the next step; ``chi`` (2,) m the virtual centre; ``fleet`` the unicycles; ``agents``
    (n_a,) the original indices of the fleet's rows; ``pending`` the dropouts still to come;
    ``belief``; ``recorder``; ``rng`` (the caller's Generator, drawn in place); ``sensors`` the
    sensor bank (None: Gaussian noise); ``sensed`` step ``k``'s :class:`Sensed` between
    :meth:`MissionRun.sense` and :meth:`MissionRun.act` (None otherwise). A deep copy of it (with
    one of the planner) is a snapshot a run can go on from (``run.state = copy``)."""

    k: int
    chi: np.ndarray
    fleet: FleetState
    agents: np.ndarray
    pending: list
    belief: Belief
    recorder: MissionRecorder
    rng: np.random.Generator
    sensors: SensorBank | None
    sensed: Sensed | None = None


def _checked_fit(fit: FitPolicy | None, controller: FormationController) -> FitPolicy:
    """The fit policy (defaults when None), a trust rule without a length given the formation's
    size (the largest distance between agents)."""
    fit = fit or FitPolicy()
    if fit.trust is not None and getattr(fit.trust, "length", 0.0) is None:
        off = np.asarray(controller.formation.offsets, dtype=float)
        size = float(np.max(np.linalg.norm(off[:, None, :] - off[None, :, :], axis=-1)))
        fit = replace(fit, trust=replace(fit.trust, length=size))
    return fit


def _checked_arguments(noise_std: float, Ts: float, n_steps: int, substeps: int, start,
                       controller: FormationController, region: Any, heading: float, wind: Any
                       ) -> tuple[np.ndarray, bool, np.ndarray]:
    """The numbers, the start and the wind of a run checked: (start (2,) m, the wind is
    measured, the model's wind (2,) m/s: zero when measured or None)."""
    if not (np.isfinite(noise_std) and noise_std > 0):
        raise ConfigError(f"noise_std must be > 0, got {noise_std}")
    if not (np.isfinite(Ts) and Ts > 0):
        raise ConfigError(f"Ts must be > 0, got {Ts}")
    if int(n_steps) != n_steps or n_steps < 1:
        raise ConfigError(f"n_steps must be an integer >= 1, got {n_steps}")
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError(f"substeps must be an integer >= 1, got {substeps}")
    chi = np.asarray(start, dtype=float).reshape(-1)
    if chi.shape != (2,) or not np.isfinite(chi).all():
        raise ConfigError(f"start must be a finite (2,) position, got {start!r}")
    if region is not None and not region_contains(
            region, controller.formation.positions(chi, heading)).all():
        raise ConfigError(f"start {chi.tolist()} puts the formation outside the region")
    measured = isinstance(wind, str)
    if measured and wind != "measured":
        raise ConfigError(f"wind must be a (2,) array, 'measured' or None, got {wind!r}")
    wind_model = np.zeros(2) if (wind is None or measured) else np.asarray(wind, float)
    if wind_model.shape != (2,) or not np.isfinite(wind_model).all():
        raise ConfigError(f"wind must be a finite (2,) array, got {wind!r}")
    return chi, measured, wind_model


class MissionRun:
    """One mission of Section 6.1 / Fig. 6.1, one :meth:`step` per sampling step (the shape of
    do-mpc's ``make_step``): :meth:`sense` (dropouts, sample, fit) then :meth:`act` (plan, move,
    record). The settings are the run's attributes, what changes is in :attr:`state` (a
    :class:`MissionState`); :meth:`log` gives the :class:`MissionLog`. :func:`mission` is the
    plain loop ``while not run.done: run.step()``.

    Parameters
    ----------
    field : the truth (``concentration(xy, t)``, ``wind(xy, t)``). In Problem 1 it is
        :class:`~optsample.world.analytic.ImpulsePlumeField`, the same form as the model — the
        thesis's deliberate "inverse crime"; the caller decides.
    model : the plume model the leader fits, e.g. ``plume_model("advection-diffusion-2d")``.
    planner : a :class:`Planner`; its velocity is the virtual centre's ``qdot_d`` (6.6). Its
        ``reset()``, if it has one, is called here (warm starts must not leak between missions).
    controller : the formation controller (Chapters 4, 5); its formation gives the agents.
    start : (2,) initial virtual-centre position in m; the fleet starts exactly in formation.
    theta0 : (p,) array or dict, the a-priori estimate (Table 7.1) and the first warm start.
    noise_std : measurement noise standard deviation (concentration units), > 0: the noise of the
        plain Gaussian sensor, and with ``sensor`` given the noise level the belief assumes (its
        FIM (6.2) and detection level).
    Ts : sampling time in s, > 0.
    n_steps : number of sampling steps (each agent takes one sample per step), >= 1.
    rng : numpy Generator for the measurement noise (and the sensor model's draws).
    estimator : an :class:`optsample.estimation.Estimator` built once by the caller (shared
        by many missions), or None to build one for ``model`` and ``noise_std``. Anything with
        ``fit(q, y, theta0) -> Estimate`` will do; with ``wind="measured"`` it must also have a
        ``wind`` attribute (the loop fits through a copy carrying the measured wind).
    fit : :class:`FitPolicy` (defaults: p = 10, warm starts only).
    wind : (2,) known wind for the model in m/s; ``"measured"`` to use the mean wind measured at
        the agents over the latest step; None for zero wind.
    region : ``Region``, ``OccupancyGrid`` or None. The centre is projected so that the formation's
        positions stay in it; the start must be inside it.
    heading : virtual-centre heading in rad, held fixed: the formation keeps its orientation, so the
        agents do not have to re-arrange each time the gradient turns.
    t_start : time of the first sample in s.
    substeps : controller steps per sampling step (control period ``Ts / substeps``). The
        feedback (4.8)/(5.6) is held constant over a control period, so the period must be short
        beside ``1 / alpha`` and the turning time, or the discrete loop oscillates.
    dropouts : sequence of ``(agent, t_s)`` or None. Agent ``agent`` (index in the starting fleet)
        drops out before the first sample at or after ``t_s`` s: it no longer samples and its
        communication edges go; the others keep their offsets and carry on
        (:meth:`~optsample.robots.FormationController.drop_agent`). Checked before the first step
        (:func:`check_dropouts`): a drop that leaves an agent without a directed path from a leader
        is a ConfigError. Planners keep planning with the formation they were built with.
    sensor : :class:`~optsample.world.sensors.SensorModel` or None. None: additive Gaussian noise
        of std ``noise_std`` (the thesis's sensor). Otherwise every agent's readings go through
        it (its own ``noise_std`` is the truth's noise), seeded by ``rng``, each agent's lag state
        kept from step to step (:class:`~optsample.world.sensors.SensorBank`). Dropouts (NaN) are
        skipped by every fit; censored readings are dropped by a plain estimator and handed, at
        the detection limit with their masks, to one that takes censoring (``censored_mode``:
        :class:`~optsample.estimation.robust.RobustEstimator`); see :meth:`Belief.fit_data` and
        docs/sensors-and-baselines.md. The log records each reading and its flags.
    model_lag : bool. True (with a ``sensor`` that has a lag): the belief models the lag — every
        fit predicts the lagged reading along each agent's sequence and the FIM is that of the
        lagged readings (:mod:`optsample.estimation.lag`); the fitter must take ``lag=`` (the
        Estimator and the RobustEstimator do). False (default): the lag is not modelled.

    Raises
    ------
    ConfigError on bad arguments (a start outside the region, Ts <= 0, n_steps < 1, a dropout that
    cuts the graph, ``wind="measured"`` with an estimator without ``wind``, ...), also (from
    :meth:`step`) when an estimator or global start raises it. A solver's failure
    (``success=False`` or :class:`~optsample.errors.SolverError`) does not raise: the fit is
    logged and the previous estimate kept. Any other exception from the estimator or the planner
    propagates.
    """

    def __init__(self, *, field: Field, model: PlumeModel, planner: Planner,
                 controller: FormationController, start, theta0, noise_std: float, Ts: float,
                 n_steps: int, rng: np.random.Generator, estimator: Any = None,
                 fit: FitPolicy | None = None, wind: Any = None, region: Any = None,
                 heading: float = 0.0, t_start: float = 0.0, substeps: int = 10, dropouts=None,
                 sensor: SensorModel | None = None, model_lag: bool = False) -> None:
        self._wall0 = time.perf_counter()
        self.fit = _checked_fit(fit, controller)
        self.theta0 = model.check_theta(theta0, name="theta0")
        self.heading = float(heading)
        chi, self.measured_wind, wind_model = _checked_arguments(
            noise_std, Ts, n_steps, substeps, start, controller, region, self.heading, wind)
        if estimator is None:
            estimator = est.Estimator(model, wind=wind_model, noise_std=noise_std)
        if self.measured_wind and not hasattr(estimator, "wind"):
            raise ConfigError(f"wind='measured' needs an estimator with a 'wind' attribute (such as "
                              f"optsample.estimation.Estimator), got {type(estimator).__name__}")
        if sensor is not None and not isinstance(sensor, SensorModel):
            raise ConfigError(f"sensor must be an optsample.world.sensors.SensorModel or None, got "
                              f"{type(sensor).__name__}")
        pending = check_dropouts(dropouts, controller.graph)
        if hasattr(planner, "reset"):
            planner.reset()
        self.field, self.model, self.planner, self.controller = field, model, planner, controller
        self.estimator, self.region = estimator, region
        self.noise_std, self.Ts, self.n_steps = noise_std, Ts, int(n_steps)
        self.t_start, self.substeps = t_start, int(substeps)
        belief = Belief.prior(model, self.theta0, wind_model, detected=self.fit.detect_sigma == 0)
        if sensor is not None:
            belief.detection_limit = sensor.detection_limit
            if model_lag:
                belief.lag_tau = sensor.lag_tau
        self.state = MissionState(
            k=0, chi=chi, fleet=controller.initial_state(chi, self.heading, t_start),
            agents=np.arange(controller.n_agents), pending=pending, belief=belief,
            recorder=MissionRecorder(controller.n_agents), rng=rng,
            sensors=None if sensor is None else SensorBank(sensor, controller.n_agents))

    @property
    def done(self) -> bool:
        """Every step has been taken."""
        return self.state.k >= self.n_steps

    def step(self) -> None:
        """One sampling step: :meth:`sense` (unless it has run for this step) and :meth:`act`."""
        if self.state.sensed is None:
            self.sense()
        self.act()

    def sense(self) -> None:
        """The first half of step ``k``: the agents whose dropout time has come leave, the fleet's
        state is recorded, every agent samples (step 1), the belief adds the samples, the leader
        fits when due (step 2) and the log det of the scaled FIM is taken; ``state.sensed`` holds
        the result for :meth:`act`."""
        s, rec = self.state, self.state.recorder
        if s.sensed is not None or self.done:
            raise RuntimeError(f"sense() at step {s.k}: the step is sensed already or the mission "
                               f"is over; expected act()")
        t = self.t_start + s.k * self.Ts
        if s.pending:
            dropped, self.controller, s.fleet, s.agents = drop_due(
                s.pending, t, s.agents, self.controller, s.fleet)
            for agent in dropped:
                rec.dropout(agent, s.k)
        xy = self.controller.sensor_positions(s.fleet)
        rec.state(t, s.fleet.poses, s.fleet.vc_estimates, xy, s.chi, s.agents)
        sample = take_sample(self.field, xy, t, self.noise_std, s.rng, sensors=s.sensors,
                             agents=s.agents)
        rec.sensor(sample)
        s.belief.add(sample, self.model, self.noise_std, measured_wind=self.measured_wind,
                     detect_level=self.fit.detect_sigma * self.noise_std)
        t_fit = fit_step(self.model, self.estimator, self.fit, s.belief, rec, step=s.k, t=t,
                         noise_std=self.noise_std, measured_wind=self.measured_wind,
                         n_steps=self.n_steps)
        s.sensed = Sensed(t=t, xy=xy, sample=sample, fit_time_s=t_fit,
                          logdet_fim=s.belief.logdet())

    def act(self) -> None:
        """The second half of step ``k``: the planner decides (step 3), the centre moves,
        projected into the region (step 4), the formation follows (step 5) and the step is
        recorded (step 6); then ``k`` moves on."""
        s, b, now = self.state, self.state.belief, self.state.sensed
        if now is None:
            raise RuntimeError(f"act() at step {s.k} before sense()")
        ctx = PlanContext(
            t=now.t, step=s.k, centre=s.chi.copy(), heading=self.heading, fleet=s.fleet,
            sensor_xy=now.xy, q=b.q, y=b.y, theta_hat=b.theta_hat.copy(), estimate=b.estimate,
            fim=b.F.copy(), wind_at_agents=now.sample.wind,
            concentration_at_agents=now.sample.y, region=self.region, trusted=b.trusted,
            logdet_fim=now.logdet_fim, wind_model=b.wind.copy())
        decision, v_cmd, t_plan = plan_step(self.planner, ctx)
        chi_next, projected = move_centre(self.controller, self.region, s.chi,
                                          s.chi + self.Ts * v_cmd, self.heading)
        v_applied = (chi_next - s.chi) / self.Ts
        s.fleet, info, sat = move_fleet(self.controller, s.fleet, s.chi, v_applied, self.heading,
                                        self.Ts, self.substeps)
        s.recorder.step(
            agents=s.agents, wind=now.sample.wind, theta_hat=b.theta_hat,
            logdet_fim=now.logdet_fim, trusted=b.trusted, fit_time_s=now.fit_time_s,
            decision=decision, plan_time_s=t_plan, velocity=v_cmd, velocity_applied=v_applied,
            projected=projected, v=info.v, omega=info.omega, saturated=sat,
            tracking_error=info.tracking_error)
        s.chi, s.k, s.sensed = chi_next, s.k + 1, None

    def log(self) -> MissionLog:
        """The frozen log of the finished mission (the final state recorded here)."""
        s = self.state
        if not self.done or s.sensed is not None:
            raise RuntimeError(f"log() after {s.k} of {self.n_steps} steps; expected a finished "
                               f"mission")
        s.recorder.state(self.t_start + self.n_steps * self.Ts, s.fleet.poses,
                         s.fleet.vc_estimates, self.controller.sensor_positions(s.fleet), s.chi,
                         s.agents)
        return s.recorder.finish(
            param_names=self.model.param_names,
            planner=str(getattr(self.planner, "name", type(self.planner).__name__)),
            heading=self.heading, q=s.belief.q, y=s.belief.y, theta0=self.theta0,
            wall_time_s=time.perf_counter() - self._wall0, final_estimate=s.belief.estimate)


def mission(*, field: Field, model: PlumeModel, planner: Planner,
            controller: FormationController, start, theta0, noise_std: float, Ts: float,
            n_steps: int, rng: np.random.Generator, estimator: Any = None,
            fit: FitPolicy | None = None, wind: Any = None, region: Any = None,
            heading: float = 0.0, t_start: float = 0.0, substeps: int = 10, dropouts=None,
            sensor: SensorModel | None = None, model_lag: bool = False) -> MissionLog:
    """Run the closed loop of Section 6.1 / Fig. 6.1 for ``n_steps`` sampling steps and return its
    frozen :class:`MissionLog`. The parameters and errors are :class:`MissionRun`'s."""
    run = MissionRun(field=field, model=model, planner=planner, controller=controller,
                     start=start, theta0=theta0, noise_std=noise_std, Ts=Ts, n_steps=n_steps,
                     rng=rng, estimator=estimator, fit=fit, wind=wind, region=region,
                     heading=heading, t_start=t_start, substeps=substeps, dropouts=dropouts,
                     sensor=sensor, model_lag=model_lag)
    while not run.done:
        run.step()
    return run.log()
