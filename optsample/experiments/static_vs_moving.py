"""The best static sensor network against moving formations, on the Problem 1 plume.

``n`` fixed sensors (one per agent) placed by exact D-optimal design
(:func:`optsample.design.exact_design`) at the prior (``static-prior``), by the ED criterion
(``static-ed``) or at the truth (``static-truth``, a bound), against greedy_vs_horizon's moving
strategies with the same number of samples (:func:`design_networks`). Four fixed sensors cannot
identify the seven parameters of (3.7), so networks are ranked by ``log det(F + ridge I)``. The
networks, the reason for the ridge and the per-run record: ``docs/experiments.md``, "Static
sensors against moving formations"; what the study measured: docs/results.md.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from optsample.config import Field, defaults_of
from optsample.errors import ConfigError
from optsample.experiments import common, problem1
from optsample.experiments import greedy_vs_horizon as gvh

__all__ = ["SCHEMA", "CHECKS", "quick", "run", "summary", "design_networks",
           "strategies", "PARAMS"]

PARAMS = problem1.PARAMS
#: Sections of greedy_vs_horizon's schema used unchanged (its moving strategies and their runs).
SHARED = gvh.SHARED + ("horizon",)
#: The static networks, by what they are placed with.
STATIC = ("static-prior", "static-ed", "static-truth")


#: This study's schema: greedy_vs_horizon's sections in :data:`SHARED` (the same fields, defaults
#: and reasons) with fewer seeds and one horizon, plus the static design's keys.
#: studies/static_vs_moving.yaml sets what differs (greedy_vs_horizon's mission and fit period).
SCHEMA = {
    **{k: gvh.SCHEMA[k] for k in SHARED},
    "seeds": Field(2, ge=1, doc="noise seeds (x the starts for the moving runs); run k uses seed + k: "
                                "keeps the study to a few minutes"),
    "horizons": Field([5], unique=True, items=Field(1, ge=1),
                      doc="one receding horizon: greedy_vs_horizon found N = 5..20 within 0.7 in "
                          "log det"),
    "static": {  # optsample.design.exact_design on fixed sensors, one per agent of the formation
        "grid": Field(21, ge=2, doc="candidate positions per axis (7 m apart inside the margin)"),
        "margin": Field(10.0, ge=0.0, unit="m", doc="candidates stay inside the region, as the "
                                                     "sweep's lanes"),
        "ed_samples": Field(16, ge=1, doc="parameter samples of the ED network: source uniform in "
                                          "the region, t0 in the fit's range"),
        "criterion": Field("D", choices=("D", "A", "E"),
                           doc="log det of the FIM (6.4), the moving planners' criterion"),
        "networks": Field(list(STATIC), min_length=1, unique=True,
                          items=Field("static-prior", choices=STATIC),
                          doc="static-truth is a bound: it is placed with the truth"),
    },
    "logs": Field(True, doc="the first seed's moving mission logs (.npz), for optsample animate"),
}


def _gvh_cfg(cfg: dict) -> dict:
    """A complete greedy_vs_horizon configuration with this study's shared sections."""
    g = defaults_of(gvh.SCHEMA)
    g.update({k: copy.deepcopy(cfg[k]) for k in SHARED})
    g["figures"] = False
    g["logs"] = False
    return g


def _check_shared(cfg: dict) -> None:
    """greedy_vs_horizon's cross-field rules on the shared sections."""
    g = _gvh_cfg(cfg)
    for check in gvh.CHECKS:
        check(g)


def _check_margin(cfg: dict) -> None:
    """The candidates' margin leaves room inside the region."""
    m = cfg["static"]["margin"]
    r = cfg["region"]
    half = min(r["x_max"] - r["x_min"], r["y_max"] - r["y_min"]) / 2.0
    if not m < half:
        raise ConfigError(f"static.margin must be a number in [0, {half:g}) m, got {m!r}")


#: Cross-field rules, run after the schema's own checks.
CHECKS = (_check_shared, _check_margin)


def quick(cfg: dict) -> dict:
    """The --quick form: one start, one seed, at most 150 steps, one horizon, a coarse grid."""
    out = copy.deepcopy(cfg)
    out["starts"] = [list(out["starts"][0])]
    out["seeds"] = 1
    out["mission"]["steps"] = min(int(out["mission"]["steps"]), 150)
    out["horizons"] = out["horizons"][:1]
    out["static"]["grid"] = min(int(out["static"]["grid"]), 11)
    out["static"]["ed_samples"] = min(int(out["static"]["ed_samples"]), 4)
    return out


def strategies(cfg: dict) -> list[str]:
    """The moving strategies (greedy_vs_horizon's) then the static networks."""
    return gvh.strategies(cfg) + list(cfg["static"]["networks"])


# ------------------------------------------------------------------------------- static designs
def _ridge(cfg: dict) -> float:
    """The planners' regularisation of the scaled FIM (Problem 1's ``greedy.regularisation``; the
    schema resolves the old key ``greedy.ridge`` to it)."""
    return float(cfg["greedy"]["regularisation"])


def _times(cfg: dict) -> np.ndarray:
    ms = cfg["mission"]
    return float(ms["t_start"]) + float(ms["Ts"]) * np.arange(int(ms["steps"]))


def _theta(cfg: dict, which: str) -> np.ndarray:
    return np.array([float(cfg["plume"][which][k]) for k in PARAMS])


def design_networks(cfg: dict, model) -> dict:
    """The static networks of the study: ``{name: {"positions": (n, 2), ...}}``.

    Candidates: a ``static.grid`` x ``static.grid`` grid over the region inside ``static.margin``.
    Each network is :func:`optsample.design.exact_design` with ``n`` = the formation's agents,
    one sensor per candidate, on the sensors' information over the mission's times
    (:func:`optsample.design.sensor_information`, scaled by the a-priori values' scale).
    """
    from optsample.design import (
        approximate_design,
        equivalence_check,
        exact_design,
        grid_points,
        sensor_information,
    )
    from optsample.estimation import parameter_scale

    st = cfg["static"]
    r = cfg["region"]
    mg = float(st["margin"])
    xr, yr = (r["x_min"] + mg, r["x_max"] - mg), (r["y_min"] + mg, r["y_max"] - mg)
    xy = grid_points(xr, yr, int(st["grid"]))
    times = _times(cfg)
    noise = float(cfg["measurement"]["noise_std"])
    wind = np.array(cfg["plume"]["wind"], dtype=float)
    n = common.formation(cfg).n_agents
    prior = _theta(cfg, "prior")
    s = parameter_scale(model, prior)
    out = {}
    for name in st["networks"]:
        t0 = time.perf_counter()
        if name == "static-prior":
            thetas = prior
        elif name == "static-truth":
            thetas = _theta(cfg, "truth")
        else:
            rng = np.random.default_rng([int(cfg["seed"]), 15])
            S = int(st["ed_samples"])
            thetas = np.tile(prior, (S, 1))
            thetas[:, PARAMS.index("x0")] = rng.uniform(*xr, S)
            thetas[:, PARAMS.index("y0")] = rng.uniform(*yr, S)
            # the release-time window of the global start (derived from the mission unless set)
            thetas[:, PARAMS.index("t0")] = rng.uniform(*common.t0_window(cfg), S)
        M = sensor_information(model, xy, times, thetas, noise_std=noise, wind=wind, scale=s)
        # n sensors may not identify every parameter (docs/experiments.md), nor may a short mission's
        # candidates: every candidate carries the ridge, the designs maximise log det(F + ridge I)
        M = M + _ridge(cfg) * np.eye(model.n_params)
        approx = approximate_design(M, st["criterion"])
        gap = (equivalence_check(M, approx.weights, st["criterion"]).relative_gap
               if st["criterion"] != "E" else None)
        ex = exact_design(M, n, st["criterion"], distinct=True, w0=approx.weights)
        out[name] = {"positions": xy[ex.indices], "design_value": ex.value,
                     "rounded_value": ex.start_value, "n_exchanges": ex.n_exchanges,
                     "approximate_value": approx.value, "approximate_support": int(approx.support().size),
                     "equivalence_relative_gap": gap, "n_candidates": int(len(xy)),
                     "design_time_s": time.perf_counter() - t0}
    return out


def _at_truth(cfg: dict, model, q, noise: float, wind) -> dict:
    """log det of the scaled FIM (6.2) at the truth of samples ``q``, with and without the ridge
    of the ``greedy`` section (the planners' regularisation), and its numerical rank."""
    from optsample.estimation import fisher_information, logdet_spd, parameter_scale, scale_fim

    truth = _theta(cfg, "truth")
    F = scale_fim(fisher_information(model, q, truth, noise_std=noise, wind=wind),
                  parameter_scale(model, truth))
    d = 1.0 / np.sqrt(np.maximum(np.diag(F), np.finfo(float).tiny))
    lam = np.linalg.eigvalsh(d[:, None] * F * d[None, :])
    ridge = _ridge(cfg)
    return {"final_logdet_fim_at_truth": float(logdet_spd(F)[0]),
            "final_logdet_fim_ridge_at_truth": float(logdet_spd(F + ridge * np.eye(len(F)))[0]),
            "fim_rank_at_truth": int(np.sum(lam > 1e-12 * lam.max()))}


def _static_run(task: dict) -> dict:
    """One static network, one seed: sample at the fixed points, fit at the end."""
    from optsample.estimation import global_start
    from optsample.world.field import measure

    cfg, name, seed, pos = task["cfg"], task["strategy"], int(task["seed"]), np.asarray(task["positions"])
    t_wall = time.perf_counter()
    b = problem1.build(gvh._problem1_cfg(cfg), "static")
    model, est, policy = b["model"], b["estimator"], b["policy"]
    rng = np.random.default_rng([seed, 15, 1])
    times = _times(cfg)
    q = np.column_stack([np.tile(pos, (len(times), 1)), np.repeat(times, len(pos))])
    y = np.concatenate([measure(b["truth"], pos, t, b["noise_std"], rng) for t in times])
    prior = _theta(cfg, "prior")
    truth = _theta(cfg, "truth")
    fits = [est.fit(q, y, prior)]
    start = None
    if policy.global_start is not None:
        try:
            start = global_start(model, q, y, theta_ref=prior, wind=b["wind"],
                                 noise_std=b["noise_std"], **dict(policy.global_start))
        except ConfigError:
            start = None  # no sample sees the plume: no global start
    if start is not None:
        fits.append(est.fit(q, y, start))
    ok = [f for f in fits if np.all(np.isfinite(f.theta)) and np.isfinite(f.cost)]
    best = min(ok, key=lambda f: f.cost) if ok else None
    theta = prior if best is None else np.asarray(best.theta, dtype=float)
    rel = np.abs(theta - truth) / np.abs(truth)
    return {"strategy": name, "start": None, "start_index": None, "seed": seed,
            "positions": pos.tolist(), "estimate": dict(zip(PARAMS, theta.tolist())),
            "final_rel_error": dict(zip(PARAMS, rel.tolist())),
            **_at_truth(cfg, model, q, b["noise_std"], b["wind"]), "n_samples": int(len(y)),
            "converged": bool(best is not None and best.success),
            "wall_time_s": time.perf_counter() - t_wall}


def _moving_run(task: dict) -> dict:
    """One moving mission: greedy_vs_horizon's builder and Problem 1's mission and noise stream."""
    cfg, strategy, start, seed = task["cfg"], task["strategy"], task["start"], int(task["seed"])
    t_wall = time.perf_counter()
    b, log = problem1.simulate(_gvh_cfg(cfg), strategy, start, seed, builder=gvh.build)
    truth = _theta(cfg, "truth")
    theta = np.asarray(log.final_theta, dtype=float)
    rel = np.abs(theta - truth) / np.abs(truth)
    if task.get("out"):
        name = f"log_{strategy}_start{task['start_index']}_seed{seed}.npz"
        np.savez_compressed(Path(task["out"]) / name, **log.as_arrays())
    return {"strategy": strategy, "start": [float(start[0]), float(start[1])],
            "start_index": int(task["start_index"]), "seed": seed,
            "estimate": dict(zip(PARAMS, theta.tolist())),
            "final_rel_error": dict(zip(PARAMS, rel.tolist())),
            **_at_truth(cfg, b["model"], np.asarray(log.q), b["noise_std"], b["wind"]),
            "n_samples": int(log.n_samples), "converged": bool(log.converged),
            "switched_at_step": b["planner"].switched_at,
            "wall_time_s": time.perf_counter() - t_wall}


def _run(task: dict) -> dict:
    return _static_run(task) if task["strategy"] in STATIC else _moving_run(task)


# ------------------------------------------------------------------------------------ the study
def run(cfg: dict, ctx) -> dict:
    """Design the static networks, then run every strategy for every seed (and start)."""
    from optsample.models import plume_model
    from optsample.runner import map_runs

    pl = cfg["plume"]
    model = plume_model(pl["model"], normalisation=pl["normalisation"])
    t0 = time.perf_counter()
    nets = design_networks(cfg, model)
    design_time = time.perf_counter() - t0
    seed0 = int(cfg["seed"])
    moving = gvh.strategies(cfg)
    tasks = []
    for k in range(int(cfg["seeds"])):
        for i, st in enumerate(cfg["starts"]):
            for s in moving:
                tasks.append({"cfg": cfg, "strategy": s, "start": list(st), "start_index": i,
                              "seed": seed0 + k,
                              "out": str(ctx.out) if (cfg["logs"] and k == 0) else None})
        for name in cfg["static"]["networks"]:
            tasks.append({"cfg": cfg, "strategy": name, "start_index": None, "seed": seed0 + k,
                          "positions": nets[name]["positions"].tolist()})
    # ok runs only, in task order; the runs that raised are in runs.failed (run_study lists them)
    runs = map_runs(_run, tasks, ctx=ctx, key=("strategy", "start_index", "seed"),
                    desc="static_vs_moving")
    failed = getattr(runs, "failed", [])
    by = {}
    for s in strategies(cfg):
        sel = [r for r in runs if r["strategy"] == s]
        by[s] = {
            "n_runs": len(sel),
            "final_logdet_fim_at_truth": gvh._median_iqr([r["final_logdet_fim_at_truth"] for r in sel]),
            "final_logdet_fim_ridge_at_truth": gvh._median_iqr(
                [r["final_logdet_fim_ridge_at_truth"] for r in sel]),
            "fim_rank_at_truth": int(min(r["fim_rank_at_truth"] for r in sel)) if sel else None,
            "final_rel_error": {p: gvh._median_iqr([r["final_rel_error"][p] for r in sel])
                                for p in PARAMS},
            "max_rel_error": gvh._median_iqr([max(r["final_rel_error"].values()) for r in sel]),
            "converged_rate": float(np.mean([r["converged"] for r in sel])) if sel else None,
            "n_samples": int(sel[0]["n_samples"]) if sel else None,
        }
        n_failed = sum(1 for f in failed if f["key"]["strategy"] == s)
        if n_failed:  # runs that raised enter no statistic
            by[s]["n_failed"] = n_failed
    return {"strategies": strategies(cfg), "networks": nets, "by_strategy": by, "runs": runs,
            "design_time_s": design_time, "n_sensors": common.formation(cfg).n_agents}


def summary(results: dict) -> str:
    """The table: log det of the FIM at the truth (plain and with the planners' ridge), its rank,
    and the median relative errors per strategy."""
    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    def band(ld):
        if ld["median"] is None:
            return "-inf"
        q1, q3 = ld["iqr"]
        return f"{ld['median']:.1f} [{q1:.1f}, {q3:.1f}]"

    show = ("Dxx", "Dxy", "C0", "x0", "y0", "t0")
    lines = [f"static ({results.get('n_sensors')} fixed sensors) vs moving formations, same samples",
             f"{'strategy':<14}{'samples':>8}{'rank':>6}{'log det F':>24}{'log det (F + ridge)':>24}"
             + "".join(f"{p:>10}" for p in show) + f"{'max':>10}"]
    for s, row in results.get("by_strategy", {}).items():
        errs = "".join(f"{fmt(row['final_rel_error'][p]['median'], '.2e'):>10}" for p in show)
        lines.append(f"{s:<14}{fmt(row['n_samples'], 'd'):>8}{fmt(row['fim_rank_at_truth'], 'd'):>6}"
                     f"{band(row['final_logdet_fim_at_truth']):>24}"
                     f"{band(row['final_logdet_fim_ridge_at_truth']):>24}{errs}"
                     f"{fmt(row['max_rel_error']['median'], '.2e'):>10}")
    lines.append("FIM at the truth, scaled; medians [IQR] over runs; errors relative; static-truth is a "
                 "bound (placed with the truth)")
    for name, net in results.get("networks", {}).items():
        pos = "; ".join(f"({x:g}, {y:g})" for x, y in np.asarray(net["positions"]).tolist())
        gap = net.get("equivalence_relative_gap")
        lines.append(f"  {name}: {pos}  (approximate design: {net['approximate_support']} support "
                     f"points, equivalence gap {fmt(gap, '.1e')})")
    return "\n".join(lines)
