"""Greedy D-optimal ascent (6.5)-(6.6) against receding-horizon D-optimal plans.

The Problem 1 scenario (Secs. 6.1, 7.1) built by :func:`optsample.experiments.problem1.build`;
strategies ``greedy`` and ``horizon-N`` for every N in ``horizons``
(:class:`~optsample.planning.horizon.HorizonPlanner` after the same sweep). Problem 1's sections in
:data:`SHARED` are its schema's own fields. Per run: final relative errors, log det of the FIM at
the truth over time, times to tolerance and planning time per step, summarised per strategy. The
design of the comparison: ``docs/experiments.md``, "Greedy against receding horizon"; what it
measured: docs/results.md.
"""

from __future__ import annotations

import copy
import time
import warnings
from pathlib import Path

import numpy as np

from optsample.config import Field, defaults_of
from optsample.errors import ConfigError
from optsample.experiments import problem1

__all__ = ["SCHEMA", "CHECKS", "quick", "run", "summary", "run_one", "build",
           "strategies", "PARAMS"]

PARAMS = problem1.PARAMS
#: Problem 1's sections used unchanged by this study (their keys and meaning).
SHARED = ("seed", "plume", "region", "starts", "measurement", "mission", "formation",
          "controller", "fit", "greedy", "sweep")


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------
#: This study's schema: Problem 1's sections in :data:`SHARED` (the same fields, defaults and
#: reasons) plus its own keys. studies/greedy_vs_horizon.yaml sets what differs.
SCHEMA = {
    **{k: problem1.SCHEMA[k] for k in SHARED},
    "seeds": Field(20, ge=1, doc="noise seeds per start (>= 20 seeds x 3 starts); run k uses "
                                 "seed + k"),
    "horizon": {  # optsample.planning.horizon.HorizonPlanner, after the same sweep
        "v_max": Field(1.0, gt=0.0, unit="m/s", doc="centre speed limit: greedy's v_sat, so "
                                                     "neither is faster"),
        "omega_max": Field(0.2, gt=0.0, unit="rad/s", doc="centre turn rate: turning radius 5 m "
                                                           "at 1 m/s"),
        "effort_weight": Field(1.0e-3, ge=0.0, doc="rho of the effort term: only breaks ties "
                                                   "where information is flat"),
        "regularisation": Field(1.0e-6, gt=0.0, doc="delta added to the scaled FIM: greedy's "
                                                    "regularisation, the same criterion"),
        "solver": Field("ipopt", choices=("ipopt", "sqpmethod"),
                        doc="sqpmethod+qrqp is the C-exportable option (slower here, see the "
                            "bench)"),
        "max_iter": Field(100, ge=1, doc="iteration limit per solve; warm-started solves need "
                                         "~10-30"),
        "margin_m": Field(1.0, ge=0.0, unit="m", doc="clearance of the formation from the "
                                                      "region's edge"),
        "accel_max": Field(None, type=float, nullable=True, gt=0.0, unit="m/s^2",
                           doc="no acceleration limit (null): the formation controller has none "
                               "either"),
        "omega_accel_max": Field(None, type=float, nullable=True, gt=0.0, unit="rad/s^2",
                                 doc="no turn-rate acceleration limit (null), as accel_max"),
        "discretisation": Field("exact", choices=("exact", "rk4"),
                                doc="exact constant-input unicycle step (5.1)"),
    },
    "horizons": Field([5, 10, 20], unique=True, items=Field(1, ge=1),
                      doc="the horizons N compared with the greedy step"),
    "tolerance_rel": Field(0.05, gt=0.0, doc="time until every parameter is within 5 % of the "
                                             "truth"),
    "figures": Field(True, doc="log det and error bands; the first seed's trajectories per start"),
    "logs": Field(True, doc="the first seed's mission logs (.npz)"),
}


def _problem1_cfg(cfg: dict) -> dict:
    """A complete problem1 configuration with this study's shared sections."""
    p1 = defaults_of(problem1.SCHEMA)
    p1.update({k: copy.deepcopy(cfg[k]) for k in SHARED})
    return p1


def _check_problem1(cfg: dict) -> None:
    """Problem 1's cross-field rules on the shared sections (det D, region, starts inside)."""
    p1 = _problem1_cfg(cfg)
    for check in problem1.CHECKS:
        check(p1)


#: Cross-field rules, run after the schema's own checks.
CHECKS = (_check_problem1,)


def quick(cfg: dict) -> dict:
    """The --quick form: two starts, one seed, at most 150 steps, horizons <= 10."""
    out = copy.deepcopy(cfg)
    out["starts"] = [list(s) for s in out["starts"][:2]]
    out["seeds"] = 1
    out["mission"]["steps"] = min(int(out["mission"]["steps"]), 150)
    out["horizons"] = [h for h in out["horizons"] if h <= 10][:2] or out["horizons"][:1]
    return out


def strategies(cfg: dict) -> list[str]:
    """Strategy names of a study: ``greedy`` and ``horizon-N`` for each N."""
    return ["greedy"] + [f"horizon-{int(h)}" for h in cfg["horizons"]]


# ----------------------------------------------------------------------------------------------
# building and one run
# ----------------------------------------------------------------------------------------------
def build(cfg: dict, strategy: str) -> dict:
    """Problem 1's mission objects (:func:`problem1.build`) with the strategy's planner."""
    from optsample.planning.base import ExploreThenExploit
    from optsample.planning.horizon import HorizonPlanner

    b = problem1.build(_problem1_cfg(cfg), "greedy")
    if strategy == "greedy":
        return b
    if not strategy.startswith("horizon-"):
        raise ConfigError(f"strategy must be 'greedy' or 'horizon-N', got {strategy!r}")
    n = int(strategy.split("-", 1)[1])
    greedy = b["planner"]
    h = cfg["horizon"]
    hp = HorizonPlanner(
        b["model"], greedy.exploit.formation, horizon=n, Ts=b["Ts"], noise_std=b["noise_std"],
        v_max=h["v_max"], omega_max=h["omega_max"], wind=b["wind"], region=b["region"],
        margin=h["margin_m"], accel_max=h["accel_max"], omega_accel_max=h["omega_accel_max"],
        effort_weight=h["effort_weight"], regularisation=h["regularisation"],
        solver=h["solver"], discretisation=h["discretisation"], max_iter=h["max_iter"],
        fallback=greedy.exploit, name=strategy)
    b["planner"] = ExploreThenExploit(greedy.explore, hp, name=strategy)
    return b


def _logdet_truth_curve(model, log, truth: np.ndarray, noise: float, wind) -> np.ndarray:
    """log det (scaled at the truth) of the FIM at the truth of the samples up to each step."""
    from optsample.estimation import logdet_spd, parameter_scale

    s = parameter_scale(model, truth)
    jac = model.jacobian(np.asarray(log.q), truth, wind) * s[None, :]
    steps = np.asarray(log.sample_step)
    out = np.full(log.n_steps, -np.inf)
    F = np.zeros((len(s), len(s)))
    for k in range(log.n_steps):
        J = jac[steps == k]
        F = F + J.T @ J / noise**2
        out[k] = logdet_spd(F)[0]
    return out


def _first_time_within(rel_err: np.ndarray, t: np.ndarray, tol: float) -> float | None:
    """First time (s, from the start) at which every parameter is within ``tol``; None: never."""
    idx = np.flatnonzero(np.all(rel_err <= tol, axis=1))
    return float(t[idx[0]] - t[0]) if len(idx) else None


def _settling_time(rel_err: np.ndarray, t: np.ndarray, tol: float) -> float | None:
    """First time (s) from which every parameter stays within ``tol`` to the end; None: never."""
    ok = np.all(rel_err <= tol, axis=1)
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    k = 0 if len(bad) == 0 else int(bad[-1]) + 1
    return float(t[k] - t[0])


def run_one(task: dict) -> dict:
    """One mission: ``task`` holds ``cfg``, ``strategy``, ``start``, ``start_index``, ``seed``
    (the run's seed: ``cfg.seed + i``) and ``out`` (folder for the .npz log, or None)."""
    cfg, strategy, start = task["cfg"], task["strategy"], task["start"]
    t_wall = time.perf_counter()
    # Problem 1's mission and noise stream (one per (seed, start), shared by the strategies)
    b, log = problem1.simulate(cfg, strategy, start, int(task["seed"]), builder=build)
    model = b["model"]
    truth = np.array([float(cfg["plume"]["truth"][k]) for k in PARAMS])
    theta = np.asarray(log.theta_hat, dtype=float)
    rel = np.abs(theta - truth[None, :]) / np.abs(truth)[None, :]
    t = np.asarray(log.t[:-1], dtype=float)
    ld_truth = _logdet_truth_curve(model, log, truth, b["noise_std"], b["wind"])
    own_mode = "greedy" if strategy == "greedy" else "horizon"
    own = np.array([md != "sweep" for md in log.modes])
    plan_t = np.asarray(log.plan_time_s, dtype=float)
    switched = b["planner"].switched_at
    out = {
        "strategy": strategy, "start": [float(start[0]), float(start[1])],
        "start_index": int(task["start_index"]), "seed": int(task["seed"]),
        "estimate": dict(zip(PARAMS, theta[-1].tolist())),
        "final_rel_error": dict(zip(PARAMS, rel[-1].tolist())),
        "time_within_tol_s": _first_time_within(rel, t, float(cfg["tolerance_rel"])),
        "time_within_tol_stays_s": _settling_time(rel, t, float(cfg["tolerance_rel"])),
        "final_logdet_fim_at_truth": float(ld_truth[-1]),
        "final_logdet_fim": float(log.logdet_fim[-1]),
        "switched_at_step": switched,
        "planner_steps": int(np.count_nonzero(own)),
        "own_mode_steps": int(sum(1 for md in log.modes if md == own_mode)),
        "fallback_steps": (0 if strategy == "greedy"
                           else int(sum(1 for md in log.modes if md == "greedy"))),
        "plan_time_median_s": float(np.median(plan_t[own])) if own.any() else None,
        "plan_time_p95_s": float(np.percentile(plan_t[own], 95)) if own.any() else None,
        "converged": bool(log.converged), "n_fits_failed": int(log.n_fits_failed),
        "n_samples": int(log.n_samples), "wall_time_s": time.perf_counter() - t_wall,
        **log.status_counts(),  # the planner's and the fits' statuses, fallback reasons
        "_curves": {"t": t - t[0], "logdet_truth": ld_truth, "max_rel_error": rel.max(axis=1),
                    "plan_time": plan_t[own]},
        "_path": {"centre": np.asarray(log.reference), "sensors": np.asarray(log.sensor_xy),
                  "modes": list(log.modes)},
    }
    if task.get("out"):
        name = f"log_{strategy}_start{task['start_index']}_seed{task['seed']}.npz"
        np.savez_compressed(Path(task["out"]) / name, **log.as_arrays())
    return out


# ----------------------------------------------------------------------------------------------
# the study
# ----------------------------------------------------------------------------------------------
def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a[np.isfinite(a)]


def _median_iqr(values) -> dict:
    v = _finite(values)
    if v.size == 0:
        return {"median": None, "iqr": [None, None], "n": 0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": float(med), "iqr": [float(q1), float(q3)], "n": int(v.size)}


def _curve_bands(curves: list[np.ndarray]) -> dict:
    """Median and quartiles over runs, step by step (-inf treated as missing)."""
    if not curves:
        return {"median": [], "q25": [], "q75": []}
    n = min(len(c) for c in curves)
    A = np.array([np.asarray(c[:n], dtype=float) for c in curves])
    A[~np.isfinite(A)] = np.nan
    with warnings.catch_warnings():  # a step where every run is missing is NaN, quietly
        warnings.simplefilter("ignore", RuntimeWarning)
        q = np.nanpercentile(A, [25, 50, 75], axis=0)
    return {"q25": q[0].tolist(), "median": q[1].tolist(), "q75": q[2].tolist()}


def run(cfg: dict, ctx) -> dict:
    """Run every strategy from every start for every seed; write the figures and .npz logs."""
    from optsample.runner import map_runs

    strats = strategies(cfg)
    seed0 = int(cfg["seed"])
    tasks = [{"cfg": cfg, "strategy": s, "start": list(st), "start_index": i, "seed": seed0 + k,
              "out": str(ctx.out) if (cfg["logs"] and k == 0) else None}
             for k in range(int(cfg["seeds"])) for i, st in enumerate(cfg["starts"])
             for s in strats]
    # ok runs only, in task order; the runs that raised are in runs.failed (run_study lists them)
    runs = map_runs(run_one, tasks, ctx=ctx, key=("strategy", "start_index", "seed"),
                    desc="greedy_vs_horizon")
    failed = getattr(runs, "failed", [])
    curves_t = None
    by_strategy: dict[str, dict] = {}
    bands: dict[str, dict] = {}
    for s in strats:
        sel = [r for r in runs if r["strategy"] == s]
        if sel and curves_t is None:
            curves_t = sel[0]["_curves"]["t"]
        times = [r["time_within_tol_s"] for r in sel]
        reached = [x for x in times if x is not None]
        plan_all = np.concatenate([r["_curves"]["plan_time"] for r in sel]) if sel else np.zeros(0)
        ld = _curve_bands([r["_curves"]["logdet_truth"] for r in sel])
        err = _curve_bands([r["_curves"]["max_rel_error"] for r in sel])
        bands[s] = {"logdet": ld, "error": err}
        by_strategy[s] = {
            "n_runs": len(sel),
            "final_rel_error": {p: _median_iqr([r["final_rel_error"][p] for r in sel])
                                for p in PARAMS},
            "logdet_fim_truth_median_curve": ld["median"],
            "final_logdet_fim_at_truth": _median_iqr([r["final_logdet_fim_at_truth"] for r in sel]),
            "time_within_tol_s": {**_median_iqr(reached), "n_reached": len(reached),
                                  "n_runs": len(sel)},
            "time_within_tol_stays_s": {
                **_median_iqr([r["time_within_tol_stays_s"] for r in sel
                               if r["time_within_tol_stays_s"] is not None]),
                "n_reached": sum(r["time_within_tol_stays_s"] is not None for r in sel),
                "n_runs": len(sel)},
            "plan_time_s": {"median": float(np.median(plan_all)) if plan_all.size else None,
                            "p95": float(np.percentile(plan_all, 95)) if plan_all.size else None,
                            "n_steps": int(plan_all.size)},
            "switched_at_step_median": _median_iqr(
                [np.nan if r["switched_at_step"] is None else r["switched_at_step"] for r in sel]),
            "never_switched": int(sum(r["switched_at_step"] is None for r in sel)),
            "fallback_steps_total": int(sum(r["fallback_steps"] for r in sel)),
            "converged_rate": float(np.mean([r["converged"] for r in sel])) if sel else None,
        }
        n_failed = sum(1 for f in failed if f["key"]["strategy"] == s)
        if n_failed:  # runs that raised enter no statistic
            by_strategy[s]["n_failed"] = n_failed
    figures = []
    if cfg["figures"] and runs:
        figures = _figures(cfg, runs, bands, curves_t, Path(ctx.out), strats)
    for r in runs:
        r.pop("_curves", None)
        r.pop("_path", None)
    return {"strategies": strats, "tolerance_rel": float(cfg["tolerance_rel"]),
            "t_s": None if curves_t is None else np.asarray(curves_t).tolist(),
            "by_strategy": by_strategy, "runs": runs, "figures": figures}


def _figures(cfg, runs, bands, t, out: Path, strats) -> list[str]:
    from optsample.plotting import close, subplots
    from optsample.plotting.horizon import plot_bands, plot_trajectories

    names = []
    fig, axes = subplots(1, 2, figsize=(12, 4.5))
    plot_bands(t, {s: bands[s]["logdet"] for s in strats}, ax=axes[0],
               ylabel="log det FIM at the truth (scaled)")
    plot_bands(t, {s: bands[s]["error"] for s in strats}, ax=axes[1], log=True,
               ylabel="max relative error over parameters")
    axes[1].axhline(float(cfg["tolerance_rel"]), color="0.5", lw=0.8, ls=":")
    fig.tight_layout()
    fig.savefig(out / "logdet_error_bands.png", dpi=110)
    close(fig)
    names.append("logdet_error_bands.png")
    field = build(cfg, "greedy")["truth"]
    r = cfg["region"]
    ms = cfg["mission"]
    t_end = float(ms["t_start"]) + float(ms["Ts"]) * int(ms["steps"])
    X, Y = np.meshgrid(np.linspace(r["x_min"], r["x_max"], 161),
                       np.linspace(r["y_min"], r["y_max"], 161))
    C = field.concentration(np.column_stack([X.ravel(), Y.ravel()]), t_end).reshape(X.shape)
    tr = cfg["plume"]["truth"]
    background = {"x": X, "y": Y, "c": C, "source": (float(tr["x0"]), float(tr["y0"]))}
    seed0 = int(cfg["seed"])
    for i in range(len(cfg["starts"])):
        sel = [r for s in strats for r in runs if r["strategy"] == s and r["seed"] == seed0
               and r["start_index"] == i]  # a run that failed has no panel
        if not sel:
            continue
        fig = plot_trajectories(background, [r["_path"] for r in sel],
                                [f"{r['strategy']}: max rel. err {max(r['final_rel_error'].values()):.3g}"
                                 for r in sel])
        name = f"trajectories_start{i}_seed{seed0}.png"
        fig.savefig(out / name, dpi=110)
        close(fig)
        names.append(name)
    return names


def summary(results: dict) -> str:
    """A table per strategy: median final relative errors, time to 5 %, planning time."""
    tol = results.get("tolerance_rel", 0.05)
    head = (f"{'strategy':<12}" + "".join(f"{p:>9}" for p in PARAMS)
            + f"{'logdet':>9}{f't<{tol:.0%} (s)':>14}{'stays (s)':>14}{'plan med':>10}"
            f"{'plan p95':>10}")
    lines = ["greedy vs horizon: median final relative error per parameter", head]

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    for s, row in results.get("by_strategy", {}).items():
        errs = "".join(f"{fmt(row['final_rel_error'][p]['median'], '.2e'):>9}" for p in PARAMS)
        tw = row["time_within_tol_s"]
        reach = f"{fmt(tw['median'], '.0f')} ({tw['n_reached']}/{tw['n_runs']})"
        ts = row["time_within_tol_stays_s"]
        stays = f"{fmt(ts['median'], '.0f')} ({ts['n_reached']}/{ts['n_runs']})"
        pt = row["plan_time_s"]
        lines.append(f"{s:<12}{errs}{fmt(row['final_logdet_fim_at_truth']['median'], '.1f'):>9}"
                     f"{reach:>14}{stays:>14}"
                     f"{fmt(pt['median'] and pt['median'] * 1e3, '.1f') + ' ms':>10}"
                     f"{fmt(pt['p95'] and pt['p95'] * 1e3, '.1f') + ' ms':>10}")
    return "\n".join(lines)
