"""Benchmark section ``codegen``: the generated C against CasADi from Python and plain numpy.

* ``osm_plume_jac`` on 10,000 points of the Table 7.1 plume: the compiled C (a C loop over the
  points, ``osm_plume_jac_batch`` called once through ctypes, and CasADi's ``external`` of the
  library mapped over the points), the model's CasADi function called from Python (CasADi's
  virtual machine, mapped), and :func:`plume_jac_numpy`, a hand-written vectorised numpy
  implementation of (3.7) and its derivatives. Reported as median seconds per 10,000 points and
  points per second, with the largest disagreement between them.
* ``osm_rhc`` (the receding-horizon planner's sqpmethod + qrqp solver compiled as C) against the
  same NLP solved from Python with Ipopt and with sqpmethod: median seconds per solve from the
  same start, and the objective each reaches. The C file is compiled here (``-O1``, see
  :data:`optsample.codegen.RHC_CFLAGS`); its compile time is reported too.

Timings are medians on a shared machine; never pass/fail.
"""

from __future__ import annotations

import ctypes
import math
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from optsample.bench import median_time

__all__ = ["plume_jac_numpy", "run"]

_TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
_LOG_4PI = math.log(4.0 * math.pi)


def plume_jac_numpy(q: np.ndarray, theta: np.ndarray, wind: np.ndarray | None = None, *,
                    normalisation: str = "thesis", dt_min: float = 1e-6
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The 2-D impulse response (3.7) and its Jacobian, written out by hand in numpy.

    The benchmark's third implementation (the test checks it against CasADi's AD).

    Parameters
    ----------
    q : (n, 3) array of [x, y, t] in m, m, s — eq. (3.10).
    theta : (7,) array [Dxx, Dyy, Dxy, C0, x0, y0, t0] — eq. (3.9).
    wind : (2,) array [Vx, Vy] in m/s (zeros when None).
    normalisation : "thesis" (``sqrt((4 pi)^3 dt^3 det D)``) or "physical" (``4 pi dt sqrt(det D)``).
    dt_min : samples with ``t - t0 <= dt_min`` are "not released yet": value and Jacobian 0.

    Returns
    -------
    c : (n,) concentration.
    jac : (n, 7) ``dc/dtheta``.
    """
    q = np.asarray(q, dtype=float)
    dxx, dyy, dxy, c0, x0, y0, t0 = (float(v) for v in theta)
    vx, vy = (0.0, 0.0) if wind is None else (float(wind[0]), float(wind[1]))
    a_dt, b_det, k = (1.5, 0.5, 1.5 * _LOG_4PI) if normalisation == "thesis" else (1.0, 0.5, _LOG_4PI)
    released = (q[:, 2] - t0) > dt_min
    dt = np.where(released, q[:, 2] - t0, 1.0)
    rx = q[:, 0] - x0 - vx * dt
    ry = q[:, 1] - y0 - vy * dt
    det = dxx * dyy - dxy**2
    num = dyy * rx**2 - 2.0 * dxy * rx * ry + dxx * ry**2
    quad = num / det
    e = -(k + a_dt * np.log(dt) + b_det * math.log(det)) - quad / (4.0 * dt)
    g = np.exp(e)
    c = np.where(released, c0 * g, 0.0)
    inv4dt = 1.0 / (4.0 * dt)
    dq_dxx = ry**2 / det - num * dyy / det**2
    dq_dyy = rx**2 / det - num * dxx / det**2
    dq_dxy = -2.0 * rx * ry / det + num * 2.0 * dxy / det**2
    dn_drx = 2.0 * dyy * rx - 2.0 * dxy * ry
    dn_dry = 2.0 * dxx * ry - 2.0 * dxy * rx
    de_ddt = (-a_dt / dt
              - ((dn_drx * (-vx) + dn_dry * (-vy)) / det) * inv4dt + quad / (4.0 * dt**2))
    jac = np.empty((q.shape[0], 7))
    jac[:, 0] = c * (-b_det * dyy / det - dq_dxx * inv4dt)
    jac[:, 1] = c * (-b_det * dxx / det - dq_dyy * inv4dt)
    jac[:, 2] = c * (2.0 * b_det * dxy / det - dq_dxy * inv4dt)
    jac[:, 3] = np.where(released, g, 0.0)
    jac[:, 4] = c * dn_drx / det * inv4dt
    jac[:, 5] = c * dn_dry / det * inv4dt
    jac[:, 6] = -c * de_ddt
    jac[~released] = 0.0
    return c, jac


def _points(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.column_stack([rng.uniform(40.0, 120.0, n), rng.uniform(40.0, 120.0, n),
                            rng.uniform(31.0, 1000.0, n)])


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float).reshape(-1), np.asarray(b, float).reshape(-1)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), np.finfo(float).tiny))


def _plume_jac_section(quick: bool, out: Path) -> dict:
    from optsample.codegen import compile_library, export_functions, write_sources
    from optsample.models import plume_model

    model = plume_model("advection-diffusion-2d")
    n = 10_000
    repeat = 5 if quick else 20
    rng = np.random.default_rng(0)
    q = _points(n, rng)
    wind = np.array([0.1, -0.05])
    theta = _TRUTH.copy()

    ex = export_functions(model, batch_size=8, include_rhc=False)
    write_sources(ex, out)
    tic = time.perf_counter()
    lib_path, _ = compile_library(out)
    compile_s = time.perf_counter() - tic
    lib = ctypes.CDLL(str(lib_path))
    dptr = ctypes.POINTER(ctypes.c_double)
    lib.osm_plume_jac_batch.argtypes = [ctypes.c_int, dptr, dptr, dptr, dptr, dptr]
    lib.osm_plume_jac_batch.restype = ctypes.c_int
    qc = np.ascontiguousarray(q)
    c_out = np.empty(n)
    j_out = np.empty((n, model.n_params))

    def c_batch():
        lib.osm_plume_jac_batch(n, qc.ctypes.data_as(dptr), theta.ctypes.data_as(dptr),
                                wind.ctypes.data_as(dptr), c_out.ctypes.data_as(dptr),
                                j_out.ctypes.data_as(dptr))

    ext = ca.external("osm_plume_jac", str(lib_path)).map(n)
    vm = ex.functions["osm_plume_jac"].map(n)
    qt = ca.DM(q.T)

    def c_external():
        return ext(qt, theta, wind)

    def casadi_vm():
        return vm(qt, theta, wind)

    def numpy_impl():
        return plume_jac_numpy(q, theta, wind)

    t_c, _ = median_time(c_batch, repeat)
    t_ext, _ = median_time(c_external, repeat)
    t_vm, _ = median_time(casadi_vm, repeat)
    t_np, _ = median_time(numpy_impl, repeat)

    c_vm, j_vm = (np.asarray(v) for v in casadi_vm())
    j_vm = j_vm.reshape(model.n_params, n, order="F").T
    c_np, j_np = numpy_impl()
    s = np.maximum(np.abs(theta), model.typical_scale)  # column scale: compare in scaled units
    return {
        "plume_jac_points": n,
        "plume_jac_c_ctypes_s": t_c,
        "plume_jac_c_external_s": t_ext,
        "plume_jac_casadi_python_s": t_vm,
        "plume_jac_numpy_s": t_np,
        "plume_jac_c_points_per_s": n / t_c,
        "plume_jac_casadi_python_points_per_s": n / t_vm,
        "plume_jac_numpy_points_per_s": n / t_np,
        "ratio_casadi_python_over_c": t_vm / t_c,
        "ratio_numpy_over_c": t_np / t_c,
        "ratio_c_external_over_c": t_ext / t_c,
        "max_rel_diff_c_vs_casadi": max(_rel(c_out, c_vm), _rel(j_out * s, j_vm * s)),
        "max_rel_diff_numpy_vs_casadi": max(_rel(c_np, c_vm), _rel(j_np * s, j_vm * s)),
        "library_compile_s": compile_s,
    }


def _rhc_problem(planner, model, rng: np.random.Generator):
    """A planning problem near the plume: a fitted estimate, the FIM of some samples so far."""
    from optsample.estimation import fisher_information

    q_past = np.column_stack([rng.uniform(70, 90, 12), rng.uniform(70, 90, 12),
                              np.linspace(200, 260, 12)])
    fim = fisher_information(model, q_past, _TRUTH, noise_std=planner.noise_std)
    state = np.array([72.0, 75.0, 0.3])
    params = planner.parameters(state, 260.0, _TRUTH, fim)
    lbx, ubx = planner.control_bounds()
    m = planner.margin + planner.radius
    n = planner.horizon
    lbg, ubg = np.tile([0.0 + m, 0.0 + m], n), np.tile([160.0 - m, 160.0 - m], n)
    x0 = np.tile([0.5 * planner.v_max, 0.0], n)
    return {"x0": x0, "p": params, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}


def _rhc_section(quick: bool, out: Path) -> dict:
    from optsample.codegen import compile_library, export_functions, write_sources
    from optsample.models import plume_model

    model = plume_model("advection-diffusion-2d")
    horizon = 2 if quick else 5
    ex = export_functions(model, batch_size=8, include_rhc=True, rhc_options={"horizon": horizon})
    if "osm_rhc" not in ex.functions:
        return {"rhc_status": f"not exported: {ex.skipped.get('osm_rhc')}"}
    from optsample.codegen import rhc_planner

    planner, _ = rhc_planner(model, ex.n_agents, {"horizon": horizon})
    write_sources(ex, out)
    tic = time.perf_counter()
    lib_path, _ = compile_library(out)
    compile_s = time.perf_counter() - tic
    c_rhc = ca.external("osm_rhc", str(lib_path))
    py_sqp = planner.solver_function("sqpmethod")
    py_ipopt = planner.solver_function("ipopt")
    prob = _rhc_problem(planner, model, np.random.default_rng(1))
    repeat = 5 if quick else 15
    res = {}
    for key, fn in (("c_sqpmethod", c_rhc), ("python_sqpmethod", py_sqp),
                    ("python_ipopt", py_ipopt)):
        t, _ = median_time(lambda fn=fn: fn(**prob), repeat)
        sol = fn(**prob)
        res[f"rhc_{key}_s"] = t
        res[f"rhc_{key}_objective"] = float(sol["f"])
    res["rhc_horizon"] = horizon
    res["rhc_n_agents"] = ex.n_agents
    res["rhc_ratio_python_ipopt_over_c"] = res["rhc_python_ipopt_s"] / res["rhc_c_sqpmethod_s"]
    res["rhc_ratio_python_sqpmethod_over_c"] = (res["rhc_python_sqpmethod_s"]
                                                / res["rhc_c_sqpmethod_s"])
    res["rhc_library_compile_s"] = compile_s
    return res


def run(quick: bool = False) -> dict:
    """The ``codegen`` section; see the module docstring. Needs a C compiler (gcc or $CC)."""
    from optsample.codegen import find_compiler

    if find_compiler() is None:
        return {"status": "skipped: no C compiler (gcc or $CC) on PATH"}
    with tempfile.TemporaryDirectory(prefix="optsample_bench_codegen_") as tmp:
        out = dict(_plume_jac_section(quick, Path(tmp) / "plume"))
        out.update(_rhc_section(quick, Path(tmp) / "rhc"))
    return out
