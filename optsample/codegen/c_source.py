"""The C text of the export: the documented header, the plain-array wrappers, the Makefile.

Pure string building from :class:`~optsample.codegen.functions.ExportedFunctions`; writing the
files and calling the compiler is :mod:`optsample.codegen.build`'s.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import casadi as ca

from optsample.codegen.functions import RHC_DEFAULTS, ExportedFunctions

#: Flags of the library build; the tests use the same ones.
CFLAGS = ("-std=c99", "-O2", "-Wall", "-fPIC")
#: Flags of the separate ``osm_rhc`` translation unit: about a megabyte of generated derivatives,
#: which -O1 builds in a fraction of -O2's time.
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


#: What each input or output of an exported function is, for the header's tables (the model's
#: own ``q``, ``theta`` and ``wind`` come from :func:`_io_notes`).
_NOTES = {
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
    "ubg": "upper bounds of g: [x_max - M, y_max - M] per step; a row step k cannot reach"
           " as -inf/+inf (see above)",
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


def _io_notes(mdl) -> dict[str, str]:
    qn = ", ".join(f"{k} ({_UNITS.get(k, '-')})" for k in mdl.q_names)
    tn = ", ".join(mdl.param_names)
    wn = ", ".join(mdl.wind_names)
    return {
        "q": f"sample point(s), rows of [{qn}]",
        "theta": f"parameters [{tn}] (units: see OSM_PARAM_UNITS)",
        "wind": f"known mean wind [{wn}] in m/s",
        **_NOTES,
    }


def _function_head(name: str, ex: ExportedFunctions) -> str:
    mdl = ex.model
    return {
        "osm_plume": "The plume model " + mdl.equation + " at one sample point.",
        "osm_plume_jac": "The plume model and its exact Jacobian with respect to theta at one "
                         "sample point.",
        "osm_fim": (f"Fisher information of a batch of N = {ex.batch_size} weighted samples, "
                    "eq. (6.2), in the scaled parameters z = theta ./ s. Pad a smaller batch with "
                    "weight 0; sum several calls for a larger one."),
        "osm_logdet_fim_grad": (f"D-criterion of the next samples at the A = {ex.n_agents} sensor "
                                "points chi + offsets_i at time t, added to the FIM so far, and its "
                                "exact gradient with respect to chi: the ascent direction of the "
                                "greedy planner, eq. (6.5) written for log det (docs/thesis-notes.md)."),
        "osm_robust_logdet_grad": (
            f"Robust D-criteria of the next samples at the A = {ex.n_agents} sensor points over S "
            "parameter samples (thetas, column k = sample k, the first the estimate; fim_pasts, "
            "the scaled past FIM at each sample, blocks side by side): ed is the mean of the S "
            "log dets, maximin their smoothed minimum -(1/beta) log(mean exp(-beta l_k)), each "
            "with its exact gradient with respect to chi (docs/robust.md)."),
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


def _doc_block(name: str, f: ca.Function, ex: ExportedFunctions) -> str:
    wrap = _wrapper_signature(name, f)
    return (f"/* ---- {name} " + "-" * max(0, 84 - len(name)) + "\n"
            + _wrap_comment(_function_head(name, ex)) + "\n *\n" + _io_table(f, _io_notes(ex.model))
            + "\n *\n"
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


def wrapper_source(name: str, f: ca.Function) -> str:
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


def batch_source(f: ca.Function, d: int, p: int) -> str:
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


def _header_banner(ex: ExportedFunctions) -> str:
    """The header's opening comment: the model, the functions, the conventions, the build."""
    mdl = ex.model
    skipped = "".join(f" *   {k}: not exported -- {v}\n" for k, v in ex.skipped.items())
    return f"""/* optsample_gen.h -- C export of optsample's plume model, fit and criterion.
 *
 * Generated by `optsample codegen` for the model "{mdl.name}" ({mdl.description}),
 * eq. {mdl.equation} of the thesis; options {dict(mdl.options)}.
 * Functions: {", ".join(ex.functions)}.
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
"""


def _model_macros(ex: ExportedFunctions) -> str:
    """The ``OSM_*`` macros: the model's sizes and names, the batch, the agents, ``osm_rhc``'s."""
    mdl = ex.model
    return f"""/* ---- model sizes and names ------------------------------------------------------------- */
#define OSM_MODEL_NAME "{mdl.name}"
#define OSM_N_PARAMS {mdl.n_params}
#define OSM_Q_DIM {mdl.q_dim}
#define OSM_WIND_DIM {mdl.wind_dim}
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
"""


def header_text(ex: ExportedFunctions, casadi_header: str) -> str:
    """``optsample_gen.h``: the banner, the macros, every function's documentation and wrapper
    declaration, then CasADi's declarations (``casadi_header``) without its banner and guard."""
    body = re.sub(r"/\* This file was automatically generated.*?\*/\s*", "", casadi_header,
                  flags=re.S)
    body = body.replace('#ifdef __cplusplus\nextern "C" {\n#endif\n', "")
    body = body.replace('#ifdef __cplusplus\n} /* extern "C" */\n#endif\n', "")
    docs = "".join(_doc_block(k, f, ex) + "\n" for k, f in ex.functions.items())
    wrappers = "".join(_wrapper_signature(k, f) + "\n" for k, f in ex.functions.items())
    return f"""{_header_banner(ex)}#ifndef OPTSAMPLE_GEN_H
#define OPTSAMPLE_GEN_H

#ifdef __cplusplus
extern "C" {{
#endif

{_model_macros(ex)}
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


def makefile_text(ex: ExportedFunctions) -> str:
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


