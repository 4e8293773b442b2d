"""Benchmark section ``estimation``: CasADi Gauss–Newton against ``scipy.optimize.least_squares``
on 600 noisy samples of the Table 7.1 plume (:func:`problem`), with the same final cost; the
problem and the baseline's settings are in docs/performance.md.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from optsample.bench import median_time
from optsample.estimation import Estimator, fit
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

__all__ = ["run", "problem"]

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1
NOISE = 0.5


def problem(n: int = 600, seed: int = 0):
    """``(model, q (n, 3), y (n,), theta0 (7,))`` of the benchmark."""
    model = plume_model("advection-diffusion-2d")
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n), rng.uniform(100, 1000, n)])
    y = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, NOISE, n)
    return model, q, y, 1.2 * TRUTH


def _timed_rounds(fits: dict, repeat: int) -> dict[str, np.ndarray]:
    """Each of ``fits`` (name -> callable) timed once per round for ``repeat`` rounds,
    interleaved so that a change of load on a shared machine hits all alike: name -> (repeat,) s."""
    times: dict[str, list] = {name: [] for name in fits}
    for _ in range(repeat):
        for name, fn in fits.items():
            times[name].append(median_time(fn, 1, warmup=0)[0])
    return {name: np.array(v) for name, v in times.items()}


def _evaluation_times(model, quick: bool) -> dict:
    """Median times of value and Jacobian at 100,000 points (20,000 with ``quick``)."""
    n_eval = 20_000 if quick else 100_000
    rng = np.random.default_rng(1)
    qe = np.column_stack([rng.uniform(0, 160, n_eval), rng.uniform(0, 160, n_eval),
                          rng.uniform(0, 1500, n_eval)])
    qeT = np.ascontiguousarray(qe.T)
    repeat = 3 if quick else 7
    return {
        "eval_points": int(n_eval),
        "value_jacobian_casadi_function_median_s": median_time(
            lambda: model.jacobian_function(qeT, TRUTH, np.zeros(2)), repeat)[0],
        "value_jacobian_model_method_median_s": median_time(
            lambda: model.value_and_jacobian(qe, TRUTH), repeat)[0],
    }


def run(quick: bool = False) -> dict:
    """Medians (s), their ratio, the final costs' relative difference, and evaluation timings."""
    repeat = 5 if quick else 21
    model, q, y, theta0 = problem()
    qT = np.ascontiguousarray(q.T)
    zero_wind = np.zeros(2)
    estimators = {"gn": Estimator(model, noise_std=NOISE, method="gauss-newton"),
                  "vm": Estimator(model, noise_std=NOISE, method="gauss-newton", jit=False),
                  "lm": Estimator(model, noise_std=NOISE, method="levenberg-marquardt")}
    fits = {name: e.fit(q, y, theta0) for name, e in estimators.items()}
    gn, lm = fits["gn"], fits["lm"]
    n_res = [0]

    def residual(theta):
        n_res[0] += 1
        return (y - np.asarray(model.function(qT, theta, zero_wind)).ravel()) / NOISE

    def scipy_fit():
        return least_squares(residual, theta0, x_scale=np.abs(theta0))

    sp = scipy_fit()
    n_res[0] = 0
    scipy_fit()
    nfev_total = n_res[0]
    t = _timed_rounds({"gn": lambda: estimators["gn"].fit(q, y, theta0),
                       "vm": lambda: estimators["vm"].fit(q, y, theta0), "sp": scipy_fit,
                       "lm": lambda: estimators["lm"].fit(q, y, theta0)}, repeat)
    ratio = float(np.median(t["sp"] / t["gn"]))  # the median of the per-round ratios
    t_gn_build, _ = median_time(lambda: fit(model, q, y, theta0, noise_std=NOISE), 3, warmup=0)
    rel_cost = max(abs(e.cost - sp.cost) for e in fits.values()) / abs(sp.cost)
    return {
        "n_samples": int(len(y)),
        "start": "20% above every Table 7.1 parameter",
        "gn_success": bool(gn.success),
        "gn_iterations": int(gn.n_iter),
        "gn_compiled_c": bool(estimators["gn"].compiled),
        "gn_fit_median_s": float(np.median(t["gn"])),
        "gn_fit_casadi_vm_no_jit_median_s": float(np.median(t["vm"])),
        "gn_fit_oneoff_fit_call_median_s": t_gn_build,
        "scipy_lsq_fd_median_s": float(np.median(t["sp"])),
        "scipy_lsq_nfev_per_fit_incl_fd": int(nfev_total),
        "scipy_lsq_status": int(sp.status),
        "speedup_scipy_over_gn": ratio,
        "speedup_scipy_over_gn_no_jit": float(np.median(t["sp"] / t["vm"])),
        "lm_iterations": int(lm.n_iter),
        "lm_fit_median_s": float(np.median(t["lm"])),
        "speedup_scipy_over_lm": float(np.median(t["sp"] / t["lm"])),
        "speedup_target": 10.0,
        "speedup_target_met": bool(ratio >= 10.0),
        "gn_final_cost": float(gn.cost),
        "scipy_final_cost": float(sp.cost),
        "final_cost_rel_diff": float(rel_cost),
        "final_theta_max_rel_diff": float(np.max(np.abs(gn.theta - sp.x) / np.abs(sp.x))),
        **_evaluation_times(model, quick),
        "repeats": int(repeat),
    }
