"""The loop of Fig. 6.1 as a stepper: :class:`MissionRun` takes one sampling step per
:meth:`~MissionRun.step` (:meth:`~MissionRun.sense` then :meth:`~MissionRun.act`), its changing
part in a :class:`MissionState`; :func:`mission` runs it to the end."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError
from optsample.estimation import Estimator
from optsample.estimation.belief import Belief, Sample
from optsample.mission.fit import FitPolicy, fit_step
from optsample.mission.steps import (
    check_dropouts,
    drop_due,
    move_centre,
    move_fleet,
    plan_step,
    region_contains,
    take_sample,
)
from optsample.planning.protocol import PlanContext, Planner
from optsample.recorder import MissionLog, MissionRecorder
from optsample.robots import FleetState, FormationController
from optsample.world.field import Field
from optsample.world.sensors import SensorBank, SensorModel

if TYPE_CHECKING:  # pragma: no cover
    from optsample.models import PlumeModel

__all__ = ["MissionRun", "MissionState", "mission"]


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
    """What of a mission changes from step to step, but the planner's state and the controller.

    ``k`` the next step; ``chi`` (2,) m the virtual centre; ``agents`` (n_a,) the original indices
    of the fleet's rows; ``pending`` the dropouts to come; ``rng`` drawn in place; ``sensors``
    None for Gaussian noise; ``sensed`` set between :meth:`MissionRun.sense` and
    :meth:`MissionRun.act`. A deep copy (with one of the planner) is a snapshot a run can go on
    from (``run.state = copy``; docs/mission.md)."""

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
    positive("noise_std", noise_std)
    positive("Ts", Ts)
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
    """One mission of Section 6.1 / Fig. 6.1, one :meth:`step` per sampling step: :meth:`sense`
    (dropouts, sample, fit) then :meth:`act` (plan, move, record); :meth:`log` gives the
    :class:`MissionLog`. What changes is in :attr:`state` (docs/mission.md).

    Parameters
    ----------
    field : the truth (``concentration(xy, t)``, ``wind(xy, t)``).
    model : the plume model the leader fits, e.g. ``plume_model("advection-diffusion-2d")``.
    planner : a :class:`Planner`; its velocity is the virtual centre's ``qdot_d`` (6.6). Its
        ``reset()``, if it has one, is called here.
    controller : the formation controller (Chapters 4, 5); its formation gives the agents.
    start : (2,) initial virtual-centre position in m; the fleet starts exactly in formation.
    theta0 : (p,) array or dict, the a-priori estimate (Table 7.1) and the first warm start.
    noise_std : measurement noise std (concentration units), > 0: the plain Gaussian sensor's,
        and with ``sensor`` the level the belief assumes (its FIM (6.2) and detection level).
    Ts : sampling time in s, > 0.
    n_steps : number of sampling steps (each agent takes one sample per step), >= 1.
    rng : numpy Generator for the measurement noise (and the sensor model's draws).
    estimator : anything with ``fit(q, y, theta0) -> Estimate``, or None to build an
        :class:`optsample.estimation.Estimator`; with ``wind="measured"`` it needs ``wind``.
    fit : :class:`FitPolicy` (defaults: p = 10, warm starts only).
    wind : (2,) known wind for the model in m/s; ``"measured"`` to use the mean wind measured at
        the agents over the latest step; None for zero wind.
    region : ``Region``, ``OccupancyGrid`` or None. The centre is projected so that the formation's
        positions stay in it; the start must be inside it.
    heading : virtual-centre heading in rad, held fixed.
    t_start : time of the first sample in s.
    substeps : controller steps per sampling step (control period ``Ts / substeps``, short beside
        ``1 / alpha``: docs/mission.md).
    dropouts : sequence of ``(agent, t_s)`` or None. Agent ``agent`` (index in the starting fleet)
        drops out before the first sample at or after ``t_s`` s (:func:`check_dropouts`).
    sensor : :class:`~optsample.world.sensors.SensorModel` or None (additive Gaussian noise of
        std ``noise_std``). Its own ``noise_std`` is the truth's noise; draws from ``rng``.
    model_lag : bool. True (with a ``sensor`` that has a lag): the belief models the lag
        (:mod:`optsample.estimation.lag`); the fitter must take ``lag=``.

    Raises
    ------
    ConfigError on bad arguments (a start outside the region, Ts <= 0, n_steps < 1, a dropout that
    cuts the graph, ...). A solver's failure does not raise: it is logged and the previous
    estimate kept. Other exceptions from the estimator or the planner propagate.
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
            estimator = Estimator(model, wind=wind_model, noise_std=noise_std)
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
        """The first half of step ``k``: dropouts, the state recorded, sample (step 1), fit when
        due (step 2), the scaled FIM's log det; the result in ``state.sensed``."""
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
        """The second half of step ``k``: plan (step 3), move the centre (4) and the fleet (5),
        record (6); then ``k`` moves on."""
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
