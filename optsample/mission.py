"""The closed loop of DESIGN.md: sample, fit, plan, move (Section 6.1, Fig. 6.1).

One function, :func:`mission`, runs it and returns a frozen :class:`MissionLog`; it does no file I/O
and no plotting. Per step ``k`` (time ``t_k = t_start + k Ts``):

1. every agent samples the truth field at its sensor point with noise
   (:func:`optsample.world.field.measure`, explicit ``rng``) and reads the wind there;
2. every ``p``-th sample (``fit.every``) the leader fits the model to all samples so far (6.1),
   warm-started from the last estimate; until a fit is *trusted* (see :class:`FitPolicy`) it also
   fits from a global start and keeps the better of the two. A failed fit keeps the previous
   estimate and is logged;
3. the planner maps a :class:`PlanContext` to a :class:`PlanDecision` (the virtual-centre velocity);
4. the virtual centre moves ``chi <- chi + Ts v``, projected so that the formation stays inside the
   region (the thesis keeps the previous position when the new one leaves the region [18]; here
   each axis is tried separately first, so the formation slides along a wall instead of sticking);
5. the consensus (4.1) + extended consensus (4.8) + feedback linearisation (5.6) controller moves the
   unicycles over ``Ts`` towards the new reference.

Planners follow the :class:`Planner` protocol: an attribute ``name`` and ``plan(ctx)``. A planner
with a ``reset()`` method has it called once at the start of every mission (for warm starts that
must not leak from one mission into the next).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from optsample import estimation as est
from optsample.errors import ConfigError
from optsample.robots import FleetState, FormationController
from optsample.world.field import Field, measure

if TYPE_CHECKING:  # pragma: no cover
    from optsample.estimation import Estimate
    from optsample.models import PlumeModel

__all__ = [
    "PlanContext",
    "PlanDecision",
    "Planner",
    "FitPolicy",
    "FitRecord",
    "MissionLog",
    "mission",
    "region_contains",
]


# ----------------------------------------------------------------------------------------------
# planner interface
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PlanContext:
    """What a planner sees at one planning step.

    Attributes
    ----------
    t : float, s, time of the step.
    step : int, index of the step (0-based).
    centre : (2,) virtual-centre reference position ``chi`` in m.
    heading : float, virtual-centre reference heading in rad.
    fleet : FleetState of the unicycles at ``t``.
    sensor_xy : (n_agents, 2) sensor positions in m at ``t``.
    q : (n, 3) all samples so far, rows ``[x, y, t]`` (m, m, s) — (3.10).
    y : (n,) measured concentrations of those samples.
    theta_hat : (p,) current estimate (the a-priori value before the first accepted fit) — (3.9).
    estimate : Estimate or None, the latest accepted fit.
    fim : (p, p) Fisher information (6.2) of the samples so far at ``theta_hat``, unscaled.
    wind_at_agents : (n_agents, 2) wind measured at the sensors, m/s.
    concentration_at_agents : (n_agents,) the latest measurements.
    region : the region (``Region``, ``OccupancyGrid`` or None).
    trusted : bool, the fit is trusted (see :class:`FitPolicy`).
    logdet_fim : float, log det of the FIM in scaled parameters (-inf if singular).
    wind_model : (2,) wind the model is fitted with, m/s.
    """

    t: float
    step: int
    centre: np.ndarray
    heading: float
    fleet: FleetState
    sensor_xy: np.ndarray
    q: np.ndarray
    y: np.ndarray
    theta_hat: np.ndarray
    estimate: Estimate | None
    fim: np.ndarray
    wind_at_agents: np.ndarray
    concentration_at_agents: np.ndarray
    region: Any = None
    trusted: bool = False
    logdet_fim: float = -math.inf
    wind_model: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True, eq=False)
class PlanDecision:
    """A planner's decision: the commanded virtual-centre velocity (m/s) and why.

    ``mode`` names the behaviour ("greedy", "horizon", "seek", "anemotaxis", "hold", ...),
    ``target`` an optional goal position (2,) in m, ``info`` anything worth logging (plain values).
    """

    velocity: np.ndarray
    mode: str = "hold"
    target: np.ndarray | None = None
    info: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """Maps a :class:`PlanContext` to a :class:`PlanDecision`."""

    name: str

    def plan(self, ctx: PlanContext) -> PlanDecision:
        ...


# ----------------------------------------------------------------------------------------------
# fitting policy and records
# ----------------------------------------------------------------------------------------------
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
    """

    every: int = 10
    min_samples: int = 8
    global_start: Mapping[str, Any] | None = None
    trust_rel_std: float = 0.1
    detect_sigma: float = 0.0
    global_every: int = 1
    every_trusted: int | None = None

    def __post_init__(self) -> None:
        if int(self.every) != self.every or self.every < 1:
            raise ConfigError(f"fit.every must be an integer >= 1, got {self.every}")
        if int(self.min_samples) != self.min_samples or self.min_samples < 1:
            raise ConfigError(f"fit.min_samples must be an integer >= 1, got {self.min_samples}")
        if int(self.global_every) != self.global_every or self.global_every < 1:
            raise ConfigError(f"fit.global_every must be an integer >= 1, got {self.global_every}")
        if self.every_trusted is not None and (
                int(self.every_trusted) != self.every_trusted or self.every_trusted < 1):
            raise ConfigError(f"fit.every_trusted must be an integer >= 1, got {self.every_trusted}")
        if not (self.detect_sigma >= 0):
            raise ConfigError(f"fit.detect_sigma must be >= 0, got {self.detect_sigma}")
        if not (self.trust_rel_std > 0):
            raise ConfigError(f"fit.trust_rel_std must be > 0, got {self.trust_rel_std}")


@dataclass(frozen=True, eq=False)
class FitRecord:
    """One fit inside a mission.

    Attributes
    ----------
    step, t : the step index and time (s) after whose sample the fit ran.
    n_samples : samples used.
    theta : (p,) the fitted parameters (NaN when every attempt failed).
    covariance : (p, p) inverse FIM at ``theta`` (NaN when failed).
    success : the fit converged (and gave an admissible theta).
    accepted : the fit replaced the estimate.
    trusted : the estimate after this fit is trusted.
    message : solver status.
    start : which start won: "warm", "global" or "" (none).
    n_iter, cost : solver iterations and final cost.
    wall_time_s : time spent in this fit, global start included.
    """

    step: int
    t: float
    n_samples: int
    theta: np.ndarray
    covariance: np.ndarray
    success: bool
    accepted: bool
    trusted: bool
    message: str
    start: str
    n_iter: int
    cost: float
    wall_time_s: float


@dataclass(frozen=True, eq=False)
class MissionLog:
    """Everything a mission did. Arrays are read-only. ``m`` steps, ``n`` agents, ``p`` params.

    States (index ``k`` = before step ``k``'s sample; ``k = m`` is the final state)
        t (m+1,) s; poses (m+1, n, 3) [rx, ry, heading]; vc_estimates (m+1, n, 3);
        sensor_xy (m+1, n, 2) m; reference (m+1, 2) the virtual-centre reference ``chi`` in m;
        reference_heading (m+1,) rad.
    Controls (per step)
        velocity (m, 2) commanded centre velocity (planner), velocity_applied (m, 2) after the
        region projection, v (m, n), omega (m, n) (the last control period of the step),
        saturated (m, n) bool (in any control period of the step), modes (m,) str,
        targets (m, 2) (NaN where none), tracking_error (m, n) m, projected (m,) bool.
    Samples
        q (N, 3) [x, y, t], y (N,), sample_step (N,), sample_agent (N,), wind (m, n, 2).
    Belief (per step, after that step's fit)
        theta_hat (m, p), logdet_fim (m,) log det of the scaled FIM of the samples so far at
        theta_hat, trusted (m,) bool; fits: tuple of FitRecord.
    Timings
        fit_time_s (m,), plan_time_s (m,), wall_time_s total.
    """

    param_names: tuple[str, ...]
    planner: str
    t: np.ndarray
    poses: np.ndarray
    vc_estimates: np.ndarray
    sensor_xy: np.ndarray
    reference: np.ndarray
    reference_heading: np.ndarray
    velocity: np.ndarray
    velocity_applied: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    saturated: np.ndarray
    modes: tuple[str, ...]
    targets: np.ndarray
    tracking_error: np.ndarray
    projected: np.ndarray
    q: np.ndarray
    y: np.ndarray
    sample_step: np.ndarray
    sample_agent: np.ndarray
    wind: np.ndarray
    theta_hat: np.ndarray
    logdet_fim: np.ndarray
    trusted: np.ndarray
    fits: tuple[FitRecord, ...]
    fit_time_s: np.ndarray
    plan_time_s: np.ndarray
    wall_time_s: float
    theta0: np.ndarray
    final_estimate: Any = None  # the last accepted Estimate (or None)

    @property
    def n_steps(self) -> int:
        return int(self.velocity.shape[0])

    @property
    def n_agents(self) -> int:
        return int(self.poses.shape[1])

    @property
    def n_samples(self) -> int:
        return int(self.y.shape[0])

    @property
    def n_fits_failed(self) -> int:
        return sum(1 for f in self.fits if not f.success)

    @property
    def final_theta(self) -> np.ndarray:
        """(p,) estimate at the end (the a-priori value if no fit was ever accepted)."""
        return self.theta_hat[-1] if len(self.theta_hat) else self.theta0

    @property
    def converged(self) -> bool:
        """The last fit succeeded and the estimate is trusted."""
        return bool(self.fits and self.fits[-1].success and self.trusted[-1])

    def fit_arrays(self) -> dict[str, np.ndarray]:
        """The fits as arrays: t (k,), step (k,), theta (k, p), covariance (k, p, p), success (k,),
        accepted (k,), trusted (k,), wall_time_s (k,)."""
        k = len(self.fits)
        p = len(self.param_names)
        return {
            "t": np.array([f.t for f in self.fits], dtype=float),
            "step": np.array([f.step for f in self.fits], dtype=int),
            "theta": np.array([f.theta for f in self.fits], dtype=float).reshape(k, p),
            "covariance": np.array([f.covariance for f in self.fits], dtype=float).reshape(k, p, p),
            "success": np.array([f.success for f in self.fits], dtype=bool),
            "accepted": np.array([f.accepted for f in self.fits], dtype=bool),
            "trusted": np.array([f.trusted for f in self.fits], dtype=bool),
            "wall_time_s": np.array([f.wall_time_s for f in self.fits], dtype=float),
        }

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays for ``np.savez`` (the fits flattened with the prefix ``fit_``)."""
        out: dict[str, np.ndarray] = {}
        for name in ("t", "poses", "vc_estimates", "sensor_xy", "reference", "reference_heading",
                     "velocity", "velocity_applied", "v", "omega", "saturated", "targets",
                     "tracking_error", "projected", "q", "y", "sample_step", "sample_agent", "wind",
                     "theta_hat", "logdet_fim", "trusted", "fit_time_s", "plan_time_s", "theta0"):
            out[name] = np.asarray(getattr(self, name))
        out["modes"] = np.array(self.modes, dtype=str)
        out["param_names"] = np.array(self.param_names, dtype=str)
        for key, value in self.fit_arrays().items():
            out["fit_" + key] = value
        return out


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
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


def _frozen(a, dtype=float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


def _project_centre(controller: FormationController, region: Any, chi: np.ndarray,
                    chi_new: np.ndarray, heading: float) -> tuple[np.ndarray, bool]:
    """The projection of Sec. 6.1 on the virtual centre: accept ``chi_new`` when every agent's
    formation position about it is inside the region; else try moving along x only, then y only;
    else keep ``chi``. Returns (centre, projected)."""
    if region is None:
        return chi_new, False
    form = controller.formation
    for cand in (chi_new, np.array([chi_new[0], chi[1]]), np.array([chi[0], chi_new[1]])):
        if region_contains(region, form.positions(cand, heading)).all():
            return cand, bool(cand is not chi_new)
    return chi.copy(), True


def _rel_std_ok(cov: np.ndarray, s: np.ndarray, threshold: float) -> bool:
    d = np.diag(cov)
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        return False
    return bool(np.all(np.sqrt(d) < threshold * s))


# ----------------------------------------------------------------------------------------------
# the loop
# ----------------------------------------------------------------------------------------------
def mission(
    *,
    field: Field,
    model: PlumeModel,
    planner: Planner,
    controller: FormationController,
    start,
    theta0,
    noise_std: float,
    Ts: float,
    n_steps: int,
    rng: np.random.Generator,
    estimator: Any = None,
    fit: FitPolicy | None = None,
    wind: Any = None,
    region: Any = None,
    heading: float = 0.0,
    t_start: float = 0.0,
    substeps: int = 10,
) -> MissionLog:
    """Run the closed loop of Section 6.1 / Fig. 6.1 for ``n_steps`` sampling steps.

    Parameters
    ----------
    field : the truth (``concentration(xy, t)``, ``wind(xy, t)``). In Problem 1 it is
        :class:`~optsample.world.analytic.ImpulsePlumeField`, the same form as the model — the
        thesis's deliberate "inverse crime"; the caller decides.
    model : the plume model the leader fits, e.g. ``plume_model("advection-diffusion-2d")``.
    planner : a :class:`Planner`; its velocity is the virtual centre's ``qdot_d`` (6.6).
    controller : the formation controller (Chapters 4, 5); its formation gives the agents.
    start : (2,) initial virtual-centre position in m; the fleet starts exactly in formation.
    theta0 : (p,) array or dict, the a-priori estimate (Table 7.1) and the first warm start.
    noise_std : measurement noise standard deviation (concentration units), > 0.
    Ts : sampling time in s, > 0.
    n_steps : number of sampling steps (each agent takes one sample per step), >= 1.
    rng : numpy Generator for the measurement noise.
    estimator : an :class:`optsample.estimation.Estimator` built once by the caller (shared
        by many missions), or None to build one for ``model`` and ``noise_std``.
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

    Returns
    -------
    MissionLog (frozen).

    Raises
    ------
    ConfigError on bad arguments (a start outside the region, Ts <= 0, n_steps < 1, ...).
    """
    wall0 = time.perf_counter()
    fit = fit or FitPolicy()
    theta_hat = model.check_theta(theta0, name="theta0")
    theta_prior = theta_hat.copy()
    p = model.n_params
    if not (np.isfinite(noise_std) and noise_std > 0):
        raise ConfigError(f"noise_std must be > 0, got {noise_std}")
    if not (np.isfinite(Ts) and Ts > 0):
        raise ConfigError(f"Ts must be > 0, got {Ts}")
    if int(n_steps) != n_steps or n_steps < 1:
        raise ConfigError(f"n_steps must be an integer >= 1, got {n_steps}")
    n_steps = int(n_steps)
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError(f"substeps must be an integer >= 1, got {substeps}")
    substeps = int(substeps)
    dt_c = Ts / substeps
    chi = np.asarray(start, dtype=float).reshape(-1)
    if chi.shape != (2,) or not np.isfinite(chi).all():
        raise ConfigError(f"start must be a finite (2,) position, got {start!r}")
    if region is not None and not region_contains(
            region, controller.formation.positions(chi, heading)).all():
        raise ConfigError(f"start {chi.tolist()} puts the formation outside the region")
    measured_wind = isinstance(wind, str)
    if measured_wind and wind != "measured":
        raise ConfigError(f"wind must be a (2,) array, 'measured' or None, got {wind!r}")
    wind_model = np.zeros(2) if (wind is None or measured_wind) else np.asarray(wind, float)
    if wind_model.shape != (2,) or not np.isfinite(wind_model).all():
        raise ConfigError(f"wind must be a finite (2,) array, got {wind!r}")
    if estimator is None:
        estimator = est.Estimator(model, wind=wind_model, noise_std=noise_std)
    if hasattr(planner, "reset"):
        planner.reset()

    n = controller.n_agents
    fleet = controller.initial_state(chi, heading, t_start)
    hd = float(heading)

    # logs
    ts, poses, vcs, sensors, refs = [], [], [], [], []
    vel_cmd, vel_app, vs, oms, sats, modes, targets, terr, projected = ([] for _ in range(9))
    s_step: list[np.ndarray] = []
    s_agent: list[np.ndarray] = []
    winds, thetas, logdets, trusted_log, fit_times, plan_times = ([] for _ in range(6))
    fits: list[FitRecord] = []

    estimate = None
    trusted = False
    detected = fit.detect_sigma == 0
    n_untrusted_fits = 0
    scale = np.asarray(est.parameter_scale(model, theta_hat), dtype=float)
    F = np.zeros((p, p))  # FIM of the samples so far at theta_hat
    q_all = np.zeros((0, 3))
    y_all = np.zeros(0)

    for k in range(n_steps):
        t = t_start + k * Ts
        xy = controller.sensor_positions(fleet)
        ts.append(t)
        poses.append(fleet.poses)
        vcs.append(fleet.vc_estimates)
        sensors.append(xy)
        refs.append(chi.copy())

        # 1. sample
        c_meas = measure(field, xy, t, noise_std, rng)
        w_meas = np.asarray(field.wind(xy, t), dtype=float).reshape(n, 2)
        q_new = np.column_stack([xy, np.full(n, t)])
        s_step.append(np.full(n, k))
        s_agent.append(np.arange(n))
        winds.append(w_meas)
        q_all = np.vstack([q_all, q_new])
        y_all = np.concatenate([y_all, c_meas])
        if measured_wind:
            wind_model = w_meas.mean(axis=0)
        F = F + est.fisher_information(model, q_new, theta_hat, noise_std=noise_std,
                                        wind=wind_model)

        # 2. fit every p-th sample
        t_fit = 0.0
        if not detected and np.any(c_meas > fit.detect_sigma * noise_std):
            detected = True
        period = fit.every_trusted if (trusted and fit.every_trusted) else fit.every
        due = (k + 1) % period == 0 or (trusted and fit.every_trusted and k == n_steps - 1)
        if detected and due and len(y_all) >= fit.min_samples:
            tf0 = time.perf_counter()
            use_global = (not trusted) and n_untrusted_fits % fit.global_every == 0
            n_untrusted_fits = 0 if trusted else n_untrusted_fits + 1
            record, new_est = _fit_step(est, model, estimator, fit, q_all, y_all, theta_hat,
                                        theta_prior, use_global, wind_model, noise_std, k, t,
                                        measured_wind)
            t_fit = time.perf_counter() - tf0
            record = _replace_time(record, t_fit)
            fits.append(record)
            if record.accepted:
                estimate = new_est
                theta_hat = np.asarray(new_est.theta, dtype=float).copy()
                scale = np.asarray(est.parameter_scale(model, theta_hat), dtype=float)
                F = est.fisher_information(model, q_all, theta_hat, noise_std=noise_std,
                                          wind=wind_model)
            trusted = record.trusted
        fit_times.append(t_fit)
        thetas.append(theta_hat.copy())
        ld = est.logdet_spd(est.scale_fim(F, scale))[0]
        logdets.append(ld)
        trusted_log.append(trusted)

        # 3. plan
        ctx = PlanContext(
            t=t, step=k, centre=chi.copy(), heading=hd, fleet=fleet, sensor_xy=xy,
            q=q_all, y=y_all, theta_hat=theta_hat.copy(), estimate=estimate, fim=F.copy(),
            wind_at_agents=w_meas, concentration_at_agents=c_meas, region=region,
            trusted=trusted, logdet_fim=ld, wind_model=wind_model.copy())
        tp0 = time.perf_counter()
        decision = planner.plan(ctx)
        plan_times.append(time.perf_counter() - tp0)
        v_cmd = np.asarray(decision.velocity, dtype=float).reshape(-1)
        if v_cmd.shape != (2,) or not np.isfinite(v_cmd).all():
            # a planner bug, not user input: stop rather than fly somewhere undefined
            raise RuntimeError(f"planner {planner.name!r} returned velocity {decision.velocity!r}")
        modes.append(str(decision.mode))
        targets.append(np.full(2, np.nan) if decision.target is None
                       else np.asarray(decision.target, dtype=float).reshape(2))

        # 4. move the centre, projected into the region
        chi_next, was_projected = _project_centre(controller, region, chi, chi + Ts * v_cmd, hd)
        v_applied = (chi_next - chi) / Ts
        vel_cmd.append(v_cmd)
        vel_app.append(v_applied)
        projected.append(was_projected)

        # 5. consensus + feedback linearisation move the unicycles
        # (the substeps of controller.step in one call: compiled, or the same NumPy arithmetic)
        fleet, info = controller.advance(fleet, chi, v_applied, hd, dt_c, substeps)
        sat = info.saturated
        vs.append(info.v)
        oms.append(info.omega)
        sats.append(sat)
        terr.append(info.tracking_error)
        chi = chi_next

    # final state
    ts.append(t_start + n_steps * Ts)
    poses.append(fleet.poses)
    vcs.append(fleet.vc_estimates)
    sensors.append(controller.sensor_positions(fleet))
    refs.append(chi.copy())

    return MissionLog(
        param_names=tuple(model.param_names),
        planner=str(getattr(planner, "name", type(planner).__name__)),
        t=_frozen(ts), poses=_frozen(poses), vc_estimates=_frozen(vcs),
        sensor_xy=_frozen(sensors), reference=_frozen(refs),
        reference_heading=_frozen(np.full(n_steps + 1, hd)),
        velocity=_frozen(vel_cmd), velocity_applied=_frozen(vel_app), v=_frozen(vs),
        omega=_frozen(oms), saturated=_frozen(sats, bool), modes=tuple(modes),
        targets=_frozen(targets), tracking_error=_frozen(terr), projected=_frozen(projected, bool),
        q=_frozen(q_all), y=_frozen(y_all),
        sample_step=_frozen(np.concatenate(s_step), int),
        sample_agent=_frozen(np.concatenate(s_agent), int), wind=_frozen(winds),
        theta_hat=_frozen(thetas), logdet_fim=_frozen(logdets), trusted=_frozen(trusted_log, bool),
        fits=tuple(fits), fit_time_s=_frozen(fit_times), plan_time_s=_frozen(plan_times),
        wall_time_s=time.perf_counter() - wall0,
        theta0=_frozen(model.check_theta(theta0, name="theta0")), final_estimate=estimate)


def _replace_time(record: FitRecord, seconds: float) -> FitRecord:
    from dataclasses import replace

    return replace(record, wall_time_s=float(seconds))


def _fit_step(est, model, estimator, policy: FitPolicy, q, y, theta_hat, theta_prior, use_global,
              wind_model, noise_std, k, t, measured_wind):
    """One fit of (6.1): warm start, plus a global start while not trusted. Never raises for a
    solver failure; returns (FitRecord, accepted Estimate or None)."""
    attempts = []
    messages = []
    starts = [("warm", theta_hat)]
    if policy.global_start is not None and use_global:
        try:
            # The search takes every parameter but (x0, y0, t0, C0) from its reference: the prior,
            # not the current estimate, which may sit in a degenerate basin (e.g. Dyy -> 0 after
            # a fit to the plume's edge) that the search is meant to escape.
            g = est.global_start(model, q, y, theta_ref=theta_prior, wind=wind_model,
                                 noise_std=noise_std, **dict(policy.global_start))
            starts.append(("global", np.asarray(g, dtype=float)))
        except Exception as exc:  # noqa: BLE001 - a failed search is logged, the mission goes on
            messages.append(f"global start failed: {exc}")
    fitter = estimator
    if measured_wind:
        # The wind is an input of the Estimator's graphs (it reads ``self.wind`` at each fit), so a
        # shallow copy with the new wind reuses the graphs; a fitter without a ``wind`` attribute
        # falls back to optsample.estimation.fit (which builds its graphs per call).
        if hasattr(estimator, "wind"):
            fitter = copy.copy(estimator)
            fitter.wind = np.asarray(wind_model, dtype=float).copy()
        else:
            fitter = None
    for label, theta_start in starts:
        try:
            if fitter is None:
                e = est.fit(model, q, y, theta_start, wind=wind_model, noise_std=noise_std)
            else:
                e = fitter.fit(q, y, theta_start)
        except Exception as exc:  # noqa: BLE001 - DESIGN.md: a failing solver does not end a mission
            messages.append(f"{label}: {type(exc).__name__}: {exc}")
            continue
        # An estimate whose covariance is infinite is one the data cannot identify (noise
        # fitted while the plume is out of sight): keep the previous estimate instead.
        ok = (bool(e.success) and model.is_admissible(np.asarray(e.theta))
              and bool(np.all(np.isfinite(np.asarray(e.covariance)))))
        messages.append(f"{label}: {e.message}" if ok or not e.success
                        else f"{label}: {e.message} (rejected: not identifiable)")
        if ok:
            attempts.append((float(e.cost), label, e))
    p = model.n_params
    if not attempts:
        return FitRecord(step=k, t=t, n_samples=len(y), theta=np.full(p, np.nan),
                         covariance=np.full((p, p), np.nan), success=False, accepted=False,
                         trusted=False, message="; ".join(messages), start="", n_iter=0,
                         cost=math.nan, wall_time_s=0.0), None
    attempts.sort(key=lambda a: a[0])
    cost, label, e = attempts[0]
    cov = np.asarray(e.covariance, dtype=float)
    new_scale = np.asarray(est.parameter_scale(model, np.asarray(e.theta)), dtype=float)
    is_trusted = _rel_std_ok(cov, new_scale, policy.trust_rel_std)
    return FitRecord(step=k, t=t, n_samples=len(y), theta=_frozen(e.theta),
                     covariance=_frozen(cov), success=True, accepted=True, trusted=is_trusted,
                     message="; ".join(messages), start=label, n_iter=int(e.n_iter), cost=cost,
                     wall_time_s=0.0), e
