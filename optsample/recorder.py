"""The record of a mission: :class:`FitRecord` (one fit), :class:`MissionLog` (everything a mission
did, frozen) and :class:`MissionRecorder`, the one object the loop of :func:`optsample.mission.mission`
writes to. How the log is laid out (dropouts, sensor flags, statuses) is in docs/mission.md.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["FIT_STATUSES", "FitRecord", "MissionLog", "MissionRecorder"]

#: The statuses of a fit (:attr:`FitRecord.status`): the estimate replaced the previous one; the
#: fit converged to an inadmissible or unidentifiable estimate; no attempt converged; an attempt
#: raised :class:`~optsample.errors.SolverError` and none was accepted or rejected.
FIT_STATUSES = ("accepted", "rejected", "failed", "error")


def _frozen(a, dtype=float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class FitRecord:
    """One fit inside a mission: ``step`` and ``t`` (s) after whose sample it ran, the
    ``n_samples`` used, ``theta`` (p,) and ``covariance`` (p, p), the inverse FIM at ``theta``
    (NaN when every attempt failed); ``success`` (converged to an admissible theta), ``accepted``
    (replaced the estimate), ``trusted`` (the estimate after it is); ``message``, every attempt's
    solver status ("warm: converged; global: ..."); ``start`` ("warm", "global" or ""),
    ``n_iter``, ``cost``, ``wall_time_s`` (global start included) and ``status`` (one of
    :data:`FIT_STATUSES`)."""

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
    status: str = ""


@dataclass(frozen=True, eq=False)
class MissionLog:
    """Everything a mission did. Arrays are read-only. ``m`` steps, ``n`` agents, ``p`` params.

    States (index ``k`` = before step ``k``'s sample; ``k = m`` is the final state)
        t (m+1,) s; poses (m+1, n, 3) [rx, ry, heading]; vc_estimates (m+1, n, 3);
        sensor_xy (m+1, n, 2) m; reference (m+1, 2) the virtual-centre reference ``chi`` in m;
        reference_heading (m+1,) rad; active (m+1, n) bool, the agent is in the fleet (NaN rows
        in the per-agent arrays where not).
    Controls (per step)
        velocity (m, 2) commanded centre velocity (planner), velocity_applied (m, 2) after the
        region projection, v (m, n), omega (m, n) (the last control period of the step),
        saturated (m, n) bool (in any control period of the step), modes (m,) str,
        targets (m, 2) (NaN where none), tracking_error (m, n) m, projected (m,) bool.
    Planner status (per step, from ``PlanDecision.info``)
        plan_status (m,) str, the solver's status ("" for planners without a solver);
        plan_iterations (m,) int, solver iterations (-1 where none); plan_fallback (m,) bool, the
        planner fell back (e.g. the horizon planner to the greedy step); plan_fallback_reason
        (m,) str, why ("" where it did not).
    Samples
        q (N, 3) [x, y, t], y (N,) what each sensor reported (NaN for a dropout), sample_step (N,),
        sample_agent (N,) (the agent's index in the original fleet), wind (m, n, 2).
    Sensor flags (N,) bool, per sample (all False for the plain Gaussian sensor)
        sensor_dropped, sensor_censored (``y`` holds the limit or zero), sensor_saturated;
        sim_outlier_injected, the simulator's truth, never handed to the belief.
    Belief (per step, after that step's fit)
        theta_hat (m, p), logdet_fim (m,) log det of the scaled FIM of the samples so far at
        theta_hat, trusted (m,) bool; fits: tuple of FitRecord.
    Dropouts
        dropped_step (n,) int, the step before whose sample the agent dropped out (-1: never).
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
    plan_status: tuple[str, ...] = ()
    plan_iterations: np.ndarray = None  # type: ignore[assignment]
    plan_fallback: np.ndarray = None  # type: ignore[assignment]
    plan_fallback_reason: tuple[str, ...] = ()
    active: np.ndarray = None  # type: ignore[assignment]
    dropped_step: np.ndarray = None  # type: ignore[assignment]
    sensor_dropped: np.ndarray = None  # type: ignore[assignment]
    sensor_censored: np.ndarray = None  # type: ignore[assignment]
    sensor_saturated: np.ndarray = None  # type: ignore[assignment]
    sim_outlier_injected: np.ndarray = None  # type: ignore[assignment]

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
    def n_plan_fallbacks(self) -> int:
        return int(np.count_nonzero(self.plan_fallback))

    @property
    def final_theta(self) -> np.ndarray:
        """(p,) estimate at the end (the a-priori value if no fit was ever accepted)."""
        return self.theta_hat[-1] if len(self.theta_hat) else self.theta0

    @property
    def converged(self) -> bool:
        """The last fit succeeded and the estimate is trusted."""
        return bool(self.fits and self.fits[-1].success and self.trusted[-1])

    def sensor_counts(self) -> dict[str, int]:
        """Readings flagged by the sensor model, plain ints: ``n_readings``, ``n_dropped``,
        ``n_censored``, ``n_saturated`` and the simulator's ``n_outliers_injected``."""
        def count(a) -> int:
            return 0 if a is None else int(np.count_nonzero(a))

        return {"n_readings": self.n_samples, "n_dropped": count(self.sensor_dropped),
                "n_censored": count(self.sensor_censored),
                "n_saturated": count(self.sensor_saturated),
                "n_outliers_injected": count(self.sim_outlier_injected)}

    def status_counts(self) -> dict[str, Any]:
        """Counts of the planner's and the fits' statuses, plain values for ``results.json``:
        ``n_plan_fallbacks``, ``plan_status_counts`` (steps with a solver status),
        ``plan_fallback_reasons`` and ``fit_status_counts``, every dict sorted by key."""
        def counts(values) -> dict[str, int]:
            return {k: int(v) for k, v in sorted(Counter(values).items())}

        return {
            "n_plan_fallbacks": self.n_plan_fallbacks,
            "plan_status_counts": counts(s for s in self.plan_status if s),
            "plan_fallback_reasons": counts(r for r, f in zip(self.plan_fallback_reason,
                                                              self.plan_fallback) if f),
            "fit_status_counts": counts(f.status for f in self.fits),
        }

    def fit_arrays(self) -> dict[str, np.ndarray]:
        """The fits as arrays: t (k,), step (k,), theta (k, p), covariance (k, p, p), success (k,),
        accepted (k,), trusted (k,), wall_time_s (k,), status (k,) str."""
        k, p = len(self.fits), len(self.param_names)
        out = {key: np.array([getattr(f, key) for f in self.fits], dtype=dtype) for key, dtype in (
            ("t", float), ("step", int), ("theta", float), ("covariance", float), ("success", bool),
            ("accepted", bool), ("trusted", bool), ("wall_time_s", float), ("status", str))}
        out["theta"] = out["theta"].reshape(k, p)
        out["covariance"] = out["covariance"].reshape(k, p, p)
        return out

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays for ``np.savez`` (the fits flattened with the prefix ``fit_``)."""
        out = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)
               if f.name not in _NOT_ARRAYS}
        for name in _STRINGS:
            out[name] = np.array(getattr(self, name), dtype=str)
        for key, value in self.fit_arrays().items():
            out["fit_" + key] = value
        return out


#: The fields of a MissionLog that :meth:`MissionLog.as_arrays` stores as string arrays, and all
#: those it does not store as they are.
_STRINGS = ("modes", "plan_status", "plan_fallback_reason", "param_names")
_NOT_ARRAYS = {*_STRINGS, "planner", "fits", "wall_time_s", "final_estimate"}


def _spread(values: np.ndarray, agents: np.ndarray, n: int, fill=np.nan) -> np.ndarray:
    """Rows of the active ``agents`` (original indices) placed in an (n, ...) array, ``fill``
    elsewhere (the rows as they are when every agent is active)."""
    values = np.asarray(values)
    if len(agents) == n:
        return values
    out = np.full((n,) + values.shape[1:], fill, dtype=values.dtype if fill is False else float)
    out[agents] = values
    return out


class MissionRecorder:
    """Collects a mission's states, steps, samples and fits of ``n_agents`` agents at the start
    (the per-agent arrays' width); :meth:`finish` returns the :class:`MissionLog`."""

    def __init__(self, n_agents: int) -> None:
        self.n = int(n_agents)
        self._states: list[tuple] = []
        self._steps: list[dict[str, Any]] = []
        self._fits: list[FitRecord] = []
        self._dropped = np.full(self.n, -1, dtype=int)
        self._flags: list[tuple] = []  # per step: (n_a,) flags of the sensor model, or None

    def state(self, t: float, poses, vc_estimates, sensor_xy, centre, agents) -> None:
        """The fleet before a step's sample (or at the end): poses (n_a, 3), estimates (n_a, 3),
        sensors (n_a, 2), the reference ``chi`` (2,) m, ``agents`` (n_a,) original indices."""
        self._states.append((float(t), np.asarray(poses), np.asarray(vc_estimates),
                             np.asarray(sensor_xy), np.array(centre, dtype=float),
                             np.asarray(agents, dtype=int)))

    def dropout(self, agent: int, step: int) -> None:
        """Agent ``agent`` (original index) left the fleet before step ``step``'s sample."""
        self._dropped[int(agent)] = int(step)

    def fit(self, record: FitRecord) -> None:
        self._fits.append(record)

    def sensor(self, sample) -> None:
        """A step's sensor flags (a :class:`~optsample.mission.Sample`: its ``dropped``,
        ``censored``, ``saturated``, ``outlier_injected``, None for the plain Gaussian sensor)."""
        flags = (sample.dropped, sample.censored, sample.saturated, sample.outlier_injected)
        n = len(sample.y)
        self._flags.append(None if all(f is None for f in flags) else tuple(
            np.zeros(n, dtype=bool) if f is None else np.asarray(f, dtype=bool) for f in flags))

    def step(self, *, agents, wind, theta_hat, logdet_fim: float, trusted: bool,
             fit_time_s: float, decision, plan_time_s: float, velocity, velocity_applied,
             projected: bool, v, omega, saturated, tracking_error) -> None:
        """One step: the ``agents`` (n_a,) that sampled (original indices), the wind (n_a, 2) they
        read, the belief after the fit (its ``logdet_fim``), the planner's decision and the
        motion."""
        info = decision.info or {}
        fallback = bool(info.get("fallback", False))
        status = str(info.get("solver_status", "") or "")
        reason = str(info.get("fallback_reason", status)) if fallback else ""
        n_iter = info.get("n_iter", -1)
        self._steps.append({
            "agents": np.asarray(agents, dtype=int), "wind": np.asarray(wind, dtype=float),
            "theta_hat": np.array(theta_hat, dtype=float), "logdet_fim": float(logdet_fim),
            "trusted": bool(trusted), "fit_time_s": float(fit_time_s),
            "mode": str(decision.mode),
            "target": (np.full(2, np.nan) if decision.target is None
                       else np.asarray(decision.target, dtype=float).reshape(2)),
            "plan_status": status, "plan_iterations": int(n_iter) if n_iter is not None else -1,
            "plan_fallback": fallback, "plan_fallback_reason": reason,
            "plan_time_s": float(plan_time_s), "velocity": np.asarray(velocity, dtype=float),
            "velocity_applied": np.asarray(velocity_applied, dtype=float),
            "projected": bool(projected), "v": np.asarray(v), "omega": np.asarray(omega),
            "saturated": np.asarray(saturated, dtype=bool),
            "tracking_error": np.asarray(tracking_error),
        })

    def _sensor_flags(self, n_samples: int) -> np.ndarray:
        """(4, N) bool: dropped, censored, saturated and outlier-injected per sample."""
        if all(f is None for f in self._flags):
            return np.zeros((4, n_samples), dtype=bool)
        if len(self._flags) != len(self._steps):
            raise ValueError(f"sensor flags recorded for {len(self._flags)} of {len(self._steps)} "
                             f"steps")
        return np.vstack([np.concatenate([np.zeros(len(s["agents"]), dtype=bool) if f is None
                                          else f[i] for f, s in zip(self._flags, self._steps)])
                          for i in range(4)])

    def finish(self, *, param_names, planner: str, heading: float, q, y, theta0,
               wall_time_s: float, final_estimate) -> MissionLog:
        """The frozen log. ``q`` (N, 3) and ``y`` (N,) are the samples in step order, each step's
        rows in the order of its ``agents`` (so the sample's step and agent follow from the
        steps)."""
        n = self.n
        st, sp = self._states, self._steps
        m = len(sp)

        def states(i):
            return [_spread(s[i], s[5], n) for s in st]

        def steps(key, fill=np.nan):
            return [_spread(s[key], s["agents"], n, fill) for s in sp]

        def col(key):
            return [s[key] for s in sp]

        counts = [len(s["agents"]) for s in sp]
        sample_step = np.repeat(np.arange(m), counts)
        sample_agent = (np.concatenate([s["agents"] for s in sp]) if m
                        else np.zeros(0, dtype=int))
        if len(sample_step) != len(y):
            raise ValueError(f"{len(y)} samples recorded for {len(sample_step)} agent-steps")
        active = np.zeros((len(st), n), dtype=bool)
        for k, s in enumerate(st):
            active[k, s[5]] = True
        flags = self._sensor_flags(len(y))
        return MissionLog(
            param_names=tuple(param_names), planner=str(planner),
            t=_frozen([s[0] for s in st]), poses=_frozen(states(1)),
            vc_estimates=_frozen(states(2)), sensor_xy=_frozen(states(3)),
            reference=_frozen([s[4] for s in st]),
            reference_heading=_frozen(np.full(len(st), float(heading))),
            velocity=_frozen(col("velocity")), velocity_applied=_frozen(col("velocity_applied")),
            v=_frozen(steps("v")), omega=_frozen(steps("omega")),
            saturated=_frozen(steps("saturated", False), bool), modes=tuple(col("mode")),
            targets=_frozen(col("target")), tracking_error=_frozen(steps("tracking_error")),
            projected=_frozen(col("projected"), bool),
            q=_frozen(q), y=_frozen(y), sample_step=_frozen(sample_step, int),
            sample_agent=_frozen(sample_agent, int), wind=_frozen(steps("wind")),
            theta_hat=_frozen(col("theta_hat")), logdet_fim=_frozen(col("logdet_fim")),
            trusted=_frozen(col("trusted"), bool), fits=tuple(self._fits),
            fit_time_s=_frozen(col("fit_time_s")), plan_time_s=_frozen(col("plan_time_s")),
            wall_time_s=float(wall_time_s), theta0=_frozen(theta0), final_estimate=final_estimate,
            plan_status=tuple(col("plan_status")),
            plan_iterations=_frozen(np.array(col("plan_iterations"), dtype=int).reshape(m), int),
            plan_fallback=_frozen(np.array(col("plan_fallback"), dtype=bool).reshape(m), bool),
            plan_fallback_reason=tuple(col("plan_fallback_reason")),
            active=_frozen(active, bool), dropped_step=_frozen(self._dropped, int),
            sensor_dropped=_frozen(flags[0], bool), sensor_censored=_frozen(flags[1], bool),
            sensor_saturated=_frozen(flags[2], bool), sim_outlier_injected=_frozen(flags[3], bool))
