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

**A mission's fits** (:func:`mission_fits`): every ``Estimator.fit`` call of one Problem 1
lawnmower mission (the default study's configuration, from (20, 20), seed 0; 500 steps in the quick
form) is recorded with its inputs and replayed, today's path against the former one
(:func:`optsample.fastpath.legacy_paths`: the least-squares terms built with every product of
``g g^T``, so the 2-D block is a map of the one-sample function, and a fused evaluation at every
trial point) in interleaved rounds in the same process: the median CPU time of each, the median
of the per-round ratios, and whether the two give the same estimates, costs, covariances,
iteration counts and messages (they must: the same numbers bit for bit). Also today's path with
a fused evaluation at every trial (``nls._CHEAP_TRIALS`` off), as a ratio: what the cost-only
trials save. And the median time of one evaluation of the fused terms (former and today's) and
of the cost-only kernel at 2048 samples, and of one 32-sample block of the terms (as each step's
FIM update calls it), former and today's.

The measured figures are in docs/benchmarks.md (``optsample bench --markdown``); the history
behind the implementation choices is in docs/solver-notes.md.
"""

from __future__ import annotations

import time
from unittest import mock

import numpy as np
from scipy.optimize import least_squares

from optsample.bench import median_time
from optsample.estimation import Estimator, fit
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

__all__ = ["run", "problem", "mission_fits"]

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
    return mission_fits(quick) | {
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


def _kernel_times(quick: bool) -> dict:
    """Median seconds of one evaluation of the fit's fused terms (former and today's
    construction) and of the cost-only kernel, at 2048 samples of the benchmark problem."""
    from optsample.estimation import nls

    model, q, y, theta0 = problem(2048, seed=2)
    est = Estimator(model, noise_std=NOISE)
    if not est.compiled:
        return {}
    s = np.abs(theta0)
    data = (np.ascontiguousarray(q.T), y.reshape(1, -1), np.full((1, y.size), 1.0 / NOISE))
    ctx = est._context(s, data)
    from optsample.fastpath import legacy_paths

    with legacy_paths():
        ctx_former = est._context(s, data)
    z = theta0 / s
    n = 50 if quick else 300
    blocks = {}
    for former in (True, False):  # one block of 32 samples, as each step's FIM update calls it
        fn, _c, B = nls._sample_terms(model, None, former=former)
        args = [np.column_stack([q[:B], y[:B], np.full(B, 1.0 / NOISE)]), theta0.copy(),
                np.ones(theta0.size), np.zeros(2)]
        out = np.zeros(fn.nnz_out(0))
        buf, evaluate = fn.buffer()
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(out))
        blocks[former] = (evaluate, args, out, buf)  # the buffer reads args: keep them alive
    t_blocks = {True: [], False: []}
    for _ in range(10 * n):  # interleaved
        for former in (True, False):
            t0 = time.perf_counter()
            blocks[former][0]()
            t_blocks[former].append(time.perf_counter() - t0)
    return {"fit_cost_only_equals_fused_cost": bool(ctx.cost(z) == ctx.evaluate(z)[0]
                                                    == ctx_former.evaluate(z)[0]),
            "fit_terms_one_block_former_median_s": float(np.median(t_blocks[True])),
            "fit_terms_one_block_median_s": float(np.median(t_blocks[False])),
            "fit_terms_one_block_equal_to_former": bool(np.array_equal(blocks[True][2],
                                                                       blocks[False][2])),
            "fit_terms_2048_former_median_s": median_time(lambda: ctx_former.evaluate(z), n)[0],
            "fit_terms_2048_median_s": median_time(lambda: ctx.evaluate(z), n)[0],
            "fit_cost_only_2048_median_s": median_time(lambda: ctx.cost(z), n)[0],
            "fit_terms_compiled_blocks": nls._sample_terms(model, None)[2]}


def mission_fits(quick: bool = False) -> dict:
    """A Problem 1 lawnmower mission's fits recorded and replayed, former path against today's
    (module notes): medians, ratio, identity of the results, and the kernel timings."""
    from optsample.bench.problem1 import _config
    from optsample.estimation import nls
    from optsample.experiments import problem1
    from optsample.fastpath import legacy_paths

    cfg = _config(quick)
    calls = []
    real_fit = Estimator.fit

    def record(self, q, y, theta0, **kw):
        calls.append((self, np.array(q), np.array(y), np.array(theta0), dict(kw)))
        return real_fit(self, q, y, theta0, **kw)

    with mock.patch.object(Estimator, "fit", record):
        problem1.simulate(cfg, "lawnmower", [20.0, 20.0], int(cfg["seed"]))

    def replay(legacy: bool, cheap: bool = True):
        saved = nls._CHEAP_TRIALS
        nls._CHEAP_TRIALS = cheap
        try:
            with legacy_paths(legacy):
                c0 = time.process_time()
                out = [est.fit(q, y, th, **kw) for est, q, y, th, kw in calls]
                return time.process_time() - c0, out
        finally:
            nls._CHEAP_TRIALS = saved

    def same(a, b) -> bool:
        return (np.array_equal(a.theta, b.theta) and a.cost == b.cost and a.n_iter == b.n_iter
                and a.message == b.message and np.array_equal(a.covariance, b.covariance,
                                                              equal_nan=True))

    _, former = replay(True)  # untimed: the former terms' compilation, once per process
    _, fast = replay(False)
    _, fused = replay(False, cheap=False)
    identical = len(former) == len(fast) == len(fused) and all(
        same(a, b) and same(a, c) for a, b, c in zip(fast, former, fused))
    t_former, t_fast, t_fused = [], [], []
    for _ in range(2 if quick else 7):  # interleaved: a change of load hits all alike
        t_former.append(replay(True)[0])
        t_fast.append(replay(False)[0])
        t_fused.append(replay(False, cheap=False)[0])
    return {"mission_fits_strategy": "lawnmower from (20, 20), seed 0, "
                                     f"{cfg['mission']['steps']} steps",
            "mission_fits_n": len(calls),
            "mission_fits_iterations": int(sum(e.n_iter for e in fast)),
            "mission_fits_former_cpu_median_s": float(np.median(t_former)),
            "mission_fits_cpu_median_s": float(np.median(t_fast)),
            "mission_fits_speedup_former_over_today": float(np.median(np.array(t_former)
                                                                      / np.array(t_fast))),
            "mission_fits_fused_trials_cpu_median_s": float(np.median(t_fused)),
            "mission_fits_cost_only_trials_time_ratio": float(np.median(np.array(t_fast)
                                                                        / np.array(t_fused))),
            "mission_fits_identical_to_former": bool(identical)} | _kernel_times(quick)
