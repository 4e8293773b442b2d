"""Benchmark section ``horizon``: planning time per receding-horizon step, Ipopt against
sqpmethod + qrqp, on a warm-started loop on the Problem 1 plume; docs/performance.md.
"""

from __future__ import annotations

import time

import numpy as np

from optsample.bench.estimation import TRUTH

__all__ = ["run"]

_NOISE = 1.0e-3
_TS = 5.0


def _context(form, centre, t, F):
    from optsample.planning.protocol import PlanContext
    from optsample.robots import FleetState

    n = form.n_agents
    sensors = form.positions(centre, 0.0)
    fleet = FleetState(np.column_stack([sensors, np.zeros(n)]),
                       np.tile([centre[0], centre[1], 0.0], (n, 1)), t)
    return PlanContext(t=t, step=0, centre=np.asarray(centre, float), heading=0.0, fleet=fleet,
                       sensor_xy=sensors, q=np.zeros((0, 3)), y=np.zeros(0), theta_hat=TRUTH,
                       estimate=None, fim=F, wind_at_agents=np.zeros((n, 2)),
                       concentration_at_agents=np.zeros(n))


def _loop(model, form, horizon: int, solver: str, steps: int) -> dict:
    from optsample.estimation import fisher_information, logdet_spd, parameter_scale, scale_fim
    from optsample.planning.horizon import HorizonPlanner

    t_build = time.perf_counter()
    hp = HorizonPlanner(model, form, horizon=horizon, Ts=_TS, noise_std=_NOISE, v_max=1.0,
                        omega_max=0.2, region=(0.0, 0.0, 160.0, 160.0), solver=solver)
    t_build = time.perf_counter() - t_build
    t = 1500.0
    q = []
    for k in range(20):
        for p in form.positions(np.array([55.0 + 1.0 * k, 60.0]), 0.0):
            q.append([p[0], p[1], t - (20 - k) * _TS])
    F = fisher_information(model, np.array(q), TRUTH, noise_std=_NOISE)
    centre = np.array([75.0, 60.0])
    hp.reset()
    times, iters, conv, fb, retry, gaps = [], [], 0, 0, 0, []
    for _ in range(steps):
        ctx = _context(form, centre, t, F)
        ref = None
        if solver != "ipopt":
            # Ipopt on the same NLP from the same start (solve() leaves the warm start alone)
            psi = 0.0 if hp.heading is None else hp.heading
            ref = hp.solve(np.array([centre[0], centre[1], psi]), t, TRUTH, F,
                           formation_heading=0.0, solver="ipopt")
        tic = time.perf_counter()
        dec = hp.plan(ctx)
        times.append(time.perf_counter() - tic)
        if dec.info.get("fallback"):
            fb += 1
        else:
            iters.append(dec.info["n_iter"])
            status = dec.info["solver_status"]
            conv += "accepted" not in status and "retried" not in status
            retry += "retried" in status
            if ref is not None and ref.success:
                gaps.append(dec.info["objective"] - ref.objective)
        centre = centre + _TS * np.asarray(dec.velocity)
        t += _TS
        pts = form.positions(centre, 0.0)
        F = F + fisher_information(model, np.column_stack([pts, np.full(len(pts), t)]), TRUTH,
                                   noise_std=_NOISE)
    ld = logdet_spd(scale_fim(F, parameter_scale(model, TRUTH)))[0]
    ms = np.array(times) * 1e3
    extra = {}
    if solver != "ipopt":
        nan = float("nan")
        extra = {"retry_share": retry / steps,
                 "objective_gap_vs_ipopt_median": float(np.median(gaps)) if gaps else nan,
                 "objective_gap_vs_ipopt_min": float(np.min(gaps)) if gaps else nan,
                 "objective_gap_vs_ipopt_max": float(np.max(gaps)) if gaps else nan}
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "mean_iter": float(np.mean(iters)) if iters else float("nan"),
            "converged_share": conv / steps, "fallback_share": fb / steps,

            "final_logdet": float(ld), "build_s": float(t_build), **extra}


def run(quick: bool = False) -> dict:
    """Planning time per step for N in {5, 10, 20} (4 agents), Ipopt against sqpmethod+qrqp:
    ``<solver>_N<N>_<metric>``, the median ratio per N and the 100 ms target at N = 10."""
    from optsample.models import plume_model
    from optsample.robots import Formation

    model = plume_model("advection-diffusion-2d")
    form = Formation.square(10.0)
    steps = 6 if quick else 25
    horizons = (5, 10) if quick else (5, 10, 20)
    out: dict = {"agents": form.n_agents, "steps_per_loop": steps, "Ts_s": _TS}
    for N in horizons:
        med = {}
        for solver in ("ipopt", "sqpmethod"):
            r = _loop(model, form, N, solver, steps)
            med[solver] = r["median_ms"]
            for key, value in r.items():
                out[f"{solver}_N{N}_{key}"] = value
        out[f"sqp_over_ipopt_median_N{N}"] = med["sqpmethod"] / med["ipopt"]
    if "ipopt_N10_median_ms" in out:
        out["target_100ms_at_N10_met"] = "yes" if out["ipopt_N10_median_ms"] <= 100.0 else "no"
    return out
