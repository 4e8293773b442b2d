"""The exported ``osm_*`` CasADi functions: one builder per function, in :data:`BUILDERS`.

Each builder takes a :class:`_Build` (the model, the batch size ``N``, the agents ``A``, ...) and
returns one ``casadi.Function`` under its public name, or raises :class:`_Skip` with the reason
it cannot be exported for this model. :func:`export_functions` runs them in order.

Builders ``map`` the model's single-point Jacobian over the batch (a loop in C); the ``p x p``
log det and solve use :func:`optsample.estimation.ldl.ldl` with a positivity flag, so a singular
FIM gives ``-inf`` (and a zero gradient), never NaN. Notes: docs/codegen.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from optsample.checks import integer
from optsample.errors import ConfigError
from optsample.estimation.ldl import ldl
from optsample.models import PlumeModel, plume_model

#: Default number of samples in one batch of ``osm_fim`` and ``osm_gn_step``.
DEFAULT_BATCH_SIZE = 256
#: Default number of agents (sensor points) in ``osm_logdet_fim_grad``.
DEFAULT_N_AGENTS = 4
#: Default number of parameter samples of ``osm_robust_logdet_grad`` (the estimate and 4
#: antithetic pairs, as the robust planners' default).
DEFAULT_ROBUST_SAMPLES = 9

#: Defaults of the receding-horizon NLP baked into ``osm_rhc`` (see :func:`rhc_planner`).
RHC_DEFAULTS: dict[str, float] = {
    "horizon": 5,            # N steps; the C grows with N (N = 5: ~0.9 MB, N = 10: ~1.8 MB)
    "Ts": 1.0,               # s, one planned step = one sample per agent
    "noise_std": 1.0,        # concentration units, (6.2)
    "v_max": 1.0,            # m/s
    "omega_max": 0.5,        # rad/s
    "formation_radius": 5.0,  # m, regular polygon (a line for fewer than 3 agents)
    "effort_weight": 1e-3,
    "regularisation": 1e-6,
    "max_iter": 100,
}


# ---------------------------------------------------------------------------------------------
# small dense linear algebra in SX (p is 5..11), through the shared LDL^T
# ---------------------------------------------------------------------------------------------
def _safe_ldl(a: ca.SX) -> tuple[list, list, ca.SX]:
    """``a = L diag(d) L^T`` (:func:`ldl`), the pivots with non-positive ones replaced by 1 (so
    a log det stays finite) and the flag ``ok`` (1 when every pivot is > 0: ``a`` numerically
    positive definite). The Cholesky factor is ``L diag(sqrt(d))``."""
    L, d = ldl(a)
    ok, safe = ca.SX(1), []
    for dj in d:
        good = dj > 0
        ok = ca.logic_and(ok, good)
        safe.append(ca.if_else(good, dj, 1))
    return L, safe, ok


def _logdet_function(p: int) -> ca.Function:
    """``osm_logdet(F[p x p]) -> (logdet, ok)``: ``sum log d_j`` of the LDL^T pivots, ``-inf``
    when ``F`` is not positive definite (never ``det`` of a symbolic matrix)."""
    f = ca.SX.sym("F", p, p)
    _, d, ok = _safe_ldl(f)
    logdet = ca.if_else(ok, sum((ca.log(dj) for dj in d), ca.SX(0)), -math.inf)
    return ca.Function("osm_logdet", [f], [logdet, ok], ["F"], ["logdet", "ok"])


def _spd_solve_function(p: int) -> ca.Function:
    """``osm_spd_solve(A[p x p], b[p]) -> (x, ok)``: ``A x = b`` through ``A = L D L^T``;
    ``x = 0`` and ``ok = 0`` when ``A`` is not positive definite."""
    a, b = ca.SX.sym("A", p, p), ca.SX.sym("b", p)
    L, d, ok = _safe_ldl(a)
    z = []
    for i in range(p):  # L z = b, L unit lower-triangular
        z.append(b[i] - sum((L[i][k] * z[k] for k in range(i)), ca.SX(0)))
    x = [ca.SX(0)] * p
    for i in reversed(range(p)):  # D L^T x = z
        x[i] = z[i] / d[i] - sum((L[k][i] * x[k] for k in range(i + 1, p)), ca.SX(0))
    x = ca.if_else(ok, ca.vertcat(*x), ca.DM.zeros(p))
    return ca.Function("osm_spd_solve", [a, b], [x, ok], ["A", "b"], ["x", "ok"])


# ---------------------------------------------------------------------------------------------
# what the builders share
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ExportedFunctions:
    """The CasADi functions that become the C library, with what the header needs to say.

    Attributes
    ----------
    functions : mapping of str to casadi.Function
        ``{"osm_plume": ..., ...}`` in :data:`FUNCTION_NAMES` order (those that exist).
    skipped : mapping of str to str
        Functions not exported, with the reason (e.g. ``osm_rhc`` when not requested).
    model : PlumeModel
    batch_size : int
        ``N`` of ``osm_fim`` and ``osm_gn_step``.
    n_agents : int
        ``A`` of ``osm_logdet_fim_grad``.
    rhc_info : mapping
        What the planner reported about ``osm_rhc`` (horizon, solver), empty when not exported.
    """

    functions: Mapping[str, ca.Function]
    skipped: Mapping[str, str]
    model: PlumeModel
    batch_size: int
    n_agents: int
    rhc_info: Mapping[str, object] = field(default_factory=dict)


class _Skip(Exception):
    """Raised by a builder whose function cannot be exported; the message says why."""


@dataclass(eq=False)
class _Build:
    """The inputs of every builder, and the pieces two builders share (built once: a CasADi
    Function used by two exported ones must be one object, or the C would define it twice)."""

    model: PlumeModel
    batch_size: int
    n_agents: int
    robust_samples: int
    include_rhc: bool
    rhc_options: Mapping[str, float] | None
    rhc_info: dict = field(default_factory=dict)

    @cached_property
    def plume_jac(self) -> ca.Function:
        mdl = self.model
        q = ca.SX.sym("q", mdl.q_dim)
        th = ca.SX.sym("theta", mdl.n_params)
        w = ca.SX.sym("wind", mdl.wind_dim)
        c, j = mdl.jacobian_function(q, th, w)
        return ca.Function("osm_plume_jac", [q, th, w], [c, j], ["q", "theta", "wind"],
                           ["c", "dc_dtheta"])

    @cached_property
    def logdet(self) -> ca.Function:
        return _logdet_function(self.model.n_params)

    def planar(self) -> None:
        """Raise :class:`_Skip` unless the model samples planar ``[x, y, t]`` points."""
        mdl = self.model
        if tuple(mdl.q_names) != ("x", "y", "t"):
            raise _Skip(f"model {mdl.name!r} samples {list(mdl.q_names)}, not planar [x, y, t] "
                        "points around a formation centre")

    def scaled_jacobian(self, q, theta, scale, n: int):
        """``(c (1, n), J_s (p, n))``: the model and ``diag(s) dc/dtheta`` at the columns of ``q``."""
        p = self.model.n_params
        c, j = self.plume_jac.map(n, "serial")(q, theta, self.wind)
        return c, ca.reshape(j, p, n) * ca.repmat(scale, 1, n)

    @cached_property
    def wind(self) -> ca.MX:
        return ca.MX.sym("wind", self.model.wind_dim)

    def agents(self):
        """Symbols of the formation's next samples and their points ``q`` (3, A)."""
        n_ag = self.n_agents
        centre, offsets, t = ca.MX.sym("centre", 2), ca.MX.sym("offsets", 2, n_ag), ca.MX.sym("t")
        q = ca.vertcat(ca.repmat(centre, 1, n_ag) + offsets, ca.repmat(t, 1, n_ag))
        return centre, offsets, t, q


# ---------------------------------------------------------------------------------------------
# one builder per exported function
# ---------------------------------------------------------------------------------------------
def _plume(b: _Build) -> ca.Function:
    """The model's own SX expression under its public name, eq. (3.7)."""
    mdl = b.model
    q = ca.SX.sym("q", mdl.q_dim)
    th = ca.SX.sym("theta", mdl.n_params)
    w = ca.SX.sym("wind", mdl.wind_dim)
    return ca.Function("osm_plume", [q, th, w], [mdl.function(q, th, w)],
                       ["q", "theta", "wind"], ["c"])


def _plume_jac(b: _Build) -> ca.Function:
    return b.plume_jac


def _fim(b: _Build) -> ca.Function:
    """Eq. (6.2) of a weighted batch, in scaled parameters."""
    mdl, n = b.model, b.batch_size
    q, th = ca.MX.sym("q", mdl.q_dim, n), ca.MX.sym("theta", mdl.n_params)
    sig, scale = ca.MX.sym("noise_std"), ca.MX.sym("scale", mdl.n_params)
    weight = ca.MX.sym("weight", n)
    _, js = b.scaled_jacobian(q, th, scale, n)
    fim = ca.mtimes(js * ca.repmat(weight.T, mdl.n_params, 1), js.T) / sig**2
    return ca.Function("osm_fim", [q, th, b.wind, sig, scale, weight], [fim],
                       ["q", "theta", "wind", "noise_std", "scale", "weight"], ["fim"])


def _logdet_fim_grad(b: _Build) -> ca.Function:
    """``log det(F_past + sum_i F(chi + offset_i, t))`` and its gradient in chi, eq. (6.5)."""
    b.planar()
    p = b.model.n_params
    centre, offsets, t, q = b.agents()
    fim_past, th = ca.MX.sym("fim_past", p, p), ca.MX.sym("theta", p)
    sig, scale = ca.MX.sym("noise_std"), ca.MX.sym("scale", p)
    _, js = b.scaled_jacobian(q, th, scale, b.n_agents)
    logdet, ok = b.logdet(fim_past + ca.mtimes(js, js.T) / sig**2)
    grad = ca.if_else(ok, ca.gradient(logdet, centre), ca.DM.zeros(2))
    return ca.Function(
        "osm_logdet_fim_grad", [centre, offsets, t, th, b.wind, sig, scale, fim_past],
        [logdet, grad, ok],
        ["centre", "offsets", "t", "theta", "wind", "noise_std", "scale", "fim_past"],
        ["logdet", "grad_centre", "ok"])


def _robust_logdet_grad(b: _Build) -> ca.Function:
    """The same at S parameter samples, combined as their mean (ED) and their smoothed minimum
    (maximin), with the gradients (docs/robust.md)."""
    b.planar()
    p, S = b.model.n_params, b.robust_samples
    centre, offsets, t, q = b.agents()
    ths, fps = ca.MX.sym("thetas", p, S), ca.MX.sym("fim_pasts", p, p * S)
    sig, scale, beta = ca.MX.sym("noise_std"), ca.MX.sym("scale", p), ca.MX.sym("smoothing")
    lds = []
    for k in range(S):
        _, js = b.scaled_jacobian(q, ths[:, k], scale, b.n_agents)
        lds.append(b.logdet(fps[:, k * p:(k + 1) * p] + ca.mtimes(js, js.T) / sig**2)[0])
    lds_v = ca.vertcat(*lds)
    j_ed = ca.sum1(lds_v) / S
    j_mm = lds[0] - ca.log(ca.sum1(ca.exp(-beta * (lds_v - lds[0]))) / S) / beta
    return ca.Function(
        "osm_robust_logdet_grad", [centre, offsets, t, ths, b.wind, sig, scale, fps, beta],
        [j_ed, ca.gradient(j_ed, centre), j_mm, ca.gradient(j_mm, centre), lds_v],
        ["centre", "offsets", "t", "thetas", "wind", "noise_std", "scale", "fim_pasts",
         "smoothing"],
        ["ed", "grad_ed", "maximin", "grad_maximin", "logdets"])


def _normal_equations(b: _Build):
    """Symbols and the scaled Gauss-Newton normal equations ``(A, g, cost)`` of one batch."""
    mdl, n = b.model, b.batch_size
    th, q = ca.MX.sym("theta", mdl.n_params), ca.MX.sym("q", mdl.q_dim, n)
    y, w, scale = ca.MX.sym("y", n), ca.MX.sym("weight", n), ca.MX.sym("scale", mdl.n_params)
    c, js = b.scaled_jacobian(q, th, scale, n)
    r = c.T - y
    jw = js * ca.repmat(w.T, mdl.n_params, 1)
    return [th, q, y, w, b.wind, scale], (ca.mtimes(jw, js.T), ca.mtimes(jw, r),
                                          0.5 * ca.dot(w, r * r))


def _gn_step(b: _Build) -> ca.Function:
    """One Levenberg-Marquardt-damped Gauss-Newton step in scaled parameters."""
    args, (a_mat, g_vec, cost) = _normal_equations(b)
    mu = ca.MX.sym("damping")
    dz, ok = _spd_solve_function(b.model.n_params)(a_mat + mu * ca.diag(ca.diag(a_mat)), -g_vec)
    th_next = args[0] + args[5] * dz
    return ca.Function("osm_gn_step", [*args, mu], [th_next, cost, g_vec, ok],
                       ["theta", "q", "y", "weight", "wind", "scale", "damping"],
                       ["theta_next", "cost", "gradient", "ok"])


def _gn_normal(b: _Build) -> ca.Function:
    """The step's normal equations, summable over batches (more than N samples)."""
    args, (a_mat, g_vec, cost) = _normal_equations(b)
    return ca.Function("osm_gn_normal", args, [a_mat, g_vec, cost],
                       ["theta", "q", "y", "weight", "wind", "scale"],
                       ["normal", "gradient", "cost"])


def _rhc(b: _Build) -> ca.Function:
    """The planner's sqpmethod + qrqp solver, from its NLP written with MX (compact C)."""
    if not b.include_rhc:
        raise _Skip("not requested (include_rhc=False)")
    b.planar()
    planner, opts = rhc_planner(b.model, b.n_agents, b.rhc_options)
    fn = planner.solver_function("sqpmethod", graph="mx")
    b.rhc_info.update(opts)
    b.rhc_info.update({"layout": planner.parameter_layout(),
                       "offsets": np.asarray(planner.formation.offsets).tolist(),
                       "n_g": int(fn.sparsity_in("lbg").numel()),
                       "region_margin": float(planner.margin + planner.radius)})
    return _renamed(fn, "osm_rhc")


#: The exported functions, name -> builder, in the order they appear in the library.
BUILDERS: dict[str, Callable[[_Build], ca.Function]] = {
    "osm_plume": _plume,
    "osm_plume_jac": _plume_jac,
    "osm_fim": _fim,
    "osm_logdet_fim_grad": _logdet_fim_grad,
    "osm_robust_logdet_grad": _robust_logdet_grad,
    "osm_gn_step": _gn_step,
    "osm_gn_normal": _gn_normal,
    "osm_rhc": _rhc,
}
FUNCTION_NAMES = tuple(BUILDERS)


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` under the symbol ``name`` (an MX wrapper calling it, same inputs and outputs)."""
    if f.name() == name:
        return f
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def rhc_planner(model: PlumeModel, n_agents: int = DEFAULT_N_AGENTS,
                rhc_options: Mapping[str, float] | None = None):
    """The :class:`optsample.planning.horizon.HorizonPlanner` whose sqpmethod solver ``osm_rhc`` is.

    Parameters
    ----------
    model : PlumeModel
    n_agents : int
        Agents of the formation (a regular polygon of radius ``formation_radius``, or a line of
        that spacing for fewer than 3).
    rhc_options : mapping, optional
        Overrides of :data:`RHC_DEFAULTS`.

    Returns
    -------
    (HorizonPlanner, dict)
        The planner and the options it was built with.

    Raises
    ------
    ConfigError
        On an unknown option.
    """
    opts = dict(RHC_DEFAULTS)
    for key, value in dict(rhc_options or {}).items():
        if key not in RHC_DEFAULTS:
            raise ConfigError(f"rhc option {key!r} is unknown; options are {list(RHC_DEFAULTS)}")
        opts[key] = value
    from optsample.planning.horizon import HorizonPlanner
    from optsample.robots import Formation

    n_ag = integer("n_agents", n_agents, 1)
    radius = float(opts["formation_radius"])
    formation = (Formation.polygon(n_ag, radius) if n_ag >= 3
                 else Formation.line(n_ag, radius))
    planner = HorizonPlanner(
        model, formation, horizon=integer("rhc horizon", opts["horizon"], 1), Ts=opts["Ts"],
        noise_std=opts["noise_std"], v_max=opts["v_max"], omega_max=opts["omega_max"],
        region=(-1e6, -1e6, 1e6, 1e6), effort_weight=opts["effort_weight"],
        regularisation=opts["regularisation"], solver="sqpmethod",
        max_iter=integer("rhc max_iter", opts["max_iter"], 1))
    return planner, opts


def export_functions(model: str | PlumeModel = "advection-diffusion-2d", *,
                     batch_size: int = DEFAULT_BATCH_SIZE, n_agents: int = DEFAULT_N_AGENTS,
                     include_rhc: bool = True,
                     rhc_options: Mapping[str, float] | None = None,
                     model_options: Mapping[str, object] | None = None,
                     robust_samples: int = DEFAULT_ROBUST_SAMPLES) -> ExportedFunctions:
    """Build the ``osm_*`` CasADi functions of a model, once (every builder of :data:`BUILDERS`).

    Parameters
    ----------
    model : str or PlumeModel
        A registered model name (see :func:`optsample.models.plume_model`) or a model.
    batch_size : int
        ``N``, the fixed number of samples of ``osm_fim`` and ``osm_gn_step`` (>= 1).
    n_agents : int
        ``A``, the number of sensor points of ``osm_logdet_fim_grad`` (>= 1).
    include_rhc : bool
        Ask the receding-horizon planner for its solver and export it as ``osm_rhc``.
    rhc_options : mapping, optional
        Overrides of :data:`RHC_DEFAULTS` (horizon, Ts, noise_std, limits, formation radius).
    model_options : mapping, optional
        Options passed to :func:`plume_model` with a model name.
    robust_samples : int
        ``S``, the parameter samples of ``osm_robust_logdet_grad`` (>= 1).

    Returns
    -------
    ExportedFunctions
    """
    if isinstance(model, str):
        model = plume_model(model, **dict(model_options or {}))
    elif not isinstance(model, PlumeModel):
        raise ConfigError(f"model must be a model name or a PlumeModel, got {model!r}")
    b = _Build(model=model, batch_size=integer("batch_size", batch_size, 1),
               n_agents=integer("n_agents", n_agents, 1),
               robust_samples=integer("robust_samples", robust_samples, 1),
               include_rhc=bool(include_rhc), rhc_options=rhc_options)
    funcs: dict[str, ca.Function] = {}
    skipped: dict[str, str] = {}
    for name, builder in BUILDERS.items():
        try:
            funcs[name] = builder(b)
        except _Skip as why:
            skipped[name] = str(why)
    return ExportedFunctions(functions=funcs, skipped=skipped, model=model,
                             batch_size=b.batch_size, n_agents=b.n_agents,
                             rhc_info=dict(b.rhc_info))
