"""Receding-horizon D-optimal planning of the virtual centre as a unicycle.

At every planning step the planner solves one nonlinear programme (NLP)

    maximise over u = (v_k, omega_k), k = 1..N:

        J(u) = log det( F_past + delta I + sum_{k=1..N} F_k(x_k; theta_hat) )
               - rho / N * sum_k [ (v_k / v_max)^2 + (omega_k / omega_max)^2 ]

    subject to   x_k = Phi(x_{k-1}, u_k, Ts)                 unicycle (5.1), exact step
                 |v_k| <= v_max,  |omega_k| <= omega_max
                 |v_k - v_{k-1}| <= a_max Ts, |omega_k - omega_{k-1}| <= alpha_max Ts  (optional)
                 x_min + m <= X_k <= x_max - m, same for Y_k          (rectangular region)
                 |(X_k, Y_k) - z_j|^2 >= (r_j + m)^2                  (circular no-fly zones)

* ``x_k = (X_k, Y_k, psi_k)`` is the **virtual centre** of the formation, moved as a unicycle
  (5.1). ``F_k`` is the Fisher information (6.2) of the samples the formation takes at
  ``t + k Ts``: one per agent, at the formation position ``(X_k, Y_k) + R(psi_k) o_i`` of (4.8)
  (offsets ``o_i`` rotated by the centre's heading), evaluated at the current estimate
  ``theta_hat``.
* Everything is in **scaled parameters** ``z = theta / s`` with ``s = parameter_scale(model,
  theta_hat)``: ``F`` there is ``diag(s) F diag(s)`` (C0 ~ 1e6 beside D ~ 0.07 would make the
  unscaled FIM useless), and ``log det`` is taken through the unrolled symbolic Cholesky
  (:func:`optsample.estimation.logdet_expression`), never a cofactor ``det``.
* ``delta I`` (``regularisation``, default 1e-6 in scaled units) keeps the matrix positive
  definite before the first samples see the plume, so the Cholesky pivots are positive for every
  control sequence and the objective is smooth everywhere. It shifts the log det by at most
  ``p delta / lambda_min``, negligible once the samples carry information.
* The control-effort term, weight ``rho`` (``effort_weight``, default 1e-3), only breaks ties
  where the information is flat (far from the plume, or once the samples saturate it); it is
  bounded by ``rho`` for any admissible controls, so it can change the log det of the plan by no
  more than that.
* The region constraint is on the centre with margin ``m = margin + max_i |o_i|``: then every
  sensor point of the formation is inside the rectangle whatever the heading. A start inside the
  margin band (or inside a no-fly zone's margin) relaxes that bound to the start's own value, so the
  NLP stays feasible and the plan cannot go further out.

Why the virtual centre and not every agent
------------------------------------------
The mission (:mod:`optsample.mission`) takes one virtual-centre velocity per step and holds the
formation's orientation fixed (``heading`` of :func:`~optsample.mission.mission`); the consensus /
feedback-linearisation controller keeps the agents at their offsets about the centre (Chapter 4).
With a fixed orientation every agent's formation position is the centre's path translated by its
offset, so **a unicycle-feasible path of the centre with controls (v_k, omega_k) is, for every
agent, a unicycle-feasible path with the same (v_k, omega_k)** and constant distances between the
agents: planning the centre *is* planning every agent with identical controls, with no distance
constraints needed, at ``2 N`` unknowns whatever the number of agents (the FIM, not the dynamics,
grows with the agents). A per-agent plan could not be applied anyway without bypassing the
mission's controller. The formation's real sample points (offsets rotated by the formation's
orientation, (4.8)) go into the FIM. The unicycle's heading ``psi`` is then the centre's direction
of travel, a state the planner keeps itself between steps (the context's ``heading`` is the
formation's orientation). ``formation_rotation="heading"`` instead rotates the offsets with
``psi``, for a mission that turns the formation with its direction of travel.

Dynamics are plain CasADi expressions (single shooting): the exact solution of (5.1) for inputs
held constant over ``Ts`` (:data:`optsample.robots.unicycle_step`, sinc form) by default, or one
RK4 step. No integrator plug-in, so ``sqpmethod`` + ``qrqp`` can be exported to C whole.

Building and warm starts
------------------------
The NLP is built ONCE in ``__init__`` with :func:`casadi.nlpsol`; everything that changes between
steps is a parameter (the layout is :meth:`HorizonPlanner.parameter_layout`):

    p = [theta_hat (p), scale s (p), F_past scaled, column-major (p*p), centre state
         [X, Y, psi] (3), time t (1), wind (2), previous control [v, omega] (2)]

and the region / no-fly bounds enter as ``lbg``/``ubg``. Each solve starts from the previous
solution shifted by one step (last control repeated), or, when that is not better, from the best
of a few constant-control primitives (straight ahead, straight back, arcs left and right, stop);
choosing between them costs only objective evaluations.

Solvers: ``"ipopt"`` (default, exact Hessian, ``print_level 0``, ``mu_init = 1e-3`` since every
solve is warm-started) or ``"sqpmethod"`` with the ``qrqp`` QP solver.
:meth:`HorizonPlanner.solver_function` returns the CasADi Function of either (standard nlpsol
signature), for the C export (``osm_rhc``). The maximised log det of a FIM is not concave in the
controls, so the minimised Lagrangian's exact Hessian is indefinite and sqpmethod must convexify
it (``sqp_hessian``):

* ``"eigen-reflect"`` (``"auto"`` for N <= 10): exact Hessian, negative eigenvalues mirrored
  (``convexify_strategy``, margin 1e-6): Newton-like steps, a handful of iterations.
* ``"regularize"`` (``"auto"`` for N > 10, and the previous default): ``H + c I`` with ``c`` from
  Gershgorin's bound, far too large for this dense Hessian, so the SQP creeps (linear
  convergence) and hits its iteration limit; but its QPs are well conditioned and qrqp always
  solves them.
* ``"gauss-newton"``: a ``hess_lag`` of our own, ``tr(F^-1 dF_i F^-1 dF_j)`` (the Fisher-metric
  Gauss--Newton matrix of ``-log det F(u)``, PSD by construction, :func:`gauss_newton_logdet_hessian`)
  plus the effort term. It converged on few bench steps (docs/solver-notes.md): the left-out
  ``tr(F^-1 d2F_ij)`` is not small here.
* ``"limited-memory"``: sqpmethod's BFGS (docs/solver-notes.md).

Two things make eigen-reflect usable. (1) ``qrqp`` (an active-set method) cycles, "enforcing" and
"dropping" the same row until its 1000-iteration limit, on region rows that are nowhere near
active; the QP failure then wrecks the SQP step. :meth:`HorizonPlanner.constraint_bounds` therefore
returns ``-inf``/``+inf`` for every region / no-fly bound of step ``k`` further from the start than
``k v_max Ts`` (the unicycle cannot get there: the same feasible set). (2) When an eigen-reflect
solve still fails (qrqp cycles on a reachable row, an infeasible iterate, or casadi 3.8.2's
sqpmethod aborting without a return status), :meth:`HorizonPlanner.solve` retries once from the
same start with ``"regularize"`` and all bounds finite (``sqp_retry``; the status says
"retried"). In casadi 3.8.2 the eigen-* strategies at N = 20 (a 40 x 40 Hessian) abort on nearly
every solve (``stats()`` raises "construction from null"), hence ``"auto"``. The C export carries
the one sqpmethod Function of ``sqp_hessian``, not the Python retry, and is built from the NLP
written with MX (``solver_function(graph="mx")``: the model's Jacobian and the 7 x 7 log det stay
functions, so the generated Hessian is a few small functions called in loops rather than
megabytes of inlined code); from Python the SX graph (the default) is the faster one. sqpmethod is
built without ``lam_p`` (``calc_lam_p`` off: it would add the gradient with respect to all of
``p``).

Timings, iterations and objective gaps of each solver and Hessian strategy are measured by
``optsample bench --section horizon`` and kept in docs/benchmarks.md (generated, dated); the
measurements behind the choices above are in docs/solver-notes.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.estimation import (
    fim_expression,
    logdet_expression,
    logdet_spd,
    parameter_scale,
    scale_fim,
)
from optsample.estimation.ldl import ldl
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.robots.formation import Formation
from optsample.robots.unicycle import unicycle_step, unicycle_step_numpy, unicycle_step_rk4
from optsample.solver_status import converged as solve_converged

__all__ = ["HorizonPlanner", "HorizonSolution", "NoFlyZone", "gauss_newton_logdet_hessian",
           "rectangle_bounds"]

SOLVERS = ("ipopt", "sqpmethod")
DISCRETISATIONS = ("exact", "rk4")
ROTATIONS = ("fixed", "heading")
SQP_HESSIANS = ("auto", "eigen-reflect", "eigen-clip", "regularize", "gauss-newton", "limited-memory")
#: Constraint violation (m, or m^2 for no-fly zones) accepted as feasible.
_FEAS_TOL = 1e-6
#: Relative (and absolute, m) slack on the reach k v_max Ts when dropping unreachable bounds.
_REACH_SLACK = 1e-3
#: sqpmethod's ``convexify_margin``: smallest eigenvalue of the convexified Hessian.
_CONVEXIFY_MARGIN = 1e-6
#: sqpmethod's ``max_iter_eig`` for the eigen-* convexifications (see _solver_function).
_MAX_ITER_EIG = 2000
#: Longest horizon for which ``sqp_hessian="auto"`` picks eigen-reflect (beyond: regularize).
_REFLECT_MAX_HORIZON = 10


@dataclass(frozen=True)
class NoFlyZone:
    """A circular no-fly zone: centre ``(x, y)`` in m and ``radius`` in m (> 0)."""

    x: float
    y: float
    radius: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "radius"):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise ConfigError(f"no_fly.{name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if not self.radius > 0:
            raise ConfigError(f"no_fly.radius must be > 0, got {self.radius}")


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


def rectangle_bounds(region) -> tuple[float, float, float, float]:
    """``(x_min, y_min, x_max, y_max)`` in m of a rectangular region.

    Parameters
    ----------
    region : optsample.world.region.Region (axis-aligned rectangle without walls),
        an OccupancyGrid (its extent), or a sequence of four numbers.

    Raises
    ------
    ConfigError
        For a region that is not an axis-aligned rectangle (this planner's region constraint is a
        box; describe obstacles as circular no-fly zones).
    """
    if region is None:
        return (-np.inf, -np.inf, np.inf, np.inf)
    if hasattr(region, "outer") and hasattr(region, "bounds"):
        if len(getattr(region, "walls", ())) > 0:
            raise ConfigError(
                f"region has {len(region.walls)} walls; the horizon planner expects a rectangle "
                "without walls (give obstacles as no_fly circles)")
        x0, y0, x1, y1 = region.bounds
        outer = np.asarray(region.outer, dtype=float)
        on_box = (np.isclose(outer[:, 0], x0) | np.isclose(outer[:, 0], x1)) & (
            np.isclose(outer[:, 1], y0) | np.isclose(outer[:, 1], y1))
        if outer.shape[0] != 4 or not on_box.all():
            raise ConfigError(
                "region must be an axis-aligned rectangle for the horizon planner, got a polygon "
                f"with vertices {outer.tolist()}")
        return (float(x0), float(y0), float(x1), float(y1))
    if hasattr(region, "extent"):
        x0, x1, y0, y1 = region.extent
        return (float(x0), float(y0), float(x1), float(y1))
    b = np.asarray(region, dtype=float).reshape(-1)
    if b.size != 4 or not (b[2] > b[0] and b[3] > b[1]):
        raise ConfigError(f"region must be (x_min, y_min, x_max, y_max) with max > min, got "
                          f"{b.tolist()}")
    return (float(b[0]), float(b[1]), float(b[2]), float(b[3]))


def gauss_newton_logdet_hessian(F, u):
    """Gauss--Newton (Fisher-metric) Hessian of ``-log det F(u)``: PSD by construction.

    The exact Hessian of ``-log det F`` is
    ``tr(F^-1 dF_i F^-1 dF_j) - tr(F^-1 d2F_ij)``; the first term is the curvature of the convex
    ``-log det`` along the linearisation of ``F(u)``, the Gram matrix of
    ``B_i = M dF_i M^T`` with ``M F M^T = I`` (``M = D^-1/2 L^-1`` from ``F = L D L^T``):

        H_ij = tr(B_i B_j) = C_i . C_j,   C_i = lower triangle of B_i, off-diagonals * sqrt(2),

    so ``H = C^T C``. The second term (the curvature of ``F`` itself, third derivatives of the
    model) is left out. Needs only ``dF/du`` (second derivatives of the model).

    Parameters
    ----------
    F : casadi SX (p, p), symmetric positive definite for every ``u`` (only its lower triangle is
        read).
    u : casadi SX (n,) the decision variables.

    Returns
    -------
    casadi SX (n, n), ``C^T C``.
    """
    p, n = int(F.shape[0]), int(u.numel())
    low = [(i, j) for j in range(p) for i in range(j, p)]
    J = ca.jacobian(ca.vertcat(*[F[i, j] for i, j in low]), u)  # (p(p+1)/2, n)
    L, d = ldl(F)  # F = L diag(d) L^T, the factorisation of logdet_expression
    # Linv = L^-1 (unit lower-triangular), by forward substitution column by column
    Linv = [[ca.SX(0)] * p for _ in range(p)]
    for c in range(p):
        Linv[c][c] = ca.SX(1)
        for i in range(c + 1, p):
            acc = ca.SX(0)
            for k in range(c, i):
                acc = acc - L[i][k] * Linv[k][c]
            Linv[i][c] = acc
    M = ca.SX(p, p)
    for i in range(p):
        inv_sd = 1 / ca.sqrt(d[i])
        for c in range(i + 1):
            M[i, c] = Linv[i][c] * inv_sd
    root2 = float(np.sqrt(2.0))
    cols = []
    for col in range(n):
        A = ca.SX(p, p)
        for r, (i, j) in enumerate(low):
            A[i, j] = J[r, col]
            if i != j:
                A[j, i] = J[r, col]
        Bm = M @ A @ M.T
        cols.append(ca.vertcat(*[Bm[i, j] * (1.0 if i == j else root2) for i, j in low]))
    C = ca.horzcat(*cols)
    return C.T @ C


class HorizonPlanner:
    """Receding-horizon D-optimal planner of the virtual centre (Planner protocol).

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
        Planner whose step is taken when a solve fails. Default: the greedy D-optimal ascent
        (:class:`optsample.planning.greedy.GreedyDOptimal`) with the same model, formation, noise
        and regularisation, ``v_sat = v_max`` and ``epsilon = fallback_epsilon``.
    fallback_epsilon : float
        The default fallback's gain epsilon of (6.6), > 0.
    name : str
        Planner name (Planner protocol).
    solver_options : dict, optional
        ``{"ipopt": {...}, "sqpmethod": {...}}`` extra nlpsol options per solver.
    jit : bool
        Compile the NLP's functions to C with the system compiler (``gcc``) when the solver is
        built (seconds once; then each Hessian evaluation is several times faster than CasADi's
        virtual machine). Needs a working C compiler.
    sqp_hessian : {"auto", "eigen-reflect", "eigen-clip", "regularize", "gauss-newton",
        "limited-memory"}
        sqpmethod's Hessian (module notes); "auto": eigen-reflect for N <= 10, else regularize.
    sqp_retry : bool
        Retry a failed sqpmethod solve once with the "regularize" Hessian (module notes).
    criterion : {"local", "ED", "maximin"}
        "local" (default): the log det at the estimate, as above. "ED" / "maximin": the robust
        criterion of :mod:`optsample.estimation.robust_design` over ``n_samples`` parameter
        samples (Laplace samples of the fit's covariance, or ``prior_samples``): the mean, or the
        smoothed minimum with ``smoothing``, of the log dets ``log det(F_past(theta_k) + delta I +
        sum_k F_k(x_k; theta_k))``. The samples and their past FIMs are NLP parameters (the
        ``theta`` and ``fim_past`` slices hold all S of them), so the NLP is still built once.
        See docs/robust.md. The fallback stays the local greedy step.
    n_samples, smoothing, robust_seed, max_rel_std, prior_samples
        The robust criterion's samples (see :class:`~optsample.planning.robust_greedy.RobustGreedyDOptimal`).

    Examples
    --------
    Five steps of 5 s from 20 m west of the source, before any sample: the plan respects the
    speed limit and ends with far more information than the start's (the prior-free, regularised
    FIM).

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

    def __init__(self, model, formation: Formation, *, horizon: int = 10, Ts: float, noise_std: float,
                 v_max: float, omega_max: float, wind=None, region=None, no_fly=(),
                 margin: float = 0.0, accel_max: float | None = None,
                 omega_accel_max: float | None = None, effort_weight: float = 1e-3,
                 regularisation: float = 1e-6, solver: str = "ipopt",
                 discretisation: str = "exact", max_iter: int = 100,
                 formation_rotation: str = "fixed", fallback=None, fallback_epsilon: float = 1.0,
                 name: str = "horizon", solver_options: dict | None = None,
                 jit: bool = False, sqp_hessian: str = "auto",
                 sqp_retry: bool = True, criterion: str = "local", n_samples: int = 9,
                 smoothing: float = 10.0, robust_seed: int = 0, max_rel_std: float = 1.0,
                 prior_samples=None) -> None:
        if not isinstance(formation, Formation):
            formation = Formation.from_offsets(formation)
        if int(horizon) != horizon or int(horizon) < 1:
            raise ConfigError(f"horizon must be an integer >= 1, got {horizon}")
        if solver not in SOLVERS:
            raise ConfigError(f"solver must be one of {list(SOLVERS)}, got {solver!r}")
        if discretisation not in DISCRETISATIONS:
            raise ConfigError(
                f"discretisation must be one of {list(DISCRETISATIONS)}, got {discretisation!r}")
        if formation_rotation not in ROTATIONS:
            raise ConfigError(f"formation_rotation must be one of {list(ROTATIONS)}, got "
                              f"{formation_rotation!r}")
        if int(max_iter) < 1:
            raise ConfigError(f"max_iter must be >= 1, got {max_iter}")
        if sqp_hessian not in SQP_HESSIANS:
            raise ConfigError(f"sqp_hessian must be one of {list(SQP_HESSIANS)}, got "
                              f"{sqp_hessian!r}")
        self.model = model
        self.formation = formation
        self.horizon = int(horizon)
        self.Ts = _positive("Ts", Ts)
        self.noise_std = _positive("noise_std", noise_std)
        self.v_max = _positive("v_max", v_max)
        self.omega_max = _positive("omega_max", omega_max)
        self.accel_max = None if accel_max is None else _positive("accel_max", accel_max)
        self.omega_accel_max = (None if omega_accel_max is None
                                else _positive("omega_accel_max", omega_accel_max))
        effort_weight = float(effort_weight)
        if not (np.isfinite(effort_weight) and effort_weight >= 0):
            raise ConfigError(f"effort_weight must be >= 0 and finite, got {effort_weight}")
        self.effort_weight = effort_weight
        self.regularisation = _positive("regularisation", regularisation)
        margin = float(margin)
        if not (np.isfinite(margin) and margin >= 0):
            raise ConfigError(f"margin must be >= 0, got {margin}")
        self.margin = margin
        self.radius = float(np.max(np.linalg.norm(formation.offsets, axis=1)))
        self.bounds = rectangle_bounds(region)
        zones = []
        for k, z in enumerate(no_fly):
            if isinstance(z, NoFlyZone):
                zones.append(z)
            else:
                zz = np.asarray(z, dtype=float).reshape(-1)
                if zz.size != 3:
                    raise ConfigError(f"no_fly[{k}] must be (x, y, radius), got {zz.tolist()}")
                zones.append(NoFlyZone(*zz))
        self.no_fly = tuple(zones)
        self.wind = np.zeros(model.wind_dim) if wind is None else np.asarray(wind, float).reshape(-1)
        if self.wind.size != model.wind_dim:
            raise ConfigError(f"wind must have {model.wind_dim} entries, got {self.wind.size}")
        self.solver_name = solver
        self.discretisation = discretisation
        self.max_iter = int(max_iter)
        self.name = str(name)
        self._solver_options = dict(solver_options or {})
        self.jit = bool(jit)
        if sqp_hessian == "auto":  # measured, see the module notes
            sqp_hessian = "eigen-reflect" if self.horizon <= _REFLECT_MAX_HORIZON else "regularize"
        self.sqp_hessian = sqp_hessian
        self.sqp_retry = bool(sqp_retry)
        self.formation_rotation = formation_rotation
        self.fallback_epsilon = _positive("fallback_epsilon", fallback_epsilon)
        self._fallback = fallback
        self._fallback_built = fallback is not None
        self._warm: np.ndarray | None = None
        self._u_prev = np.zeros(2)
        self._psi: float | None = None
        self._init_robust(criterion, n_samples, smoothing, robust_seed, max_rel_std,
                          prior_samples)
        self._build()

    # ------------------------------------------------------------------ construction
    @property
    def n_params(self) -> int:
        return self.model.n_params

    @property
    def n_agents(self) -> int:
        return self.formation.n_agents

    def _init_robust(self, criterion, n_samples, smoothing, seed, max_rel_std, prior_samples
                     ) -> None:
        from optsample.estimation.robust_design import ROBUST_CRITERIA, standard_draws
        from optsample.planning.robust_greedy import SampleSet

        if criterion not in ROBUST_CRITERIA:
            raise ConfigError(f"criterion must be one of {list(ROBUST_CRITERIA)}, got {criterion!r}")
        self.criterion = criterion
        self.smoothing = _positive("smoothing", smoothing)
        p = self.model.n_params
        if criterion == "local":
            self.n_samples = 1
            self._samples = None
            return
        if self.sqp_hessian == "gauss-newton":
            raise ConfigError("sqp_hessian 'gauss-newton' is for the local criterion only; "
                              f"got it with criterion {criterion!r}")
        if prior_samples is not None:
            ps = np.asarray(prior_samples, dtype=float)
            if ps.ndim != 2 or ps.shape[1] != p or not np.isfinite(ps).all():
                raise ConfigError(f"prior_samples must be a finite (S, {p}) array, got shape "
                                  f"{ps.shape}")
            self.n_samples = int(ps.shape[0])
            draws = None
        else:
            draws = standard_draws(n_samples, p, seed)
            self.n_samples = int(n_samples)
            ps = None
        self._samples = SampleSet(self.model, self.noise_std, draws=draws, prior_samples=ps,
                                  max_rel_std=_positive("max_rel_std", max_rel_std))

    def parameter_layout(self) -> dict[str, tuple[int, int]]:
        """Slices ``{name: (start, stop)}`` of the NLP parameter vector ``p``.

        ``theta`` (p), ``scale`` (p), ``fim_past`` (p*p, scaled FIM of the samples so far,
        column-major, regularisation not included), ``state`` (3: centre X, Y in m, heading in
        rad), ``t`` (1, s: time of the latest sample), ``wind`` (wind_dim, m/s), ``u_prev``
        (2: last applied [v, omega]), ``formation_heading`` (1, rad: the orientation of the
        formation's offsets when ``formation_rotation="fixed"``; unused otherwise).
        """
        p = self.n_params
        S = getattr(self, "n_samples", 1)
        sizes = [("theta", p * S), ("scale", p), ("fim_past", p * p * S), ("state", 3), ("t", 1),
                 ("wind", self.model.wind_dim), ("u_prev", 2), ("formation_heading", 1)]
        out, k = {}, 0
        for key, n in sizes:
            out[key] = (k, k + n)
            k += n
        return out

    def _build(self) -> None:
        graph = self._graph(ca.SX)
        self._nlp = graph["nlp"]
        self._hess_parts = graph["hess_parts"]
        self._g_kinds = graph["g_kinds"]
        self._n_g = int(self._nlp["g"].shape[0])
        U, P = self._nlp["x"], self._nlp["p"]
        self._eval = ca.Function("rhc_eval", [U, P], graph["eval"],
                                 ["u", "p"], ["logdet", "effort", "g", "states", "q"])
        self._solvers: dict[str, ca.Function] = {}
        self._solver = self.solver_function(self.solver_name)

    def _graph(self, sym) -> dict:
        """The NLP's expressions in ``sym`` (``casadi.SX``: every operation inlined, what the
        Python solvers use; ``casadi.MX``: the model's Jacobian stays one mapped Function, so the
        derivatives CasADi generates from it are small (the C export, ``graph="mx"``))."""
        N, p, n_ag = self.horizon, self.n_params, self.n_agents
        layout = self.parameter_layout()
        n_par = layout["formation_heading"][1]
        P = sym.sym("p", n_par)

        def part(key):
            a, b = layout[key]
            return P[a:b]

        theta, scale = part("theta"), part("scale")
        S = self.n_samples
        thetas = [theta[k * p:(k + 1) * p] for k in range(S)]
        fims = part("fim_past")
        F_pasts = [ca.reshape(fims[k * p * p:(k + 1) * p * p], p, p) for k in range(S)]
        state0, t0, wind, u_prev = part("state"), part("t"), part("wind"), part("u_prev")
        psi_f = part("formation_heading")

        U = sym.sym("u", 2 * N)  # [v_1, omega_1, ..., v_N, omega_N]
        step = unicycle_step if self.discretisation == "exact" else unicycle_step_rk4
        offsets = self.formation.offsets
        x = state0
        states = [x]
        q_rows = []
        for k in range(N):
            x = step(x, U[2 * k:2 * k + 2], self.Ts)
            states.append(x)
            psi = x[2] if self.formation_rotation == "heading" else psi_f
            c, s = ca.cos(psi), ca.sin(psi)
            tk = t0 + (k + 1) * self.Ts
            for i in range(n_ag):
                ox, oy = float(offsets[i, 0]), float(offsets[i, 1])
                q_rows.append(ca.horzcat(x[0] + c * ox - s * oy, x[1] + s * ox + c * oy, tk))
        Q = ca.vertcat(*q_rows)  # (N * n_agents, 3)
        F_tots = [0.5 * (Fp + Fp.T) + self.regularisation * sym.eye(p)
                  + fim_expression(self.model, Q, th, wind, noise_std=self.noise_std, scale=scale)
                  for th, Fp in zip(thetas, F_pasts)]
        if sym is ca.SX:
            lds = [logdet_expression(F) for F in F_tots]
        else:  # one SX Function of the 7 x 7 matrix: its derivatives stay small functions too
            Fs = ca.SX.sym("F", p, p)
            ld_fn = ca.Function("rhc_logdet", [Fs], [logdet_expression(Fs)])
            lds = [ld_fn(F) for F in F_tots]
        F_tot = F_tots[0]
        if S == 1:
            logdet = lds[0]
        elif self.criterion == "ED":
            logdet = sum(lds) / S
        else:  # smoothed minimum, shifted by the estimate's log det (docs/robust.md)
            acc = sum(ca.exp(-self.smoothing * (ld - lds[0])) for ld in lds) / S
            logdet = lds[0] - ca.log(acc) / self.smoothing
        V = U[0::2] / self.v_max
        W = U[1::2] / self.omega_max
        effort = self.effort_weight / N * (ca.sumsqr(V) + ca.sumsqr(W))
        X = ca.horzcat(*states).T  # (N + 1, 3)

        g, g_kinds = [], []
        g.append(ca.vec(X[1:, 0:2].T))  # X_1, Y_1, X_2, ... (2N)
        g_kinds.append(("region", 2 * N))
        for z in self.no_fly:
            g.append((X[1:, 0] - z.x) ** 2 + (X[1:, 1] - z.y) ** 2)
            g_kinds.append(("no_fly", N))
        if self.accel_max is not None or self.omega_accel_max is not None:
            prev = ca.vertcat(u_prev, U[:-2])
            g.append(U - prev)
            g_kinds.append(("accel", 2 * N))
        G = ca.vertcat(*g)
        return {"nlp": {"x": U, "p": P, "f": -(logdet - effort), "g": G},
                "hess_parts": (U, P, F_tot, effort), "g_kinds": g_kinds,
                "eval": [logdet, effort, G, X, Q]}

    def solver_function(self, solver: str = "sqpmethod", *, name: str | None = None,
                        graph: str = "sx") -> ca.Function:
        """The CasADi ``nlpsol`` Function of this planner's NLP (built once per solver, cached).

        Parameters
        ----------
        solver : {"ipopt", "sqpmethod"}
            ``"sqpmethod"`` uses ``qrqp`` for its QPs (exact Hessian, regularised): the combination
            the C export can carry whole (export it as ``osm_rhc``).
        name : str, optional
            The Function's name (default ``"rhc_ipopt"`` / ``"rhc_sqp"``).
        graph : {"sx", "mx"}
            The NLP's expressions: ``"sx"`` (default) inlines every operation (fastest from
            Python); ``"mx"`` keeps the model's Jacobian as one Function mapped over the samples,
            so the Hessian CasADi derives is a few small functions called in loops instead of
            megabytes of unrolled code: what the C export (``osm_rhc``) uses. The same NLP: the
            solvers take the same steps up to rounding.

        Returns
        -------
        casadi.Function
            ``(x0[2N], p[P], lbx, ubx, lbg, ubg, lam_x0, lam_g0) -> (x, f, g, lam_x, lam_g, lam_p)``
            with ``x = [v_1, omega_1, ..., v_N, omega_N]``, ``p`` laid out as
            :meth:`parameter_layout` (fill it with :meth:`parameters`), ``f = -(log det - effort)``,
            bounds from :meth:`control_bounds` and :meth:`constraint_bounds`; sqpmethod's ``lam_p`` is
            NaN (not computed).
        """
        return self._solver_function(solver, name, self.sqp_hessian, graph)

    def _solver_function(self, solver: str, name: str | None, hessian: str,
                         graph: str = "sx") -> ca.Function:
        if solver not in SOLVERS:
            raise ConfigError(f"solver must be one of {list(SOLVERS)}, got {solver!r}")
        if graph not in ("sx", "mx"):
            raise ConfigError(f"graph must be 'sx' or 'mx', got {graph!r}")
        key = (f"{solver}:{name}:{graph}"
               + (f":{hessian}" if solver == "sqpmethod" else ""))
        if key in self._solvers:
            return self._solvers[key]
        if solver == "ipopt":
            opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                    "ipopt.max_iter": self.max_iter, "ipopt.tol": 1e-6,
                    "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
                    # every solve starts near a solution (the shifted previous plan): a small
                    # initial barrier parameter saves about a third of the iterations
                    "ipopt.mu_init": 1e-3,
                    "error_on_fail": False}
        else:
            opts = {"qpsol": "qrqp", "print_time": False, "print_header": False,
                    "print_iteration": False, "print_status": False,
                    "qpsol_options": {"print_iter": False, "print_header": False,
                                      "print_info": False, "error_on_fail": False},
                    "max_iter": self.max_iter, "tol_pr": 1e-6, "tol_du": 1e-6,
                    "calc_lam_p": False,
                    "error_on_fail": False}
            if hessian == "gauss-newton":
                opts["hess_lag"] = self._gauss_newton_function()
            elif hessian == "limited-memory":
                opts["hessian_approximation"] = "limited-memory"
            else:
                opts.update({"convexify_strategy": hessian,
                             "convexify_margin": _CONVEXIFY_MARGIN,
                             # the eigen-decomposition's QR sweeps: the default 200 runs out on
                             # the N = 10 Hessian (20 x 20, eigenvalues clustered near the
                             # effort's curvature); CasADi's own sqpmethod then goes on with a
                             # half-transformed matrix, the generated C returns an error
                             "max_iter_eig": _MAX_ITER_EIG})
        if self.jit:
            # compile the NLP's functions (the Hessian of the Lagrangian dominates a solve) to C
            opts.update({"jit": True, "compiler": "shell",
                         "jit_options": {"flags": ["-O1"], "verbose": False}})
        opts.update(self._solver_options.get(solver, {}))
        nlp = self._nlp if graph == "sx" else self._graph(ca.MX)["nlp"]
        fn = ca.nlpsol(name or ("rhc_ipopt" if solver == "ipopt" else "rhc_sqp"), solver,
                       nlp, opts)
        self._solvers[key] = fn
        return fn

    def _gauss_newton_function(self) -> ca.Function:
        """sqpmethod's ``hess_lag``: ``lam_f`` times the Gauss--Newton Hessian of ``-log det``
        (:func:`gauss_newton_logdet_hessian`) plus the exact Hessian of the effort term; the
        constraints' curvature is left out. Symmetric PSD (dense ``2N x 2N``)."""
        U, P, F_tot, effort = self._hess_parts
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", self._n_g)
        H = gauss_newton_logdet_hessian(F_tot, U) + ca.hessian(effort, U)[0]
        H = ca.densify(0.5 * (H + H.T))
        return ca.Function("rhc_hess_gn", [U, P, lam_f, lam_g], [lam_f * H],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    # ------------------------------------------------------------------ numeric helpers
    def parameters(self, state, t: float, theta_hat, fim, *, wind=None, u_prev=None,
                   scale=None, formation_heading: float = 0.0, theta_samples=None,
                   fim_samples=None) -> np.ndarray:
        """The NLP parameter vector (layout :meth:`parameter_layout`).

        Parameters
        ----------
        state : (3,) centre [X, Y, psi] in m, m, rad.
        t : time of the latest sample, s.
        theta_hat : (p,) current estimate (eq. (3.9) order).
        fim : (p, p) FIM of the samples so far at ``theta_hat``, UNSCALED (it is scaled here).
        wind : (2,) m/s, default the planner's.
        u_prev : (2,) last applied [v, omega], default zeros.
        scale : (p,) parameter scale, default ``parameter_scale(model, theta_hat)``.
        formation_heading : orientation of the formation's offsets, rad (``"fixed"`` rotation).
        theta_samples, fim_samples : (S, p) and (S, p, p) unscaled, the robust criterion's
            parameter samples and the past samples' FIM at each (needed when S > 1).
        """
        p = self.n_params
        th = np.asarray(theta_hat, dtype=float).reshape(-1)
        if th.size != p:
            raise ConfigError(f"theta_hat must have {p} entries, got {th.size}")
        s = parameter_scale(self.model, th) if scale is None else np.asarray(scale, float)
        F = np.zeros((p, p)) if fim is None else np.asarray(fim, dtype=float)
        if F.shape != (p, p):
            raise ConfigError(f"fim must have shape ({p}, {p}), got {F.shape}")
        Fs = scale_fim(F, s)
        x0 = np.asarray(state, dtype=float).reshape(-1)
        if x0.size != 3:
            raise ConfigError(f"state must be [X, Y, heading], got {x0.size} entries")
        w = self.wind if wind is None else np.asarray(wind, dtype=float).reshape(-1)
        up = np.zeros(2) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(-1)
        if self.n_samples > 1:
            if theta_samples is None or fim_samples is None:
                raise ConfigError(f"criterion {self.criterion!r} needs theta_samples and "
                                  f"fim_samples ({self.n_samples} each)")
            ths = np.asarray(theta_samples, dtype=float)
            fss = np.asarray(fim_samples, dtype=float)
            if ths.shape != (self.n_samples, p) or fss.shape != (self.n_samples, p, p):
                raise ConfigError(f"theta_samples must be ({self.n_samples}, {p}) and fim_samples "
                                  f"({self.n_samples}, {p}, {p}), got {ths.shape} and {fss.shape}")
            th = ths.reshape(-1)
            Fvec = np.concatenate([scale_fim(Fk, s).reshape(-1, order="F") for Fk in fss])
        else:
            Fvec = Fs.reshape(-1, order="F")
        return np.concatenate([th, s, Fvec, x0, [float(t)], w, up, [float(formation_heading)]])

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lbx, ubx)`` of the controls, (2N,) each: ``+-v_max``, ``+-omega_max``."""
        ub = np.tile([self.v_max, self.omega_max], self.horizon)
        return -ub, ub

    def constraint_bounds(self, state, *, drop_unreachable: bool = True
                          ) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)`` of the region, no-fly and acceleration constraints for a start ``state``.

        A bound the start itself violates is relaxed to the start's value (see module notes). A
        region or no-fly bound of step ``k`` further from the start than ``k v_max Ts`` (the most
        the centre can travel) is returned as ``-inf``/``+inf``: it cannot be active, and
        ``qrqp`` cycles on such far rows (see module notes). ``drop_unreachable=False`` keeps
        every bound finite (the bounds the ``regularize`` retry is given).
        """
        N = self.horizon
        m = self.margin + self.radius
        x0, y0, x1, y1 = self.bounds
        cx, cy = float(state[0]), float(state[1])
        lo = np.array([min(x0 + m, cx), min(y0 + m, cy)])
        hi = np.array([max(x1 - m, cx), max(y1 - m, cy)])
        # |centre_k - centre_0| <= k v_max Ts (exact step and RK4 alike): a bound further away
        # than that cannot be active, so it is dropped (+-inf: the same feasible set), which
        # keeps qrqp from cycling on far, irrelevant rows (module notes)
        reach = (np.arange(1, N + 1) * self.v_max * self.Ts * (1.0 + _REACH_SLACK)
                 + _REACH_SLACK)[:, None]
        c = np.array([cx, cy])
        if not drop_unreachable:
            reach = np.full_like(reach, np.inf)
        lbg = [np.where(c - lo > reach, -np.inf, lo).reshape(-1)]
        ubg = [np.where(hi - c > reach, np.inf, hi).reshape(-1)]
        for z in self.no_fly:
            need = (z.radius + m) ** 2
            have = (cx - z.x) ** 2 + (cy - z.y) ** 2
            far = np.sqrt(have) - (z.radius + m) > reach[:, 0]
            lbg.append(np.where(far, -np.inf, min(need, have)))
            ubg.append(np.full(N, np.inf))
        if self.accel_max is not None or self.omega_accel_max is not None:
            a = np.inf if self.accel_max is None else self.accel_max * self.Ts
            b = np.inf if self.omega_accel_max is None else self.omega_accel_max * self.Ts
            lim = np.tile([a, b], N)
            lbg.append(-lim)
            ubg.append(lim)
        return np.concatenate(lbg), np.concatenate(ubg)

    def evaluate(self, controls, params) -> dict:
        """Objective parts, constraints and rollout of ``controls`` ((N, 2) or (2N,)) at ``params``."""
        u = np.asarray(controls, dtype=float).reshape(-1)
        out = self._eval(u, params)
        return {"logdet": float(out[0]), "effort": float(out[1]),
                "g": np.asarray(out[2]).reshape(-1), "states": np.asarray(out[3]),
                "q": np.asarray(out[4])}

    def _violation(self, g, lbg, ubg) -> float:
        if g.size == 0:
            return 0.0
        with np.errstate(invalid="ignore"):
            v = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
        return float(np.max(v))

    def _primitives(self) -> dict[str, np.ndarray]:
        N, vm, wm = self.horizon, self.v_max, self.omega_max
        prims = {"straight": (vm, 0.0), "back": (-vm, 0.0), "left": (vm, 0.5 * wm),
                 "right": (vm, -0.5 * wm), "half": (0.5 * vm, 0.0), "stop": (0.0, 0.0)}
        return {k: np.tile(v, N) for k, v in prims.items()}

    def _initial_guess(self, params, lbg, ubg, initial_guess) -> tuple[np.ndarray, str]:
        lbx, ubx = self.control_bounds()
        cands: dict[str, np.ndarray] = {}
        if initial_guess is not None:
            u = np.asarray(initial_guess, dtype=float).reshape(-1)
            if u.size != 2 * self.horizon:
                raise ConfigError(f"initial_guess must have {self.horizon} x 2 controls, got {u.size}")
            return np.clip(u, lbx, ubx), "given"
        if self._warm is not None:
            cands["warm"] = self._warm
        cands.update(self._primitives())
        best, best_key, best_val = None, "", -np.inf
        for key, u in cands.items():
            ev = self.evaluate(u, params)
            val = ev["logdet"] - ev["effort"]
            if self._violation(ev["g"], lbg, ubg) > _FEAS_TOL or not np.isfinite(val):
                continue
            if val > best_val + 1e-9 * max(1.0, abs(best_val)):
                best, best_key, best_val = u, key, val
        if best is None:  # nothing feasible: let the solver restore feasibility from a stop
            return cands.get("warm", np.zeros(2 * self.horizon)), "warm" if "warm" in cands else "stop"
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
            # one rule for every solve (optsample.solver_status): Ipopt's
            # "Solved_To_Acceptable_Level" is an unconverged stop, used below only as a feasible
            # improvement like any other; sqpmethod's "Solve_Succeeded" with success False
            # (casadi 3.8.2 after an eigen-* convexification) has converged
            converged = solve_converged(stats)
            n_iter = int(stats.get("iter_count", stats.get("n_iter", -1)))
        elapsed = time.perf_counter() - tic
        u = np.clip(u, lbx, ubx)  # solvers may overshoot bounds by their tolerance
        ev = self.evaluate(u, params)
        viol = self._violation(ev["g"], lbg, ubg)
        val = ev["logdet"] - ev["effort"]
        ok = bool(np.all(np.isfinite(u)) and np.isfinite(val) and viol <= 1e3 * _FEAS_TOL)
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
        params = self.parameters(state, t, theta_hat, fim, wind=wind, u_prev=up,
                                 formation_heading=formation_heading,
                                 theta_samples=theta_samples, fim_samples=fim_samples)
        lbx, ubx = self.control_bounds()
        lbg, ubg = self.constraint_bounds(state)
        u0, start = self._initial_guess(params, lbg, ubg, initial_guess)
        ev0 = self.evaluate(u0, params)
        f0 = ev0["logdet"] - ev0["effort"]
        feasible0 = self._violation(ev0["g"], lbg, ubg) <= _FEAS_TOL
        name = solver or self.solver_name
        fn = self._solver if solver is None else self.solver_function(solver)
        run = self._run(fn, u0, params, lbx, ubx, lbg, ubg, f0, feasible0)
        retried = ""
        if (not run["success"] and name == "sqpmethod" and self.sqp_retry
                and self.sqp_hessian != "regularize"):
            # the eigen-reflect SQP failed (a qrqp QP that cycles, an infeasible iterate): retry
            # from the same start with the slow but robust Gershgorin-regularised Hessian
            first = run
            lbg_all, ubg_all = self.constraint_bounds(state, drop_unreachable=False)
            run = self._run(self._solver_function("sqpmethod", None, "regularize"), u0, params,
                            lbx, ubx, lbg_all, ubg_all, f0, feasible0)
            run["elapsed"] += first["elapsed"]
            run["n_iter"] += max(first["n_iter"], 0)
            retried = f" (after {self.sqp_hessian}: {first['status']}; retried with regularize)"
        u, ev, val, viol = run["u"], run["ev"], run["val"], run["viol"]
        success, status, n_iter, elapsed = (run["success"], run["status"], run["n_iter"],
                                            run["elapsed"])
        p = self.n_params
        a, _ = self.parameter_layout()["fim_past"]
        Fp = params[a:a + p * p].reshape(p, p, order="F")  # the estimate's (first) sample
        lp, _ = logdet_spd(0.5 * (Fp + Fp.T) + self.regularisation * np.eye(p))
        N = self.horizon
        q = ev["q"].reshape(N, self.n_agents, 3)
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
                self.model, self.noise_std, draws=self._samples.draws,
                prior_samples=self._samples.prior_samples, max_rel_std=self._samples.max_rel_std)

    def _shift(self, u: np.ndarray) -> np.ndarray:
        uu = u.reshape(self.horizon, 2)
        return np.vstack([uu[1:], uu[-1:]]).reshape(-1)

    def fallback(self):
        """The planner used when a solve fails (built on first use, see ``fallback``)."""
        if not self._fallback_built:
            self._fallback_built = True
            from optsample.planning.greedy import GreedyDOptimal

            self._fallback = GreedyDOptimal(
                model=self.model, formation=self.formation, noise_std=self.noise_std,
                epsilon=self.fallback_epsilon, v_sat=self.v_max, Ts=self.Ts,
                regularisation=self.regularisation)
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
            velocity = (sol.states[1, :2] - sol.states[0, :2]) / self.Ts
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
            x = unicycle_step_numpy(x, u.reshape(1, 2), self.Ts)
            out.append(x[0])
        return np.array(out)
