"""Benchmark section ``codegen``: the generated C (``osm_plume_jac``, ``osm_rhc``) against CasADi
from Python and plain NumPy (:func:`plume_jac_numpy`, :func:`rhc_sequence`); docs/performance.md.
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
from optsample.bench.estimation import TRUTH

__all__ = ["plume_jac_numpy", "run"]

_LOG_4PI = math.log(4.0 * math.pi)


def plume_jac_numpy(q: np.ndarray, theta: np.ndarray, wind: np.ndarray | None = None, *,
                    normalisation: str = "thesis", dt_min: float = 1e-6
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The 2-D impulse response (3.7) and its Jacobian, written out by hand in numpy (the test
    checks it against CasADi's AD).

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


def _compiled(ex, out: Path) -> tuple[Path, float]:
    """The export ``ex`` written and compiled in ``out``: (library path, compile time s)."""
    from optsample.codegen import compile_library, write_sources

    write_sources(ex, out)
    tic = time.perf_counter()
    lib_path, _ = compile_library(out)
    return lib_path, time.perf_counter() - tic


def _plume_jac_library(model, out: Path):
    """The export of ``model`` without the planner, compiled in ``out``: (the export, library
    path, compile time s, the library with ``osm_plume_jac_batch``'s ctypes signature set)."""
    from optsample.codegen import export_functions

    ex = export_functions(model, batch_size=8, include_rhc=False)
    lib_path, compile_s = _compiled(ex, out)
    lib = ctypes.CDLL(str(lib_path))
    dptr = ctypes.POINTER(ctypes.c_double)
    lib.osm_plume_jac_batch.argtypes = [ctypes.c_int, dptr, dptr, dptr, dptr, dptr]
    lib.osm_plume_jac_batch.restype = ctypes.c_int
    return ex, lib_path, compile_s, lib


def _plume_jac_section(quick: bool, out: Path) -> dict:
    from optsample.models import plume_model

    model = plume_model("advection-diffusion-2d")
    n = 10_000
    repeat = 5 if quick else 20
    q = _points(n, np.random.default_rng(0))
    wind = np.array([0.1, -0.05])
    theta = TRUTH.copy()
    ex, lib_path, compile_s, lib = _plume_jac_library(model, out)
    dptr = ctypes.POINTER(ctypes.c_double)
    qc = np.ascontiguousarray(q)
    c_out = np.empty(n)
    j_out = np.empty((n, model.n_params))
    ext = ca.external("osm_plume_jac", str(lib_path)).map(n)
    vm = ex.functions["osm_plume_jac"].map(n)
    qt = ca.DM(q.T)
    impls = {
        "c_ctypes": lambda: lib.osm_plume_jac_batch(
            n, qc.ctypes.data_as(dptr), theta.ctypes.data_as(dptr), wind.ctypes.data_as(dptr),
            c_out.ctypes.data_as(dptr), j_out.ctypes.data_as(dptr)),
        "c_external": lambda: ext(qt, theta, wind),
        "casadi_python": lambda: vm(qt, theta, wind),
        "numpy": lambda: plume_jac_numpy(q, theta, wind),
    }
    t = {key: median_time(fn, repeat)[0] for key, fn in impls.items()}
    c_vm, j_vm = (np.asarray(v) for v in impls["casadi_python"]())
    j_vm = j_vm.reshape(model.n_params, n, order="F").T
    c_np, j_np = impls["numpy"]()
    s = np.maximum(np.abs(theta), model.typical_scale)  # column scale: compare in scaled units
    res: dict = {"plume_jac_points": n}
    res.update({f"plume_jac_{key}_s": t[key] for key in impls})
    res["plume_jac_c_points_per_s"] = n / t["c_ctypes"]
    for key in ("casadi_python", "numpy"):
        res[f"plume_jac_{key}_points_per_s"] = n / t[key]
    for key in ("casadi_python", "numpy", "c_external"):
        res[f"ratio_{key}_over_c"] = t[key] / t["c_ctypes"]
    res["max_rel_diff_c_vs_casadi"] = max(_rel(c_out, c_vm), _rel(j_out * s, j_vm * s))
    res["max_rel_diff_numpy_vs_casadi"] = max(_rel(c_np, c_vm), _rel(j_np * s, j_vm * s))
    res["library_compile_s"] = compile_s
    return res


def rhc_sequence(planner, model, solvers: dict, steps: int, *, repeat: int = 3,
                 reference: str = "python_ipopt") -> dict:
    """Warm-started receding-horizon steps near the Table 7.1 plume, each solved by every solver.

    Each solver in ``solvers`` (``name -> nlpsol-signature Function``) solves the same NLP, with
    the planner's bounds, from the previous ``reference`` solution shifted by one step; the
    reference's first control is applied and its samples' FIM added.

    Returns
    -------
    dict
        ``times[name]`` (steps,) s: the fastest of ``repeat`` solves per step;
        ``objectives[name]`` (steps,): ``f = -(log det - effort)`` each reached;
        ``status[name]`` (steps,) solver return statuses; ``problems``: the steps' solver
        arguments (x0, p, bounds), for a test to replay.
    """
    from optsample.estimation import fisher_information

    rng = np.random.default_rng(1)
    q_past = np.column_stack([rng.uniform(70, 90, 12), rng.uniform(70, 90, 12),
                              np.linspace(200, 260, 12)])
    fim = fisher_information(model, q_past, TRUTH, noise_std=planner.noise_std)
    state = np.array([72.0, 75.0, 0.3])
    t = 260.0
    n = planner.horizon
    u_prev = np.zeros(2)
    x0 = np.tile([0.5 * planner.v_max, 0.0], n)
    lbx, ubx = planner.control_bounds()
    times = {k: [] for k in solvers}
    objectives = {k: [] for k in solvers}
    status = {k: [] for k in solvers}
    problems = []
    for _ in range(steps):
        params = planner.parameters(state, t, TRUTH, fim, u_prev=u_prev)
        lbg, ubg = planner.constraint_bounds(state)
        prob = {"x0": x0, "p": params, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        problems.append(prob)
        sols = {}
        for key, fn in solvers.items():
            best = math.inf
            for _ in range(repeat):
                tic = time.perf_counter()
                sols[key] = fn(**prob)
                best = min(best, time.perf_counter() - tic)
            times[key].append(best)
            objectives[key].append(float(sols[key]["f"]))
            try:
                status[key].append(str(fn.stats().get("return_status", "")))
            except RuntimeError:
                status[key].append("unknown")
        u = np.clip(np.asarray(sols[reference]["x"]).reshape(-1), lbx, ubx)
        q1 = planner.evaluate(u, params)["q"][:planner.n_agents]
        state = planner.rollout(state, u[:2])[1]
        t += planner.Ts
        fim = fim + fisher_information(model, q1, TRUTH, noise_std=planner.noise_std)
        u_prev = u[:2].copy()
        x0 = np.concatenate([u[2:], u[-2:]])
    return {"times": {k: np.array(v) for k, v in times.items()},
            "objectives": {k: np.array(v) for k, v in objectives.items()},
            "status": status, "problems": problems}


def _rhc_section(quick: bool, out: Path) -> dict:
    """``osm_rhc`` compiled at N = 5 and N = 10 (N = 2 and 5 with ``quick``) against Python."""
    res: dict = {}
    for horizon in ((2, 5) if quick else (5, 10)):
        res.update(_rhc_horizon(horizon, 6 if quick else 20, out / f"N{horizon}"))
    return res


def _rhc_horizon(horizon: int, steps: int, out: Path) -> dict:
    from optsample.codegen import RHC_SOURCE, export_functions, rhc_planner
    from optsample.models import plume_model

    model = plume_model("advection-diffusion-2d")
    tag = f"rhc_N{horizon}"
    tic = time.perf_counter()
    ex = export_functions(model, batch_size=8, include_rhc=True, rhc_options={"horizon": horizon})
    export_s = time.perf_counter() - tic
    if "osm_rhc" not in ex.functions:
        return {f"{tag}_status": f"not exported: {ex.skipped.get('osm_rhc')}"}
    planner, _ = rhc_planner(model, ex.n_agents, {"horizon": horizon})
    lib_path, compile_s = _compiled(ex, out)
    solvers = {"c_sqpmethod": ca.external("osm_rhc", str(lib_path)),
               "python_sqpmethod": planner.solver_function("sqpmethod"),
               "python_ipopt": planner.solver_function("ipopt")}
    seq = rhc_sequence(planner, model, solvers, steps)
    tm, ob = seq["times"], seq["objectives"]
    res: dict = {f"{tag}_steps": steps, f"{tag}_n_agents": ex.n_agents}
    for key in solvers:
        res[f"{tag}_{key}_median_s"] = float(np.median(tm[key]))
        res[f"{tag}_{key}_max_s"] = float(np.max(tm[key]))
    best_py = np.minimum(tm["python_ipopt"], tm["python_sqpmethod"])
    res[f"{tag}_c_over_best_python_median"] = float(np.median(tm["c_sqpmethod"] / best_py))
    for other in ("python_ipopt", "python_sqpmethod"):
        res[f"{tag}_c_over_{other}_median"] = float(np.median(tm["c_sqpmethod"] / tm[other]))
    for other in ("python_ipopt", "python_sqpmethod"):
        rel = (ob["c_sqpmethod"] - ob[other]) / np.maximum(np.abs(ob[other]), 1.0)
        res[f"{tag}_objective_gap_c_vs_{other}_max_abs_rel"] = float(np.max(np.abs(rel)))
        res[f"{tag}_objective_gap_c_vs_{other}_median_rel"] = float(np.median(rel))
    res[f"{tag}_python_ipopt_statuses"] = _status_counts(seq["status"]["python_ipopt"])
    res[f"{tag}_c_file_bytes"] = (out / f"{RHC_SOURCE}.c").stat().st_size
    res[f"{tag}_library_compile_s"] = compile_s
    res[f"{tag}_export_s"] = export_s
    return res


def _status_counts(statuses) -> str:
    keys = sorted(set(statuses))
    return ", ".join(f"{k}: {statuses.count(k)}" for k in keys)


def run(quick: bool = False) -> dict:
    """The ``codegen`` section. Needs a C compiler (gcc or $CC)."""
    from optsample.codegen import find_compiler

    if find_compiler() is None:
        return {"status": "skipped: no C compiler (gcc or $CC) on PATH"}
    with tempfile.TemporaryDirectory(prefix="optsample_bench_codegen_") as tmp:
        out = dict(_plume_jac_section(quick, Path(tmp) / "plume"))
        out.update(_rhc_section(quick, Path(tmp) / "rhc"))
    return out
