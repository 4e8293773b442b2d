"""C export of the symbolic functions and solvers: ``optsample codegen``.

:func:`generate` writes a self-contained C99 library into a folder:

* ``optsample_gen.c`` -- CasADi's generated code (``casadi.CodeGenerator``, symbols prefixed so
  the public functions are the ``osm_*`` names), followed by plain-array wrappers ``osm_*_eval``;
* ``optsample_gen.h`` -- a documented header: every function's inputs and outputs (names, shapes,
  memory order, units), the model's sizes and parameter names as macros, then CasADi's declarations;
* ``optsample_gen_rhc.c`` -- only when ``osm_rhc`` is exported: the solver in its own translation
  unit, built with ``-O1`` (:data:`RHC_CFLAGS`) into the same library. It comes from the
  planner's NLP written with MX (``HorizonPlanner.solver_function(graph="mx")``): the model's
  Jacobian and the 7 x 7 log det stay functions, so their derivatives are small functions called
  in loops (about 0.9 MB of C at N = 5 and 1.8 MB at N = 10, where the fully inlined SX graph
  gave 3.4 and 10.5 MB);
* ``Makefile`` -- builds ``liboptsample_gen.so`` and the example program ``example_fit``;
* ``example_fit.c`` -- reads samples from a CSV file and fits them by iterating ``osm_gn_step``
  (summing ``osm_gn_normal`` over batches when there are more than ``N`` samples).

The exported functions (``p`` parameters, ``d`` coordinates per sample, ``m`` wind components,
``N`` the fixed batch size, ``A`` the number of agents):

========================  =====================================================================
``osm_plume``             ``(q[d], theta[p], wind[m]) -> c``, the model, eq. (3.7)
``osm_plume_jac``         ``(q, theta, wind) -> (c, dc_dtheta[1 x p])``
``osm_fim``               the FIM (6.2) of a batch of ``N`` weighted samples, in scaled parameters
``osm_logdet_fim_grad``   log det of (past FIM + FIM of the formation's next samples) and its
                          gradient with respect to the formation's centre, eq. (6.5) in log form
``osm_gn_step``           one damped Gauss--Newton (Levenberg--Marquardt) step on a batch
``osm_gn_normal``         that step's normal equations ``(A, g, cost)``, summable over batches
``osm_rhc``               the receding-horizon planner's solver (sqpmethod + qrqp), exported whole,
                          when ``optsample.planning.horizon`` provides it
========================  =====================================================================

The batch size ``N`` is fixed when the code is generated (``batch_size``, default
:data:`DEFAULT_BATCH_SIZE`): CasADi's generated functions have static shapes. Fewer samples are
passed by padding with weight 0; more are handled by summing ``osm_gn_normal`` (or ``osm_fim``)
over batches, as the C example does.

Everything is built from the model's own CasADi functions, once, as MX graphs that ``map`` the
single-point Jacobian over the batch (a loop in C, so the code stays small and compiles in about a
second); the small ``p x p`` linear algebra (Cholesky factor, log det, solve) is an unrolled SX
function with a positivity flag, so a singular FIM gives ``-inf`` (and a zero gradient), never NaN.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from optsample.errors import ConfigError, OptsampleError
from optsample.models import PlumeModel, plume_model

__all__ = [
    "DEFAULT_BATCH_SIZE",
    "DEFAULT_N_AGENTS",
    "FUNCTION_NAMES",
    "CodegenResult",
    "ExportedFunctions",
    "export_functions",
    "generate",
    "compile_library",
    "compile_example",
    "find_compiler",
    "cli_codegen",
]

#: Default number of samples in one batch of ``osm_fim`` and ``osm_gn_step``.
DEFAULT_BATCH_SIZE = 256
#: Default number of agents (sensor points) in ``osm_logdet_fim_grad``.
DEFAULT_N_AGENTS = 4
#: The exported functions, in the order they appear in the library.
FUNCTION_NAMES = ("osm_plume", "osm_plume_jac", "osm_fim", "osm_logdet_fim_grad", "osm_gn_step",
                  "osm_gn_normal", "osm_rhc")
#: Flags of the library build; the tests use the same ones.
CFLAGS = ("-std=c99", "-O2", "-Wall", "-fPIC")
#: Flags of the separate ``osm_rhc`` translation unit: about a megabyte of generated derivatives,
#: which -O1 builds in a fraction of -O2's time (measured on the inlined SX graph of an earlier
#: version, horizon 5: 80 s against 45 s).
RHC_CFLAGS = ("-std=c99", "-O1", "-Wall", "-fPIC")
RHC_SOURCE = "optsample_gen_rhc"
LIB_NAME = "liboptsample_gen.so"
EXAMPLE_NAME = "example_fit"

_UNITS = {
    "Dxx": "m^2/s", "Dyy": "m^2/s", "Dzz": "m^2/s", "Dxy": "m^2/s", "Dxz": "m^2/s",
    "Dyz": "m^2/s", "K": "m^2/s", "C0": "kg/m^3 (the thesis's unit, Table 7.1)",
    "q0": "source rate", "x0": "m", "y0": "m", "z0": "m", "t0": "s",
    "x": "m", "y": "m", "z": "m", "t": "s", "Vx": "m/s", "Vy": "m/s", "Vz": "m/s",
}


# ---------------------------------------------------------------------------------------------
# small dense linear algebra, unrolled in SX (p is 5..11)
# ---------------------------------------------------------------------------------------------
def _cholesky_pivots(a: ca.SX) -> tuple[list, list, ca.SX]:
    """Unrolled Cholesky ``A = L L^T`` reading the lower triangle of ``a``.

    Returns the rows of ``L`` (lists of SX scalars), the pivots ``d_j = L_jj^2`` with non-positive
    pivots replaced by 1 (so nothing downstream is NaN), and the flag ``ok`` (1 when every pivot was
    > 0, i.e. ``a`` is numerically positive definite).
    """
    n = a.shape[0]
    rows = [[ca.SX(0) for _ in range(n)] for _ in range(n)]
    pivots = []
    ok = ca.SX(1)
    for j in range(n):
        d = a[j, j] - sum((rows[j][k] ** 2 for k in range(j)), ca.SX(0))
        good = d > 0
        ok = ca.logic_and(ok, good)
        d_safe = ca.if_else(good, d, 1)
        pivots.append(d_safe)
        ljj = ca.sqrt(d_safe)
        rows[j][j] = ljj
        for i in range(j + 1, n):
            s = a[i, j] - sum((rows[i][k] * rows[j][k] for k in range(j)), ca.SX(0))
            rows[i][j] = s / ljj
    return rows, pivots, ok


def _logdet_function(p: int) -> ca.Function:
    """``osm_logdet(F[p x p]) -> (logdet, ok)``: log det through a Cholesky factor, ``-inf`` when
    ``F`` is not positive definite (DESIGN.md: never ``det`` of a symbolic matrix)."""
    f = ca.SX.sym("F", p, p)
    _, pivots, ok = _cholesky_pivots(f)
    logdet = sum((ca.log(d) for d in pivots), ca.SX(0))
    logdet = ca.if_else(ok, logdet, -math.inf)
    return ca.Function("osm_logdet", [f], [logdet, ok], ["F"], ["logdet", "ok"])


def _spd_solve_function(p: int) -> ca.Function:
    """``osm_spd_solve(A[p x p], b[p]) -> (x, ok)``: ``A x = b`` by an unrolled Cholesky factor;
    ``x = 0`` and ``ok = 0`` when ``A`` is not positive definite."""
    a = ca.SX.sym("A", p, p)
    b = ca.SX.sym("b", p)
    rows, _, ok = _cholesky_pivots(a)
    z = []
    for i in range(p):  # L z = b
        s = b[i] - sum((rows[i][k] * z[k] for k in range(i)), ca.SX(0))
        z.append(s / rows[i][i])
    x = [ca.SX(0)] * p
    for i in reversed(range(p)):  # L^T x = z
        s = z[i] - sum((rows[k][i] * x[k] for k in range(i + 1, p)), ca.SX(0))
        x[i] = s / rows[i][i]
    x = ca.if_else(ok, ca.vertcat(*x), ca.DM.zeros(p))
    return ca.Function("osm_spd_solve", [a, b], [x, ok], ["A", "b"], ["x", "ok"])


# ---------------------------------------------------------------------------------------------
# the exported functions
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ExportedFunctions:
    """The CasADi functions that become the C library, with what the header needs to say.

    Attributes
    ----------
    functions : mapping of str to casadi.Function
        ``{"osm_plume": ..., ...}`` in :data:`FUNCTION_NAMES` order (those that exist).
    skipped : mapping of str to str
        Functions not exported, with the reason (e.g. ``osm_rhc`` before the planner exists).
    model : PlumeModel
    batch_size : int
        ``N`` of ``osm_fim`` and ``osm_gn_step``.
    n_agents : int
        ``A`` of ``osm_logdet_fim_grad``.
    docs : mapping of str to str
        Per function, the documentation block written into the header.
    rhc_info : mapping
        What the planner reported about ``osm_rhc`` (horizon, solver), empty when not exported.
    """

    functions: Mapping[str, ca.Function]
    skipped: Mapping[str, str]
    model: PlumeModel
    batch_size: int
    n_agents: int
    docs: Mapping[str, str] = field(default_factory=dict)
    rhc_info: Mapping[str, object] = field(default_factory=dict)


def _resolve_model(model: str | PlumeModel, model_options: Mapping[str, object] | None
                   ) -> PlumeModel:
    if isinstance(model, PlumeModel):
        return model
    if not isinstance(model, str):
        raise ConfigError(f"model must be a model name or a PlumeModel, got {model!r}")
    return plume_model(model, **dict(model_options or {}))


def _positive_int(name: str, value: object, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _planar(model: PlumeModel) -> bool:
    return tuple(model.q_names) == ("x", "y", "t")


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

    Raises
    ------
    ModuleNotFoundError
        When this version has no receding-horizon planner.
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

    n_ag = _positive_int("n_agents", n_agents)
    radius = float(opts["formation_radius"])
    formation = (Formation.polygon(n_ag, radius) if n_ag >= 3
                 else Formation.line(n_ag, radius))
    planner = HorizonPlanner(
        model, formation, horizon=_positive_int("rhc horizon", opts["horizon"]), Ts=opts["Ts"],
        noise_std=opts["noise_std"], v_max=opts["v_max"], omega_max=opts["omega_max"],
        region=(-1e6, -1e6, 1e6, 1e6), effort_weight=opts["effort_weight"],
        regularisation=opts["regularisation"], solver="sqpmethod",
        max_iter=_positive_int("rhc max_iter", opts["max_iter"]))
    return planner, opts


def _rhc_function(model: PlumeModel, n_agents: int, rhc_options
                  ) -> tuple[ca.Function | None, str, dict]:
    """The planner's sqpmethod + qrqp solver as a Function, or ``None`` and why not."""
    try:
        planner, opts = rhc_planner(model, n_agents, rhc_options)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("optsample"):
            missing = "" if exc.name == "optsample.planning.horizon" else f" (needs {exc.name})"
            return None, ("the receding-horizon planner (optsample.planning.horizon) is not "
                          f"available in this version{missing}"), {}
        raise
    except ConfigError:
        raise
    except Exception as exc:  # the planner's own failure: report it, export the rest
        return None, f"building the receding-horizon planner failed: {exc}".splitlines()[0], {}
    if not _planar(model):
        return None, f"model {model.name!r} is not planar [x, y, t]", {}
    try:
        fn = planner.solver_function("sqpmethod", graph="mx")  # compact C, same NLP
    except Exception as exc:
        return None, f"HorizonPlanner.solver_function('sqpmethod') failed: {exc}".splitlines()[0], {}
    info = dict(opts)
    info["layout"] = planner.parameter_layout()
    info["offsets"] = np.asarray(planner.formation.offsets).tolist()
    info["n_g"] = int(fn.sparsity_in("lbg").numel())
    info["region_margin"] = float(planner.margin + planner.radius)
    return fn, "", info


def export_functions(model: str | PlumeModel = "advection-diffusion-2d", *,
                     batch_size: int = DEFAULT_BATCH_SIZE, n_agents: int = DEFAULT_N_AGENTS,
                     include_rhc: bool = True,
                     rhc_options: Mapping[str, float] | None = None,
                     model_options: Mapping[str, object] | None = None) -> ExportedFunctions:
    """Build the ``osm_*`` CasADi functions of a model, once.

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

    Returns
    -------
    ExportedFunctions
    """
    mdl = _resolve_model(model, model_options)
    n = _positive_int("batch_size", batch_size)
    n_ag = _positive_int("n_agents", n_agents)
    p, d, m = mdl.n_params, mdl.q_dim, mdl.wind_dim
    jac1 = mdl.jacobian_function
    funcs: dict[str, ca.Function] = {}
    skipped: dict[str, str] = {}

    # osm_plume, osm_plume_jac: the model's own SX expressions under the public names
    q = ca.SX.sym("q", d)
    th = ca.SX.sym("theta", p)
    w = ca.SX.sym("wind", m)
    funcs["osm_plume"] = ca.Function("osm_plume", [q, th, w], [mdl.function(q, th, w)],
                                     ["q", "theta", "wind"], ["c"])
    c1, j1 = jac1(q, th, w)
    funcs["osm_plume_jac"] = ca.Function("osm_plume_jac", [q, th, w], [c1, j1],
                                         ["q", "theta", "wind"], ["c", "dc_dtheta"])

    logdet_fn = _logdet_function(p)
    solve_fn = _spd_solve_function(p)
    jac_map = funcs["osm_plume_jac"].map(n, "serial")

    # osm_fim: eq. (6.2) with weights, in scaled parameters
    qb = ca.MX.sym("q", d, n)
    thb = ca.MX.sym("theta", p)
    wb = ca.MX.sym("wind", m)
    sig = ca.MX.sym("noise_std")
    scale = ca.MX.sym("scale", p)
    weight = ca.MX.sym("weight", n)
    _, jj = jac_map(qb, thb, wb)
    js = ca.reshape(jj, p, n) * ca.repmat(scale, 1, n)  # column i = diag(s) dC_i/dtheta
    fim = ca.mtimes(js * ca.repmat(weight.T, p, 1), js.T) / sig**2
    funcs["osm_fim"] = ca.Function(
        "osm_fim", [qb, thb, wb, sig, scale, weight], [fim],
        ["q", "theta", "wind", "noise_std", "scale", "weight"], ["fim"])

    # osm_logdet_fim_grad: log det(F_past + sum_i F(chi + offset_i, t)) and d/dchi, eq. (6.5)
    if _planar(mdl):
        centre = ca.MX.sym("centre", 2)
        offsets = ca.MX.sym("offsets", 2, n_ag)
        t = ca.MX.sym("t")
        fim_past = ca.MX.sym("fim_past", p, p)
        thl = ca.MX.sym("theta", p)
        wl = ca.MX.sym("wind", m)
        sigl = ca.MX.sym("noise_std")
        scalel = ca.MX.sym("scale", p)
        qa = ca.vertcat(ca.repmat(centre, 1, n_ag) + offsets, ca.repmat(t, 1, n_ag))
        _, ja = funcs["osm_plume_jac"].map(n_ag, "serial")(qa, thl, wl)
        jsa = ca.reshape(ja, p, n_ag) * ca.repmat(scalel, 1, n_ag)
        f_tot = fim_past + ca.mtimes(jsa, jsa.T) / sigl**2
        logdet, ok = logdet_fn(f_tot)
        grad = ca.if_else(ok, ca.gradient(logdet, centre), ca.DM.zeros(2))
        funcs["osm_logdet_fim_grad"] = ca.Function(
            "osm_logdet_fim_grad",
            [centre, offsets, t, thl, wl, sigl, scalel, fim_past], [logdet, grad, ok],
            ["centre", "offsets", "t", "theta", "wind", "noise_std", "scale", "fim_past"],
            ["logdet", "grad_centre", "ok"])
    else:
        skipped["osm_logdet_fim_grad"] = (f"model {mdl.name!r} samples {list(mdl.q_names)}, not "
                                          "planar [x, y, t] points around a formation centre")

    # osm_gn_step: one Levenberg-Marquardt-damped Gauss-Newton step in scaled parameters
    thg = ca.MX.sym("theta", p)
    qg = ca.MX.sym("q", d, n)
    yg = ca.MX.sym("y", n)
    wg = ca.MX.sym("weight", n)
    windg = ca.MX.sym("wind", m)
    scaleg = ca.MX.sym("scale", p)
    mu = ca.MX.sym("damping")
    cg, jg = jac_map(qg, thg, windg)
    r = cg.T - yg
    jsg = ca.reshape(jg, p, n) * ca.repmat(scaleg, 1, n)
    jw = jsg * ca.repmat(wg.T, p, 1)
    a_mat = ca.mtimes(jw, jsg.T)
    g_vec = ca.mtimes(jw, r)
    cost = 0.5 * ca.dot(wg, r * r)
    dz, ok = solve_fn(a_mat + mu * ca.diag(ca.diag(a_mat)), -g_vec)
    th_next = thg + scaleg * dz
    funcs["osm_gn_step"] = ca.Function(
        "osm_gn_step", [thg, qg, yg, wg, windg, scaleg, mu], [th_next, cost, g_vec, ok],
        ["theta", "q", "y", "weight", "wind", "scale", "damping"],
        ["theta_next", "cost", "gradient", "ok"])
    # osm_gn_normal: the same step's normal equations, summable over batches (n > N samples)
    funcs["osm_gn_normal"] = ca.Function(
        "osm_gn_normal", [thg, qg, yg, wg, windg, scaleg], [a_mat, g_vec, cost],
        ["theta", "q", "y", "weight", "wind", "scale"], ["normal", "gradient", "cost"])

    rhc_info: dict = {}
    if include_rhc:
        solver, why, rhc_info = _rhc_function(mdl, n_ag, rhc_options)
        if solver is None:
            skipped["osm_rhc"] = why
        else:
            funcs["osm_rhc"] = _renamed(solver, "osm_rhc")
    else:
        skipped["osm_rhc"] = "not requested (include_rhc=False)"

    exported = ExportedFunctions(functions=funcs, skipped=skipped, model=mdl, batch_size=n,
                                 n_agents=n_ag, rhc_info=rhc_info)
    object.__setattr__(exported, "docs", {k: _doc_block(k, f, exported) for k, f in funcs.items()})
    return exported


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` under the symbol ``name`` (an MX wrapper calling it, same inputs and outputs)."""
    if f.name() == name:
        return f
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    res = f.call(args)
    return ca.Function(name, args, res, f.name_in(), f.name_out())


# ---------------------------------------------------------------------------------------------
# the header's documentation
# ---------------------------------------------------------------------------------------------
def _shape(sp: ca.Sparsity) -> str:
    return f"[{sp.size1()} x {sp.size2()}]" if sp.size2() > 1 else f"[{sp.size1()}]"


def _io_table(f: ca.Function, notes: Mapping[str, str]) -> str:
    lines = [" *   inputs (arg[i], in this order):"]
    for i in range(f.n_in()):
        nm = f.name_in(i)
        lines.append(f" *     {i}  {nm:<11s} {_shape(f.sparsity_in(i)):<10s} {notes.get(nm, '')}")
    lines.append(" *   outputs (res[i], in this order):")
    for i in range(f.n_out()):
        nm = f.name_out(i)
        lines.append(f" *     {i}  {nm:<11s} {_shape(f.sparsity_out(i)):<10s} {notes.get(nm, '')}")
    return "\n".join(lines)


def _doc_block(name: str, f: ca.Function, ex: ExportedFunctions) -> str:
    mdl = ex.model
    qn = ", ".join(f"{k} ({_UNITS.get(k, '-')})" for k in mdl.q_names)
    tn = ", ".join(mdl.param_names)
    wn = ", ".join(mdl.wind_names)
    notes = {
        "q": f"sample point(s), rows of [{qn}]",
        "theta": f"parameters [{tn}] (units: see OSM_PARAM_UNITS)",
        "wind": f"known mean wind [{wn}] in m/s",
        "c": "concentration (C0's unit); exactly 0 for t <= t0 (not released yet)",
        "dc_dtheta": "dc/dtheta_j, j in OSM_PARAM_NAMES order (exact AD)",
        "noise_std": "measurement noise standard deviation sigma (concentration unit), > 0",
        "scale": "parameter scale s (theta's units), > 0; all ones gives the unscaled FIM",
        "weight": "per-sample weight w_i >= 0; 0 masks a padded row",
        "fim": "sum_i w_i diag(s) C'_i C'_i^T diag(s) / sigma^2, eq. (6.2), symmetric",
        "centre": "the formation's virtual centre chi = [x, y] in m",
        "offsets": "sensor points relative to chi in the world frame (already rotated), rows of "
                   "[dx, dy] in m",
        "t": "time of the next samples in s",
        "fim_past": "FIM of the samples so far in the same scaled parameters (lower triangle "
                    "read); zeros when none",
        "logdet": "log det(fim_past + FIM of the A new samples); -INFINITY if not positive definite",
        "grad_centre": "d logdet / d chi in 1/m (zeros when logdet = -INFINITY)",
        "ok": "1.0 when the Cholesky factor exists (matrix positive definite), else 0.0",
        "y": "measured concentrations",
        "damping": "Marquardt damping mu >= 0: solves (A + mu diag(A)) dz = -g; mu = 0 is pure "
                   "Gauss-Newton",
        "theta_next": "theta + s .* dz (unchanged when ok = 0)",
        "cost": "0.5 sum_i w_i (c(q_i, theta) - y_i)^2 at the INPUT theta",
        "gradient": "g = J_s^T W r at the input theta, J_s = dC/dtheta diag(s) (scaled)",
        "normal": "A = J_s^T W J_s, the scaled Gauss-Newton matrix (sum it over batches)",
        "x0": "initial guess of the controls [v_1, omega_1, ..., v_N, omega_N] (m/s, rad/s)",
        "p": "parameters, layout below (OSM_RHC_P_*)",
        "lbx": "lower bounds of the controls: [-v_max, -omega_max] repeated N times",
        "ubx": "upper bounds of the controls: [v_max, omega_max] repeated N times",
        "lbg": "lower bounds of g: [x_min + M, y_min + M] per step, M = OSM_RHC_REGION_MARGIN"
               " (the formation's radius: every agent stays inside the region)",
        "ubg": "upper bounds of g: [x_max - M, y_max - M] per step. A bound that step k cannot"
               " reach (farther than k v_max Ts from the current centre) may be given as"
               " -inf/+inf: the feasible set is the same and qrqp converges far more reliably"
               " (HorizonPlanner.constraint_bounds does this on the Python side)",
        "lam_x0": "initial multipliers of the control bounds (zeros)",
        "lam_g0": "initial multipliers of the constraints (zeros)",
        "x": "the optimal controls, same layout as x0; apply the first [v_1, omega_1]",
        "f": "-(log det(F_past + delta I + sum_k F_k) - effort), the minimised objective",
        "g": "the planned centre positions [X_1, Y_1, ..., X_N, Y_N] in m",
        "lam_x": "multipliers of the control bounds",
        "lam_g": "multipliers of the constraints",
        "lam_p": "not computed (NaN): the solver is built with calc_lam_p off, which would "
                 "add the gradient with respect to all of p to the C",
    }
    head = {
        "osm_plume": "The plume model " + mdl.equation + " at one sample point.",
        "osm_plume_jac": "The plume model and its exact Jacobian with respect to theta at one "
                         "sample point.",
        "osm_fim": (f"Fisher information of a batch of N = {ex.batch_size} weighted samples, "
                    "eq. (6.2), in the scaled parameters z = theta ./ s. Pad a smaller batch with "
                    "weight 0; sum several calls for a larger one."),
        "osm_logdet_fim_grad": (f"D-criterion of the next samples at the A = {ex.n_agents} sensor "
                                "points chi + offsets_i at time t, added to the FIM so far, and its "
                                "exact gradient with respect to chi: the ascent direction of the "
                                "greedy planner, eq. (6.5) written for log det (THESIS_NOTES.md)."),
        "osm_gn_step": (f"One damped Gauss-Newton step on a batch of N = {ex.batch_size} weighted "
                        "samples, in scaled parameters: A = J_s^T W J_s, g = J_s^T W r, "
                        "(A + mu diag(A)) dz = -g. Iterate it, accepting a step only when the cost "
                        "returned at the new theta is lower (example_fit.c does this)."),
        "osm_gn_normal": (f"The normal equations of osm_gn_step for one batch of N = "
                          f"{ex.batch_size} weighted samples: A, g and the cost, each a sum over "
                          "the samples, so they add up over batches; solve (A + mu diag(A)) dz "
                          "= -g yourself for more than N samples (example_fit.c does)."),
        "osm_rhc": _rhc_head(ex),
    }[name]
    wrap = _wrapper_signature(name, f)
    return (f"/* ---- {name} " + "-" * max(0, 84 - len(name)) + "\n"
            + _wrap_comment(head) + "\n *\n" + _io_table(f, notes) + "\n *\n"
            + " *   CasADi calling convention: " + name + "(arg, res, iw, w, mem); work sizes "
            + name + "_SZ_ARG/_SZ_RES/_SZ_IW/_SZ_W.\n"
            + " *   Plain-array wrapper (returns 0 on success):\n *     " + wrap + "\n */\n")


def _rhc_head(ex: ExportedFunctions) -> str:
    info = ex.rhc_info
    lay = info.get("layout", {})
    parts = ", ".join(f"{k} p[{a}:{b}]" for k, (a, b) in lay.items())
    baked = ", ".join(f"{k} = {info[k]}" for k in RHC_DEFAULTS if k in info)
    return ("The receding-horizon D-optimal planner's NLP (optsample.planning.horizon, issue 6) "
            "solved by sqpmethod with qrqp, exported whole: CasADi's nlpsol signature. "
            "It maximises log det of the scaled FIM of the samples so far plus those of the next N "
            "steps of the formation's virtual centre moved as a unicycle (5.1), minus a small "
            f"control effort. Built in: {baked}; formation offsets {info.get('offsets')} m. "
            f"Parameter vector p: {parts} (theta, scale s, the SCALED past FIM diag(s) F diag(s) "
            "column-major, the centre's state [X, Y, psi] in m, m, rad, the time t of the latest "
            "sample in s, the wind in m/s, the last control [v, omega], the formation's "
            "orientation in rad). Fill it as HorizonPlanner.parameters() does. Give lbg/ubg as "
            "HorizonPlanner.constraint_bounds() does: a region row further from the start than "
            "the centre can travel (k v_max Ts) as -inf/+inf, or qrqp can cycle on it and the "
            "solve stalls.")


def _wrap_comment(text: str, width: int = 96) -> str:
    words, lines, cur = text.split(), [], " *"
    for wd in words:
        if len(cur) + 1 + len(wd) > width:
            lines.append(cur)
            cur = " *"
        cur += " " + wd
    lines.append(cur)
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# C source: plain-array wrappers and the documented header
# ---------------------------------------------------------------------------------------------
def _c_ident(s: str) -> str:
    return re.sub(r"\W", "_", s)


def _wrapper_signature(name: str, f: ca.Function) -> str:
    ins = [f"const double* {_c_ident(f.name_in(i))}" for i in range(f.n_in())]
    outs = [f"double* {_c_ident(f.name_out(i))}" for i in range(f.n_out())]
    return f"int {name}_eval({', '.join(ins + outs)});"


def _wrapper_source(name: str, f: ca.Function) -> str:
    """``int NAME_eval(const double* in..., double* out...)``: checkout, work arrays, call."""
    sig = _wrapper_signature(name, f)[:-1]
    sz = {"ARG": f.sz_arg(), "RES": f.sz_res(), "IW": f.sz_iw(), "W": f.sz_w()}
    arg_list = ", ".join(_c_ident(f.name_in(i)) for i in range(f.n_in()))
    res_list = ", ".join(_c_ident(f.name_out(i)) for i in range(f.n_out()))
    return f"""
CASADI_SYMBOL_EXPORT {sig} {{
  const casadi_real* arg[{sz['ARG']} + 1] = {{{arg_list}}};
  casadi_real* res[{sz['RES']} + 1] = {{{res_list}}};
  casadi_int* iw = 0;
  casadi_real* w = 0;
  int flag, mem;
  if ({sz['IW']} > 0) {{
    iw = (casadi_int*) malloc(sizeof(casadi_int) * {sz['IW']});
    if (!iw) return -1;
  }}
  if ({sz['W']} > 0) {{
    w = (casadi_real*) malloc(sizeof(casadi_real) * {sz['W']});
    if (!w) {{ free(iw); return -1; }}
  }}
  mem = {name}_checkout();
  flag = {name}(arg, res, iw, w, mem);
  {name}_release(mem);
  free(w);
  free(iw);
  return flag;
}}
"""


def _batch_source(f: ca.Function, d: int, p: int) -> str:
    """``osm_plume_jac_batch``: ``osm_plume_jac`` over ``n`` points in a C loop (no allocation)."""
    sz = (f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w())
    return f"""
CASADI_SYMBOL_EXPORT int osm_plume_jac_batch(int n, const double* q, const double* theta,
                                             const double* wind, double* c, double* dc_dtheta) {{
  const casadi_real* arg[{sz[0]} + 1];
  casadi_real* res[{sz[1]} + 1];
  casadi_int iw[{sz[2]} + 1];
  casadi_real w[{sz[3]} + 1];
  int i, flag;
  arg[1] = theta;
  arg[2] = wind;
  for (i = 0; i < n; ++i) {{
    arg[0] = q + (long) {d} * i;
    res[0] = c + i;
    res[1] = dc_dtheta + (long) {p} * i;
    flag = osm_plume_jac(arg, res, iw, w, 0);
    if (flag) return flag;
  }}
  return 0;
}}
"""


def _c_string_list(items) -> str:
    return "{" + ", ".join('"' + str(s).replace('"', "'") + '"' for s in items) + "}"


def _c_double_list(values) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def _header_text(ex: ExportedFunctions, casadi_header: str) -> str:
    mdl = ex.model
    p, d, m = mdl.n_params, mdl.q_dim, mdl.wind_dim
    names = list(ex.functions)
    body = casadi_header
    # drop CasADi's own banner and C++ guard: ours wraps the whole file
    body = re.sub(r"/\* This file was automatically generated.*?\*/\s*", "", body, flags=re.S)
    body = body.replace('#ifdef __cplusplus\nextern "C" {\n#endif\n', "")
    body = body.replace('#ifdef __cplusplus\n} /* extern "C" */\n#endif\n', "")
    skipped = "".join(f" *   {k}: not exported -- {v}\n" for k, v in ex.skipped.items())
    docs = "".join(ex.docs[k] + "\n" for k in names)
    wrappers = "".join(_wrapper_signature(k, ex.functions[k]) + "\n" for k in names)
    return f"""/* optsample_gen.h -- C export of optsample's plume model, fit and criterion.
 *
 * Generated by `optsample codegen` for the model "{mdl.name}" ({mdl.description}),
 * eq. {mdl.equation} of the thesis; options {dict(mdl.options)}.
 * Functions: {", ".join(names)}.
{skipped} *
 * Conventions
 *   - Every array is double, dense and COLUMN-MAJOR (CasADi's order). A [r x c] input whose
 *     columns are samples is therefore a row-major C array double a[c][r]: q[N x ...] in the
 *     tables below means double q[OSM_BATCH_SIZE][OSM_Q_DIM], one sample [x, y, t] per row.
 *   - Each function has two entry points: NAME(arg, res, iw, w, mem), CasADi's calling
 *     convention (also loadable with casadi.external), and NAME_eval(...), a plain-array wrapper
 *     that allocates the work arrays itself and returns 0 on success.
 *   - The batch size N = OSM_BATCH_SIZE is fixed at generation time (`optsample codegen`,
 *     option batch_size of optsample.codegen.generate); pad a smaller batch with weight 0.
 *   - Scaled parameters: z = theta ./ s. osm_fim and osm_logdet_fim_grad work on the FIM of z,
 *     diag(s) F diag(s), which is well conditioned where the unscaled one is not
 *     (C0 ~ 1e6 beside D ~ 0.07); log det differs from the unscaled one by 2 sum(log s).
 *   - Non-finite inputs are not checked here: drop NaN/inf samples before calling.
 *
 * Build: make (see the Makefile) or
{_build_lines(ex)} */
#ifndef OPTSAMPLE_GEN_H
#define OPTSAMPLE_GEN_H

#ifdef __cplusplus
extern "C" {{
#endif

/* ---- model sizes and names ------------------------------------------------------------- */
#define OSM_MODEL_NAME "{mdl.name}"
#define OSM_N_PARAMS {p}
#define OSM_Q_DIM {d}
#define OSM_WIND_DIM {m}
#define OSM_BATCH_SIZE {ex.batch_size}
#define OSM_N_AGENTS {ex.n_agents}
#define OSM_HAS_LOGDET_FIM_GRAD {int("osm_logdet_fim_grad" in ex.functions)}
#define OSM_HAS_RHC {int("osm_rhc" in ex.functions)}
{_rhc_macros(ex)}/* initialisers: static const char* names[OSM_N_PARAMS] = OSM_PARAM_NAMES; */
#define OSM_PARAM_NAMES {_c_string_list(mdl.param_names)}
#define OSM_PARAM_UNITS {_c_string_list(_UNITS.get(k, "-") for k in mdl.param_names)}
#define OSM_Q_NAMES {_c_string_list(mdl.q_names)}
#define OSM_WIND_NAMES {_c_string_list(mdl.wind_names)}
/* typical parameter magnitudes (theta's units): a floor for the scale s */
#define OSM_TYPICAL_SCALE {_c_double_list(mdl.typical_scale)}

{docs}/* ---- plain-array wrappers -------------------------------------------------------------- */
{wrappers}/* osm_plume_jac over n points: q double[n][OSM_Q_DIM], c double[n],
 * dc_dtheta double[n][OSM_N_PARAMS] (row i = dc_i/dtheta); returns 0 on success. */
int osm_plume_jac_batch(int n, const double* q, const double* theta, const double* wind,
                        double* c, double* dc_dtheta);

/* ---- CasADi's declarations (generated) ------------------------------------------------- */
{body}
#ifdef __cplusplus
}} /* extern "C" */
#endif

#endif /* OPTSAMPLE_GEN_H */
"""


def _build_lines(ex: ExportedFunctions) -> str:
    if "osm_rhc" not in ex.functions:
        return f" *   gcc {' '.join(CFLAGS)} -shared optsample_gen.c -o {LIB_NAME} -lm\n"
    return (f" *   gcc {' '.join(CFLAGS)} -c optsample_gen.c\n"
            f" *   gcc {' '.join(RHC_CFLAGS)} -c {RHC_SOURCE}.c   (osm_rhc; -O1: see the Makefile)\n"
            f" *   gcc -shared optsample_gen.o {RHC_SOURCE}.o -o {LIB_NAME} -lm\n")


def _rhc_macros(ex: ExportedFunctions) -> str:
    if "osm_rhc" not in ex.functions:
        return ""
    info = ex.rhc_info
    lines = [f"#define OSM_RHC_HORIZON {int(info['horizon'])}",
             f"#define OSM_RHC_TS {float(info['Ts'])!r}",
             f"#define OSM_RHC_N_X {2 * int(info['horizon'])}",
             f"#define OSM_RHC_N_G {int(info['n_g'])}",
             "/* lbg/ubg of the region [x_min, x_max] x [y_min, y_max]: x_min + M ... x_max - M */",
             f"#define OSM_RHC_REGION_MARGIN {float(info['region_margin'])!r}"]
    lay = info["layout"]
    lines.append(f"#define OSM_RHC_N_P {max(b for _, b in lay.values())}")
    for key, (a, _) in lay.items():
        lines.append(f"#define OSM_RHC_P_{key.upper()} {a}")
    return "/* osm_rhc: horizon, sizes and offsets into its parameter vector p */\n" + \
        "\n".join(lines) + "\n"


def _makefile_text(ex: ExportedFunctions) -> str:
    has_rhc = "osm_rhc" in ex.functions
    objs = "optsample_gen.o" + (f" {RHC_SOURCE}.o" if has_rhc else "")
    rhc_rule = (f"""
# osm_rhc is about a megabyte of generated derivatives: -O1 builds it in a fraction of -O2's time
{RHC_SOURCE}.o: {RHC_SOURCE}.c optsample_gen.h
\t$(CC) $(RHC_CFLAGS) -c {RHC_SOURCE}.c -o $@
""" if has_rhc else "")
    return f"""# Makefile for the C export of optsample ({ex.model.name}); generated by `optsample codegen`.
#   make            builds {LIB_NAME} and {EXAMPLE_NAME}
#   ./{EXAMPLE_NAME} samples.csv THETA0 [WIND]    (see example_fit.c)
CC ?= gcc
CFLAGS ?= {" ".join(CFLAGS)}
RHC_CFLAGS ?= {" ".join(RHC_CFLAGS)}
LDLIBS = -lm

all: {LIB_NAME} {EXAMPLE_NAME}

optsample_gen.o: optsample_gen.c optsample_gen.h
\t$(CC) $(CFLAGS) -c optsample_gen.c -o $@
{rhc_rule}
{LIB_NAME}: {objs}
\t$(CC) -shared {objs} -o $@ $(LDLIBS)

# the example links the model's code statically, so it runs without LD_LIBRARY_PATH
{EXAMPLE_NAME}: example_fit.c optsample_gen.o optsample_gen.h
\t$(CC) $(CFLAGS) example_fit.c optsample_gen.o -o $@ $(LDLIBS)

clean:
\trm -f {LIB_NAME} {EXAMPLE_NAME} *.o

.PHONY: all clean
"""


# ---------------------------------------------------------------------------------------------
# generate, compile, CLI
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CodegenResult:
    """What :func:`generate` wrote.

    Attributes
    ----------
    out : Path
        The output folder.
    files : tuple of Path
        The files written (source, header, Makefile, example).
    functions : tuple of str
        The exported ``osm_*`` functions.
    skipped : dict
        Functions not exported, with the reason.
    library : Path or None
        ``liboptsample_gen.so`` when compiled.
    example : Path or None
        The example program when compiled.
    batch_size : int
    n_agents : int
    model : str
    compiler_messages : str
        The compiler's warnings (empty when clean or not compiled).
    """

    out: Path
    files: tuple
    functions: tuple
    skipped: dict
    library: Path | None
    example: Path | None
    batch_size: int
    n_agents: int
    model: str
    compiler_messages: str = ""


def find_compiler(cc: str | None = None) -> str | None:
    """Path of the C compiler (``cc``, else ``$CC``, else ``gcc``), or None when there is none."""
    name = cc or os.environ.get("CC") or "gcc"
    return shutil.which(name)


def _run_cc(cmd: list[str], cwd: Path) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise OptsampleError(f"C compilation failed ({' '.join(cmd)}): "
                             f"{proc.stderr.strip().splitlines()[-1:] or proc.returncode}")
    return proc.stderr


def _compiler(cc: str | None) -> str:
    compiler = find_compiler(cc)
    if compiler is None:
        raise OptsampleError(f"no C compiler found ({cc or os.environ.get('CC') or 'gcc'} is not on "
                             "PATH); the sources are written, build them with the Makefile")
    return compiler


def compile_library(out: str | os.PathLike, *, cc: str | None = None,
                    cflags: tuple[str, ...] = CFLAGS,
                    rhc_cflags: tuple[str, ...] = RHC_CFLAGS) -> tuple[Path, str]:
    """Build ``liboptsample_gen.so`` in ``out`` (as the Makefile does).

    Returns
    -------
    (Path, str)
        The library and the compiler's messages (warnings), concatenated.

    Raises
    ------
    OptsampleError
        When there is no C compiler or the build fails.
    """
    out = Path(out)
    compiler = _compiler(cc)
    msgs = _run_cc([compiler, *cflags, "-c", "optsample_gen.c", "-o", "optsample_gen.o"], out)
    objs = ["optsample_gen.o"]
    if (out / f"{RHC_SOURCE}.c").exists():
        msgs += _run_cc([compiler, *rhc_cflags, "-c", f"{RHC_SOURCE}.c", "-o",
                         f"{RHC_SOURCE}.o"], out)
        objs.append(f"{RHC_SOURCE}.o")
    msgs += _run_cc([compiler, "-shared", *objs, "-o", LIB_NAME, "-lm"], out)
    return out / LIB_NAME, msgs


def compile_example(out: str | os.PathLike, *, cc: str | None = None,
                    cflags: tuple[str, ...] = CFLAGS) -> tuple[Path, str]:
    """Build the example program ``example_fit`` in ``out``; returns its path and messages."""
    out = Path(out)
    compiler = _compiler(cc)
    msgs = _run_cc([compiler, *cflags, "example_fit.c", "optsample_gen.c", "-o", EXAMPLE_NAME,
                    "-lm"], out)
    return out / EXAMPLE_NAME, msgs


def _casadi_source(functions: Mapping[str, ca.Function], name: str, prefix: str, out: Path,
                   wrappers: str, title: str) -> str:
    """Generate ``name.c`` (+ plain-array wrappers) and return CasADi's header text for it."""
    gen = ca.CodeGenerator(name, {"with_header": True, "prefix": prefix, "verbose": False,
                                  "with_export": True})
    for f in functions.values():
        gen.add(f)
    gen.generate(str(out) + os.sep)
    c_path, h_path = out / f"{name}.c", out / f"{name}.h"
    casadi_header = h_path.read_text(encoding="utf-8")
    h_path.unlink()
    src = c_path.read_text(encoding="utf-8")
    # the wrappers go before the closing C++ guard that ends CasADi's file
    guard = '#ifdef __cplusplus\n} /* extern "C" */\n#endif'
    pos = src.rfind(guard)
    tail = src[pos:] if pos >= 0 else ""
    head = src[:pos] if pos >= 0 else src
    if "#include <stdlib.h>" not in head:
        head = head.replace("#include <math.h>", "#include <math.h>\n#include <stdlib.h>", 1)
    banner = f"/* {name}.c -- {title}; see optsample_gen.h for the interface. */\n"
    c_path.write_text(banner + head + "\n/* ---- plain-array wrappers (optsample) ---- */\n"
                      + wrappers + "\n" + tail, encoding="utf-8")
    return casadi_header


def write_sources(ex: ExportedFunctions, out: str | os.PathLike) -> tuple[Path, ...]:
    """Write ``optsample_gen.c``, ``optsample_gen.h``, ``Makefile`` and ``example_fit.c`` (and
    ``optsample_gen_rhc.c`` when ``osm_rhc`` is exported)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in (out / f"{RHC_SOURCE}.c", out / LIB_NAME, out / EXAMPLE_NAME):
        if stale.exists():
            stale.unlink()
    mdl = ex.model
    main = {k: f for k, f in ex.functions.items() if k != "osm_rhc"}
    wrappers = "".join(_wrapper_source(k, f) for k, f in main.items())
    wrappers += _batch_source(ex.functions["osm_plume_jac"], mdl.q_dim, mdl.n_params)
    headers = [_casadi_source(main, "optsample_gen", "osm_", out, wrappers,
                              f"generated by `optsample codegen` for the model \"{mdl.name}\"")]
    files = [out / "optsample_gen.c"]
    if "osm_rhc" in ex.functions:
        rhc = {"osm_rhc": ex.functions["osm_rhc"]}
        headers.append(_casadi_source(
            rhc, RHC_SOURCE, "osmr_", out, _wrapper_source("osm_rhc", rhc["osm_rhc"]),
            "the receding-horizon solver osm_rhc (sqpmethod + qrqp), generated by `optsample "
            "codegen`; a separate translation unit so it can be compiled with lighter "
            "optimisation (RHC_CFLAGS in the Makefile)"))
        files.append(out / f"{RHC_SOURCE}.c")
    h_path = out / "optsample_gen.h"
    h_path.write_text(_header_text(ex, "\n".join(headers)), encoding="utf-8")
    mk = out / "Makefile"
    mk.write_text(_makefile_text(ex), encoding="utf-8")
    example = out / "example_fit.c"
    example.write_text(resources.files("optsample").joinpath("data", "example_fit.c")
                       .read_text(encoding="utf-8"), encoding="utf-8")
    return (*files, h_path, mk, example)


def generate(out: str | os.PathLike = "codegen_out", *,
             model: str | PlumeModel = "advection-diffusion-2d",
             batch_size: int = DEFAULT_BATCH_SIZE, n_agents: int = DEFAULT_N_AGENTS,
             compile: bool = False, include_rhc: bool = True,
             rhc_options: Mapping[str, float] | None = None, cc: str | None = None,
             cflags: tuple[str, ...] = CFLAGS, rhc_cflags: tuple[str, ...] = RHC_CFLAGS,
             model_options: Mapping[str, object] | None = None) -> CodegenResult:
    """Write the C library (and with ``compile=True`` build it and the example).

    Parameters
    ----------
    out : path
        Output folder (created).
    model : str or PlumeModel
        The plume model to export.
    batch_size, n_agents : int
        ``N`` and ``A`` of the batched functions (see :func:`export_functions`).
    compile : bool
        Build ``liboptsample_gen.so`` and ``example_fit`` with the C compiler.
    include_rhc : bool
        Export the receding-horizon solver as ``osm_rhc`` when the planner provides it.
    rhc_options : mapping, optional
        Overrides of :data:`RHC_DEFAULTS`.
    cc : str, optional
        The compiler (default ``$CC`` or ``gcc``).
    cflags : tuple of str
        Compiler flags (default :data:`CFLAGS`, ``-std=c99 -O2 -Wall -fPIC``).
    rhc_cflags : tuple of str
        Flags of the ``osm_rhc`` translation unit (default :data:`RHC_CFLAGS`, ``-O1``).

    Returns
    -------
    CodegenResult
    """
    ex = export_functions(model, batch_size=batch_size, n_agents=n_agents,
                          include_rhc=include_rhc, rhc_options=rhc_options,
                          model_options=model_options)
    files = write_sources(ex, out)
    lib = exe = None
    messages = ""
    if compile:
        lib, m1 = compile_library(out, cc=cc, cflags=cflags, rhc_cflags=rhc_cflags)
        exe, m2 = compile_example(out, cc=cc, cflags=cflags)
        messages = m1 + m2
    return CodegenResult(out=Path(out), files=files, functions=tuple(ex.functions),
                         skipped=dict(ex.skipped), library=lib, example=exe,
                         batch_size=ex.batch_size, n_agents=ex.n_agents, model=ex.model.name,
                         compiler_messages=messages)


def cli_codegen(args) -> int:
    """``optsample codegen [--out DIR] [--compile] [--model NAME]``.

    Also reads ``args.batch_size``, ``args.n_agents``, ``args.rhc_horizon`` and ``args.no_rhc``
    when the parser defines them (defaults :data:`DEFAULT_BATCH_SIZE`, :data:`DEFAULT_N_AGENTS`,
    ``RHC_DEFAULTS["horizon"]``, osm_rhc exported).
    """
    batch = getattr(args, "batch_size", None) or DEFAULT_BATCH_SIZE
    agents = getattr(args, "n_agents", None) or DEFAULT_N_AGENTS
    horizon = getattr(args, "rhc_horizon", None)
    include_rhc = not getattr(args, "no_rhc", False)
    rhc_options = {"horizon": horizon} if horizon else None
    if args.compile and include_rhc:
        print("optsample codegen: compiling; osm_rhc alone takes about a minute (-O1)",
              flush=True)
    res = generate(args.out, model=args.model, batch_size=batch, n_agents=agents,
                   compile=bool(args.compile), include_rhc=include_rhc, rhc_options=rhc_options)
    print(f"wrote {', '.join(p.name for p in res.files)} to {res.out} "
          f"(model {res.model}, batch size N = {res.batch_size}, agents A = {res.n_agents})")
    print(f"functions: {', '.join(res.functions)}")
    for name, why in res.skipped.items():
        print(f"not exported: {name}: {why}")
    if res.library is not None:
        print(f"built {res.library} and {res.example}")
    return 0
