"""Receding-horizon D-optimal planning of the virtual centre as a unicycle.

At every step :class:`HorizonPlanner` solves one NLP over the controls ``u_k = (v_k, omega_k)``,
k = 1..N: maximise ``log det(F_past + delta I + sum_k F_k) - rho / N * sum_k [(v_k / v_max)^2 +
(omega_k / omega_max)^2]`` subject to the unicycle (5.1), speed and optional acceleration
limits, a rectangular region and circular no-fly zones. ``F_k`` is the FIM (6.2) of the
formation's samples (4.8) at ``t + k Ts``, in scaled parameters ``theta / s``. The NLP is
:class:`~optsample.planning.horizon_problem.HorizonProblem`, built once; the settings are
:class:`~optsample.planning.horizon_settings.HorizonSettings`. Each solve is warm-started from
the shifted previous plan or the best constant-control primitive; a failed solve takes the
``fallback`` planner's step.

The full discussion (why the centre, scaling, regularisation, solvers and sqpmethod's Hessians,
dropped far bounds, the C export) is in docs/horizon.md; measurements in docs/solver-notes.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.estimation import logdet_spd
from optsample.planning.horizon_problem import (
    FEAS_TOL,
    HorizonProblem,
    gauss_newton_logdet_hessian,
)
from optsample.planning.horizon_settings import HorizonSettings, NoFlyZone, rectangle_bounds
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.robots.formation import Formation
from optsample.robots.unicycle import unicycle_step_numpy
from optsample.solver_status import converged as solve_converged

__all__ = ["HorizonPlanner", "HorizonProblem", "HorizonSettings", "HorizonSolution", "NoFlyZone",
           "gauss_newton_logdet_hessian", "rectangle_bounds"]


@dataclass(frozen=True, eq=False)
class HorizonSolution:
    """One solve of the horizon NLP.

    Attributes
    ----------
    controls : (N, 2) array of ``[v, omega]`` per step, m/s and rad/s.
    states : (N + 1, 3) array of the centre ``[X, Y, psi]`` (m, m, rad), ``states[0]`` the start;
        exact rollout of (5.1) of ``controls`` (or RK4, as the NLP's discretisation).
    sensor_xy : (N, n_agents, 2) planned sample positions, m.
    sample_times : (N,) sample times ``t + k Ts``, s.
    logdet : log det of the scaled, regularised FIM after the N planned steps.
    logdet_past : log det of the scaled, regularised FIM of the samples so far.
    effort : the control-effort term (already multiplied by its weight).
    objective : ``logdet - effort`` (the maximised value).
    success : the solver converged (or stopped with a feasible improvement, see ``status``).
    status : the solver's return status.
    n_iter : solver iterations.
    solve_time_s : wall time of the solve, s.
    solver : "ipopt" or "sqpmethod".
    start : which initial guess was used ("warm" or the name of a primitive).
    """

    controls: np.ndarray
    states: np.ndarray
    sensor_xy: np.ndarray
    sample_times: np.ndarray
    logdet: float
    logdet_past: float
    effort: float
    objective: float
    success: bool
    status: str
    n_iter: int
    solve_time_s: float
    solver: str
    start: str = "warm"
    max_violation: float = 0.0
    info: dict = field(default_factory=dict)


class HorizonPlanner:
    """Receding-horizon D-optimal planner of the virtual centre (Planner protocol).

    Every keyword but ``fallback`` is a field of ``planner.settings`` (a :class:`HorizonSettings`);
    the NLP is ``planner.problem`` (a :class:`HorizonProblem`). Notes: docs/horizon.md.

    Parameters
    ----------
    model : PlumeModel
        The model the robots fit (its exact AD Jacobian gives the FIM, (6.2)).
    formation : Formation
        Agents' offsets about the virtual centre in its frame, m (4.8).
    horizon : int
        N, the number of planned steps of ``Ts`` (>= 1).
    Ts : float
        Sampling time, s; one planned step = one sample per agent.
    noise_std : float
        Measurement noise standard deviation (concentration units), (6.2).
    v_max, omega_max : float
        Limits on the centre's |v| (m/s) and |omega| (rad/s).
    wind : (2,) array, optional
        Known wind [Vx, Vy], m/s, used when the context gives none.
    region : Region | OccupancyGrid | (4,) bounds, optional
        Rectangle the formation must stay in (see :func:`rectangle_bounds`).
    no_fly : sequence of NoFlyZone or (x, y, radius)
        Circular zones the formation must stay out of.
    margin : float
        Extra clearance, m, added to the formation's radius for the region and no-fly constraints.
    accel_max, omega_accel_max : float, optional
        Limits on |v_k - v_{k-1}| / Ts (m/s^2) and |omega_k - omega_{k-1}| / Ts (rad/s^2); the
        first step is measured from the previously applied control.
    effort_weight : float
        rho of the control-effort term, >= 0.
    regularisation : float
        delta, added to the scaled FIM's diagonal, > 0.
    solver : {"ipopt", "sqpmethod"}
    discretisation : {"exact", "rk4"}
    max_iter : int
        Solver iteration limit.
    formation_rotation : {"fixed", "heading"}
        "fixed" (default, the mission's convention): the offsets keep the orientation given by the
        context's ``heading``; "heading": they turn with the planned heading ``psi_k``.
    fallback : Planner, optional
        Planner whose step is taken when a solve fails; default the greedy ascent (6.5)-(6.6).
    fallback_epsilon : float
        The default fallback's gain epsilon of (6.6), > 0.
    name : str
        Planner name (Planner protocol).
    solver_options : dict, optional
        ``{"ipopt": {...}, "sqpmethod": {...}}`` extra nlpsol options per solver.
    jit : bool
        Compile the NLP's functions to C when the solver is built (needs a C compiler).
    sqp_hessian : {"auto", "eigen-reflect", "eigen-clip", "regularize", "gauss-newton",
        "limited-memory"}
        sqpmethod's Hessian; "auto": eigen-reflect for N <= 10, else regularize.
    sqp_retry : bool
        Retry a failed sqpmethod solve once with the "regularize" Hessian.
    criterion : {"local", "ED", "maximin"}
        The log det at the estimate, or the mean / smoothed minimum of the log dets at
        ``n_samples`` parameter samples (docs/robust.md).
    n_samples, smoothing, robust_seed, max_rel_std, prior_samples
        The robust criterion's samples (see :class:`~optsample.planning.robust_greedy.RobustGreedyDOptimal`).

    Examples
    --------
    Five steps of 5 s from 20 m west of the source, before any sample:

    >>> import numpy as np
    >>> from optsample.models import plume_model
    >>> from optsample.robots import Formation
    >>> from optsample.planning.horizon import HorizonPlanner
    >>> model = plume_model("advection-diffusion-2d")
    >>> planner = HorizonPlanner(model, Formation.square(6.0), horizon=5, Ts=5.0, noise_std=0.1,
    ...                          v_max=1.0, omega_max=0.2)
    >>> theta = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])
    >>> sol = planner.solve([60.0, 80.0, 0.0], 300.0, theta, None)
    >>> sol.success, sol.controls.shape
    (True, (5, 2))
    >>> bool(np.all(np.abs(sol.controls[:, 0]) <= 1.0 + 1e-6)), bool(sol.logdet > sol.logdet_past)
    (True, True)
    """

    def __init__(self, model, formation: Formation, *, fallback=None, **settings) -> None:
        self._setup(model, formation, HorizonSettings(**settings), fallback)

    @classmethod
    def from_settings(cls, model, formation: Formation, settings: HorizonSettings, *,
                      fallback=None) -> HorizonPlanner:
        """The planner of ``settings`` (a :class:`HorizonSettings`)."""
        planner = cls.__new__(cls)
        planner._setup(model, formation, settings, fallback)
        return planner

    def _setup(self, model, formation, settings: HorizonSettings, fallback) -> None:
        from optsample.estimation.robust_design import standard_draws
        from optsample.planning.robust_greedy import SampleSet

        if not isinstance(formation, Formation):
            formation = Formation.from_offsets(formation)
        self.model, self.formation, self.settings = model, formation, settings
        p = model.n_params
        self._samples = None
        if settings.robust:
            ps = settings.prior_samples
            if ps is not None and ps.shape[1] != p:
                raise ConfigError(f"prior_samples must be a finite (S, {p}) array, got shape "
                                  f"{ps.shape}")
            draws = None if ps is not None else standard_draws(settings.n_samples, p,
                                                                 settings.robust_seed)
            self._samples = SampleSet(model, settings.noise_std, draws=draws, prior_samples=ps,
                                      max_rel_std=settings.max_rel_std)
        self.problem = HorizonProblem(model, formation, settings, settings.n_criterion_samples)
        self._fallback = fallback
        self._warm: np.ndarray | None = None
        self._u_prev = np.zeros(2)
        self._psi: float | None = None
        self.solver_function(settings.solver)  # build the default solver now, not at step 1

    def __getattr__(self, name: str):
        # what the planner does not hold itself is its problem's (parameter_layout, parameters,
        # control_bounds, constraint_bounds, evaluate, radius, wind, n_samples, ...), then its
        # settings' (v_max, horizon, Ts, regularisation, name, ...)
        for part in ("problem", "settings"):
            if part in self.__dict__ and hasattr(self.__dict__[part], name):
                return getattr(self.__dict__[part], name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def heading(self) -> float | None:
        """The unicycle heading the last plan reached, rad (None after :meth:`reset`)."""
        return self._psi

    def solver_function(self, solver: str = "sqpmethod", *, name: str | None = None,
                        graph: str = "sx") -> ca.Function:
        """See :meth:`HorizonProblem.solver_function` (the settings' sqpmethod Hessian)."""
        return self.problem.solver_function(solver, name=name, graph=graph)

    # ------------------------------------------------------------------ warm start and solve
    def _primitives(self) -> dict[str, np.ndarray]:
        N, vm, wm = self.settings.horizon, self.settings.v_max, self.settings.omega_max
        prims = {"straight": (vm, 0.0), "back": (-vm, 0.0), "left": (vm, 0.5 * wm),
                 "right": (vm, -0.5 * wm), "half": (0.5 * vm, 0.0), "stop": (0.0, 0.0)}
        return {k: np.tile(v, N) for k, v in prims.items()}

    def _initial_guess(self, params, lbg, ubg, initial_guess) -> tuple[np.ndarray, str]:
        lbx, ubx = self.problem.control_bounds()
        cands: dict[str, np.ndarray] = {}
        if initial_guess is not None:
            u = np.asarray(initial_guess, dtype=float).reshape(-1)
            if u.size != 2 * self.settings.horizon:
                raise ConfigError(f"initial_guess must have {self.settings.horizon} x 2 controls, "
                                  f"got {u.size}")
            return np.clip(u, lbx, ubx), "given"
        if self._warm is not None:
            cands["warm"] = self._warm
        cands.update(self._primitives())
        best, best_key, best_val = None, "", -np.inf
        for key, u in cands.items():
            ev = self.problem.evaluate(u, params)
            val = ev["logdet"] - ev["effort"]
            if self.problem.violation(ev["g"], lbg, ubg) > FEAS_TOL or not np.isfinite(val):
                continue
            if val > best_val + 1e-9 * max(1.0, abs(best_val)):
                best, best_key, best_val = u, key, val
        if best is None:  # nothing feasible: let the solver restore feasibility from a stop
            if "warm" in cands:
                return cands["warm"], "warm"
            return np.zeros(2 * self.settings.horizon), "stop"
        return best, best_key

    # ------------------------------------------------------------------ solve and plan
    def _run(self, fn, u0, params, lbx, ubx, lbg, ubg, f0: float, feasible0: bool) -> dict:
        """One call of the solver Function ``fn`` from ``u0`` and the checks of its result."""
        tic = time.perf_counter()
        try:
            sol = fn(x0=u0, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        except RuntimeError as exc:  # a solver that raises is a failed solve, not a crash
            sol, status = None, f"exception: {exc}".splitlines()[-1]
        raised = sol is None
        if raised:
            u, converged, n_iter = u0.copy(), False, -1
        else:
            u = np.asarray(sol["x"]).reshape(-1)
            try:
                stats = fn.stats()
            except RuntimeError:  # casadi 3.8 sqpmethod: stats() can fail after an eigen-clip solve
                stats = {"return_status": "unknown (no solver stats)", "success": False}
            status = str(stats.get("return_status", ""))
            converged = solve_converged(stats)  # the one rule of optsample.solver_status
            n_iter = int(stats.get("iter_count", stats.get("n_iter", -1)))
        elapsed = time.perf_counter() - tic
        u = np.clip(u, lbx, ubx)  # solvers may overshoot bounds by their tolerance
        ev = self.problem.evaluate(u, params)
        viol = self.problem.violation(ev["g"], lbg, ubg)
        val = ev["logdet"] - ev["effort"]
        ok = bool(np.all(np.isfinite(u)) and np.isfinite(val) and viol <= 1e3 * FEAS_TOL)
        # an unconverged solve (iteration limit, a stalled line search) is still used when it
        # ends feasible and strictly better than the feasible start it was given; one that did
        # not move (a time limit, a failed first QP) is a failure
        gain = 1e-9 * max(1.0, abs(f0))
        unconverged_ok = (not converged) and (not raised) and ok and feasible0 and val > f0 + gain
        return {"u": u, "ev": ev, "val": val, "viol": viol, "n_iter": n_iter, "elapsed": elapsed,
                "success": (converged and ok) or unconverged_ok,
                "status": status + (" (accepted: feasible improvement)" if unconverged_ok else "")}

    def solve(self, state, t: float, theta_hat, fim, *, wind=None, u_prev=None,
              formation_heading: float = 0.0, initial_guess=None,
              solver: str | None = None, theta_samples=None, fim_samples=None) -> HorizonSolution:
        """Solve the horizon NLP once from ``state`` at time ``t``.

        Parameters
        ----------
        state : (3,) centre [X, Y, psi], m, m, rad.
        t : time of the latest sample, s; the plan samples at ``t + k Ts``, k = 1..N.
        theta_hat : (p,) estimate at which the FIM is evaluated.
        fim : (p, p) unscaled FIM of the samples so far at ``theta_hat`` (None: no samples).
        wind : (2,) known wind, m/s (default the planner's).
        u_prev : (2,) last applied control (for the acceleration limits), default the last plan's.
        formation_heading : orientation of the formation's offsets, rad (``"fixed"`` rotation).
        initial_guess : (N, 2) controls to start from instead of the warm start / primitives.
        solver : override the planner's solver for this call ("ipopt" or "sqpmethod").

        Returns
        -------
        HorizonSolution (``success`` False when the solver failed; the warm start is not updated
        then).
        """
        up = self._u_prev if u_prev is None else np.asarray(u_prev, dtype=float).reshape(-1)
        params = self.problem.parameters(state, t, theta_hat, fim, wind=wind, u_prev=up,
                                 formation_heading=formation_heading,
                                 theta_samples=theta_samples, fim_samples=fim_samples)
        lbx, ubx = self.problem.control_bounds()
        lbg, ubg = self.problem.constraint_bounds(state)
        u0, start = self._initial_guess(params, lbg, ubg, initial_guess)
        ev0 = self.problem.evaluate(u0, params)
        f0 = ev0["logdet"] - ev0["effort"]
        feasible0 = self.problem.violation(ev0["g"], lbg, ubg) <= FEAS_TOL
        name = solver or self.settings.solver
        fn = self.solver_function(name)
        run = self._run(fn, u0, params, lbx, ubx, lbg, ubg, f0, feasible0)
        retried = ""
        if (not run["success"] and name == "sqpmethod" and self.settings.sqp_retry
                and self.settings.sqp_hessian != "regularize"):
            # the eigen-reflect SQP failed (a qrqp QP that cycles, an infeasible iterate): retry
            # from the same start with the slow but robust Gershgorin-regularised Hessian
            first = run
            lbg_all, ubg_all = self.problem.constraint_bounds(state, drop_unreachable=False)
            run = self._run(self.problem.solver_function("sqpmethod", hessian="regularize"), u0, params,
                            lbx, ubx, lbg_all, ubg_all, f0, feasible0)
            run["elapsed"] += first["elapsed"]
            run["n_iter"] += max(first["n_iter"], 0)
            retried = f" (after {self.settings.sqp_hessian}: {first['status']}; retried with regularize)"
        u, ev, val, viol = run["u"], run["ev"], run["val"], run["viol"]
        success, status, n_iter, elapsed = (run["success"], run["status"], run["n_iter"],
                                            run["elapsed"])
        p = self.problem.n_params
        a, _ = self.problem.parameter_layout()["fim_past"]
        Fp = params[a:a + p * p].reshape(p, p, order="F")  # the estimate's (first) sample
        lp, _ = logdet_spd(0.5 * (Fp + Fp.T) + self.settings.regularisation * np.eye(p))
        N = self.settings.horizon
        q = ev["q"].reshape(N, self.problem.n_agents, 3)
        return HorizonSolution(
            controls=u.reshape(N, 2), states=ev["states"], sensor_xy=q[:, :, :2],
            sample_times=q[:, 0, 2].copy(), logdet=ev["logdet"], logdet_past=float(lp),
            effort=ev["effort"], objective=val, success=success,
            status=status + retried, n_iter=n_iter, solve_time_s=elapsed, solver=name,
            start=start, max_violation=viol,
            info={"objective_start": f0})

    def reset(self) -> None:
        """Forget the warm start, the last applied control and the tracked heading (the mission
        calls this at the start of every mission)."""
        self._warm = None
        self._u_prev = np.zeros(2)
        self._psi = None
        if getattr(self, "_samples", None) is not None:
            self._samples = type(self._samples)(
                self.model, self.settings.noise_std, draws=self._samples.draws,
                prior_samples=self._samples.prior_samples, max_rel_std=self._samples.max_rel_std)

    def _shift(self, u: np.ndarray) -> np.ndarray:
        uu = u.reshape(self.settings.horizon, 2)
        return np.vstack([uu[1:], uu[-1:]]).reshape(-1)

    def fallback(self):
        """The planner used when a solve fails (the one given, else built on first use)."""
        if self._fallback is None:
            from optsample.planning.greedy import GreedyDOptimal

            st = self.settings
            self._fallback = GreedyDOptimal(
                model=self.model, formation=self.formation, noise_std=st.noise_std,
                epsilon=st.fallback_epsilon, v_sat=st.v_max, Ts=st.Ts,
                regularisation=st.regularisation)
        return self._fallback

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """One receding-horizon step: solve, apply the first control (Planner protocol).

        The unicycle's start is ``[ctx.centre, psi]`` with ``psi`` the heading the previous plan
        reached (``ctx.heading`` at a mission's first step, after :meth:`reset`). The returned
        velocity is the centre's displacement over the first planned step divided by ``Ts`` (the
        chord of the planned arc), so the mission's ``chi <- chi + Ts v`` lands exactly on the
        plan's first state. ``info`` holds the plan (controls (N, 2), states (N + 1, 3)), its log
        det, the solver's status, iterations and time, and ``fallback`` (True when the fallback
        planner's step was taken instead, with the failed solve's ``solver_status``).
        """
        centre = np.asarray(ctx.centre, dtype=float).reshape(-1)
        psi = float(ctx.heading) if self._psi is None else self._psi
        state = np.array([centre[0], centre[1], psi])
        wind = getattr(ctx, "wind_model", None)
        tic = time.perf_counter()
        err = ""
        try:
            robust = {}
            if self._samples is not None:
                self._samples.update(ctx)
                robust = {"theta_samples": self._samples.thetas,
                          "fim_samples": self._samples.F_past}
            sol = self.solve(state, float(ctx.t), ctx.theta_hat, ctx.fim, wind=wind, **robust,
                             formation_heading=float(ctx.heading))
        except ConfigError:
            raise
        except (ArithmeticError, RuntimeError, ValueError) as exc:
            sol = None
            err = f"{type(exc).__name__}: {exc}".splitlines()[0]
        plan_time = time.perf_counter() - tic
        if sol is not None and sol.success:
            self._warm = self._shift(sol.controls.reshape(-1))
            self._u_prev = sol.controls[0].copy()
            self._psi = float(sol.states[1, 2])
            velocity = (sol.states[1, :2] - sol.states[0, :2]) / self.settings.Ts
            info = {"fallback": False, "solver": sol.solver, "solver_status": sol.status,
                    "n_iter": sol.n_iter, "solve_time_s": sol.solve_time_s,
                    "plan_time_s": plan_time, "logdet_plan": sol.logdet,
                    "logdet_past": sol.logdet_past, "objective": sol.objective,
                    "start": sol.start, "controls": sol.controls.copy(),
                    "states": sol.states.copy(), "control": sol.controls[0].copy()}
            return PlanDecision(velocity=velocity, mode="horizon",
                                target=sol.states[-1, :2].copy(), info=info)
        status = err if sol is None else sol.status
        self._warm = None
        fb = self.fallback()
        dec = fb.plan(ctx)
        velocity = np.asarray(dec.velocity, dtype=float).reshape(2)
        speed = float(np.linalg.norm(velocity))
        if speed > 0:
            # the fallback moved the centre straight; continue the unicycle along that direction
            self._psi = float(np.arctan2(velocity[1], velocity[0]))
            self._u_prev = np.array([speed, 0.0])
        else:
            self._u_prev = np.zeros(2)
        info = dict(dec.info)
        info.update({"fallback": True, "solver_status": status, "fallback_reason": status,
                     "plan_time_s": plan_time, "fallback_mode": dec.mode})
        return PlanDecision(velocity=velocity, mode=dec.mode, target=dec.target, info=info)

    def rollout(self, state, controls) -> np.ndarray:
        """Exact unicycle rollout (NumPy, independent of the NLP's graph): (N + 1, 3) states."""
        x = np.asarray(state, dtype=float).reshape(1, 3)
        out = [x[0]]
        for u in np.asarray(controls, dtype=float).reshape(-1, 2):
            x = unicycle_step_numpy(x, u.reshape(1, 2), self.settings.Ts)
            out.append(x[0])
        return np.array(out)
