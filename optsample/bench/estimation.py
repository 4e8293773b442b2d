"""Benchmark section ``estimation``: CasADi Gauss–Newton against scipy's least_squares.

Problem: 600 noisy samples of the Table 7.1 plume (truth field, thesis normalisation; random points
in a 40 m square around the source, 100..1000 s, noise std 0.5), start 20% above every parameter
(Table 7.1's "twenty percent away", applied to the source position too).

* CasADi: :class:`optsample.estimation.Estimator` (trust-region Gauss–Newton, exact AD
  Jacobian), built once, timed per fit; with its per-sample terms JIT-compiled to C (default when
  a C compiler works) and on CasADi's virtual machine (``jit=False``). The one-off ``fit()``
  call (graphs built each time; the JIT code is cached per model) is timed too.
* Baseline: ``scipy.optimize.least_squares`` (trf) on the same residuals ``(y - C) / sigma``
  (evaluated by the same CasADi model function), its default 2-point finite-difference Jacobian,
  default tolerances, and ``x_scale = |theta0|`` (without a scale it stalls far from the minimum
  from this start, so the costs would not agree).

Both must reach the same final cost (relative difference reported; the issue asks <= 1e-6).
Also the median time to evaluate value and Jacobian at 100,000 points.

The measured figures are in docs/benchmarks.md (``optsample bench --markdown``); the history
behind the implementation choices is in docs/solver-notes.md.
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


def run(quick: bool = False) -> dict:
    """Medians (s), their ratio, the final costs' relative difference, and evaluation timings."""
    repeat = 5 if quick else 21
    model, q, y, theta0 = problem()
    qT = np.ascontiguousarray(q.T)
    zero_wind = np.zeros(2)

    est = Estimator(model, noise_std=NOISE, method="gauss-newton")
    gn = est.fit(q, y, theta0)
    est_vm = Estimator(model, noise_std=NOISE, method="gauss-newton", jit=False)
    gn_vm = est_vm.fit(q, y, theta0)
    est_lm = Estimator(model, noise_std=NOISE, method="levenberg-marquardt")
    lm = est_lm.fit(q, y, theta0)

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
    # interleaved, so that a change of load on a shared machine hits both sides alike; the
    # ratio is the median of the per-round ratios
    t_gn_all, t_vm_all, t_sp_all, t_lm_all = [], [], [], []
    for _ in range(repeat):
        t_gn_all.append(median_time(lambda: est.fit(q, y, theta0), 1, warmup=0)[0])
        t_vm_all.append(median_time(lambda: est_vm.fit(q, y, theta0), 1, warmup=0)[0])
        t_sp_all.append(median_time(scipy_fit, 1, warmup=0)[0])
        t_lm_all.append(median_time(lambda: est_lm.fit(q, y, theta0), 1, warmup=0)[0])
    t_gn, t_vm, t_sp = (float(np.median(v)) for v in (t_gn_all, t_vm_all, t_sp_all))
    ratio = float(np.median(np.array(t_sp_all) / np.array(t_gn_all)))
    ratio_vm = float(np.median(np.array(t_sp_all) / np.array(t_vm_all)))
    ratio_lm = float(np.median(np.array(t_sp_all) / np.array(t_lm_all)))
    t_gn_build, _ = median_time(lambda: fit(model, q, y, theta0, noise_std=NOISE), 3, warmup=0)

    rel_cost = max(abs(e.cost - sp.cost) for e in (gn, gn_vm, lm)) / abs(sp.cost)
    rel_theta = float(np.max(np.abs(gn.theta - sp.x) / np.abs(sp.x)))

    n_eval = 20_000 if quick else 100_000
    rng = np.random.default_rng(1)
    qe = np.column_stack([rng.uniform(0, 160, n_eval), rng.uniform(0, 160, n_eval),
                          rng.uniform(0, 1500, n_eval)])
    qeT = np.ascontiguousarray(qe.T)
    t_vj_fn, _ = median_time(lambda: model.jacobian_function(qeT, TRUTH, zero_wind), 3 if quick else 7)
    t_vj, _ = median_time(lambda: model.value_and_jacobian(qe, TRUTH), 3 if quick else 7)
    return {
        "n_samples": int(len(y)),
        "start": "20% above every Table 7.1 parameter",
        "gn_success": bool(gn.success),
        "gn_iterations": int(gn.n_iter),
        "gn_compiled_c": bool(est.compiled),
        "gn_fit_median_s": t_gn,
        "gn_fit_casadi_vm_no_jit_median_s": t_vm,
        "gn_fit_oneoff_fit_call_median_s": t_gn_build,
        "scipy_lsq_fd_median_s": t_sp,
        "scipy_lsq_nfev_per_fit_incl_fd": int(nfev_total),
        "scipy_lsq_status": int(sp.status),
        "speedup_scipy_over_gn": ratio,
        "speedup_scipy_over_gn_no_jit": ratio_vm,
        "lm_iterations": int(lm.n_iter),
        "lm_fit_median_s": float(np.median(t_lm_all)),
        "speedup_scipy_over_lm": ratio_lm,
        "speedup_target": 10.0,
        "speedup_target_met": bool(ratio >= 10.0),
        "gn_final_cost": float(gn.cost),
        "scipy_final_cost": float(sp.cost),
        "final_cost_rel_diff": float(rel_cost),
        "final_theta_max_rel_diff": rel_theta,
        "eval_points": int(n_eval),
        "value_jacobian_casadi_function_median_s": t_vj_fn,
        "value_jacobian_model_method_median_s": t_vj,
        "repeats": int(repeat),
    }
