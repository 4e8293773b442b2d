"""Problem 1 on a family of plumes nobody tuned for: one set of strategy settings for all.

Plumes drawn by the study's seed from the ``family`` section (:func:`draw_plume`), each run at
every noise level with the strategies ``greedy``, ``robust-greedy``, ``horizon``,
``robust-horizon`` and ``lawnmower`` (:data:`STRATEGIES`) and Problem 1's sections; reported per
strategy and noise level: the share engaged, the share within ``within_std`` Cramér-Rao stds (6.3),
median normalised errors (:func:`normalised_errors`, :func:`group_stats`). The family, the
strategies and the statistics: ``docs/experiments.md``, "Problem 1 on a family of plumes".
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import numpy as np

from optsample.config import Field, defaults_of
from optsample.errors import ConfigError
from optsample.experiments import problem1

__all__ = ["SCHEMA", "CHECKS", "quick", "run", "summary", "run_one",
           "draw_plume", "normalised_errors", "group_stats", "versus_baseline", "STRATEGIES",
           "PARAMS"]

PARAMS = problem1.PARAMS
STRATEGIES = ("greedy", "robust-greedy", "horizon", "robust-horizon", "lawnmower")
#: Problem 1's sections used unchanged (the same fields, defaults and reasons).
SHARED = ("seed", "region", "starts", "mission", "formation", "controller", "fit", "greedy",
          "sweep")

_RANGE = Field([0.0, 1.0], length=2, items=Field(0.0), expect="a pair [low, high]")

SCHEMA = {
    **{k: problem1.SCHEMA[k] for k in SHARED},
    "plume": {
        "model": problem1.SCHEMA["plume"]["model"],
        "normalisation": problem1.SCHEMA["plume"]["normalisation"],
    },
    "family": {
        "n_plumes": Field(30, ge=1, doc="plumes drawn per noise level (>= 30 for the shares)"),
        "Dxx": Field([0.03, 0.15], length=2, items=Field(0.0, gt=0.0), unit="m^2/s",
                     expect="a pair [low, high] of positive numbers",
                     doc="uniform range of Dxx (Table 7.1 has 0.07)"),
        "Dyy": Field([0.03, 0.15], length=2, items=Field(0.0, gt=0.0), unit="m^2/s",
                     expect="a pair [low, high] of positive numbers", doc="uniform range of Dyy"),
        "Dxy_rel_max": Field(0.3, ge=0.0, lt=1.0, doc="|Dxy| uniform up to this times "
                                                      "sqrt(Dxx Dyy) (D stays positive definite)"),
        "C0": Field([1.0e6, 1.0e7], length=2, items=Field(0.0, gt=0.0),
                    expect="a pair [low, high] of positive numbers",
                    doc="log-uniform range of the amount released (thesis normalisation)"),
        "source_min_distance_m": Field(40.0, ge=0.0, unit="m",
                                       doc="the source is uniform in the region, at least this "
                                           "far from every start"),
        "t0_after_start": Field([0.0, 60.0], length=2, items=Field(0.0, ge=0.0), unit="s",
                                expect="a pair [low, high] of s >= 0",
                                doc="release time uniform in this window after sampling starts"),
        "wind_max": Field(0.01, ge=0.0, unit="m/s", doc="known wind, uniform in a disc of this "
                                                        "radius (any direction)"),
        "prior_rel_offset": Field(0.2, ge=0.0, doc="the prior's D and C0 are the truth's times "
                                                   "1 + this (Table 7.1: 20 %)"),
        "prior_source": Field([1.0, 1.0], length=2, items=Field(0.0), unit="m",
                              expect="a pair [x, y]", doc="the prior's source: the region's corner, "
                                                          "as Table 7.1"),
    },
    "noise_levels": Field([0.1, 1.0], min_length=1, items=Field(0.1, gt=0.0),
                          doc="measurement noise stds, each run on every plume"),
    "strategies": Field(list(STRATEGIES), min_length=1, unique=True,
                        items=Field("greedy", choices=STRATEGIES),
                        doc="the strategies compared (lawnmower: the baseline)"),
    "robust": {
        "criterion": Field("ED", choices=("ED", "maximin"),
                           doc="ED: mean of log det over the samples; maximin: smoothed minimum"),
        "n_samples": Field(9, ge=1, doc="parameter samples: the estimate and 4 antithetic pairs"),
        "smoothing": Field(10.0, gt=0.0, doc="beta of the smoothed minimum (maximin only)"),
        "max_rel_std": Field(1.0, gt=0.0, doc="cap on a sampled std, in units of the "
                                              "parameter's scale"),
        "seed": Field(0, ge=0, doc="seed of the fixed standard-normal draws"),
    },
    "horizon": {
        "N": Field(5, ge=1, doc="planned steps: N = 5 buys most of what 10 and 20 do "
                                "(greedy_vs_horizon)"),
        "v_max": Field(1.0, gt=0.0, unit="m/s", doc="the greedy's v_sat, so neither is faster"),
        "omega_max": Field(0.2, gt=0.0, unit="rad/s", doc="turning radius 5 m at 1 m/s"),
        "solver": Field("ipopt", choices=("ipopt", "sqpmethod"), doc="NLP solver"),
    },
    "within_std": Field(3.0, gt=0.0, doc="a parameter is within when |error| <= this many CRLB "
                                         "stds at the truth"),
    "figures": Field(True, doc="the normalised-error distribution per strategy and noise"),
}


def _check_ranges(cfg: dict) -> None:
    fam = cfg["family"]
    for key in ("Dxx", "Dyy", "C0", "t0_after_start"):
        lo, hi = fam[key]
        if not hi >= lo:
            raise ConfigError(f"family.{key} must be [low, high] with high >= low, got {fam[key]}")


def _check_room_for_sources(cfg: dict) -> None:
    """Some part of the region must be far enough from every start (else no plume can be drawn)."""
    r = cfg["region"]
    xs = np.linspace(r["x_min"], r["x_max"], 41)
    ys = np.linspace(r["y_min"], r["y_max"], 41)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    d = np.min([np.hypot(pts[:, 0] - s[0], pts[:, 1] - s[1]) for s in cfg["starts"]], axis=0)
    if not np.any(d > cfg["family"]["source_min_distance_m"]):
        raise ConfigError(f"family.source_min_distance_m = {cfg['family']['source_min_distance_m']}"
                          f" leaves no room in the region for a source")


def _check_problem1(cfg: dict) -> None:
    p1 = _problem1_cfg(cfg, theta_truth=None, wind=(0.0, 0.0), noise=0.1)
    for check in problem1.CHECKS:
        if check.__name__ != "_check_diffusion":
            check(p1)


CHECKS = (_check_ranges, _check_room_for_sources, _check_problem1)


def quick(cfg: dict) -> dict:
    """The --quick form: 3 plumes, the given noise levels, 600 steps."""
    out = copy.deepcopy(cfg)
    out["family"]["n_plumes"] = min(int(cfg["family"]["n_plumes"]), 3)
    out["mission"]["steps"] = min(int(cfg["mission"]["steps"]), 600)
    return out


# ----------------------------------------------------------------------------------------------
# the family
# ----------------------------------------------------------------------------------------------
def draw_plume(cfg: dict, index: int) -> dict:
    """Plume ``index`` of the family: ``truth`` (dict of (3.9)), ``prior``, ``wind`` (2,) m/s and
    ``start`` (the start it runs from: the starts in turn). Drawn by
    ``numpy.random.default_rng([seed, index])`` only, so a plume does not depend on the others."""
    fam = cfg["family"]
    rng = np.random.default_rng([int(cfg["seed"]), 7919, int(index)])
    dxx = rng.uniform(*fam["Dxx"])
    dyy = rng.uniform(*fam["Dyy"])
    dxy = rng.uniform(-1.0, 1.0) * fam["Dxy_rel_max"] * math.sqrt(dxx * dyy)
    c0 = math.exp(rng.uniform(math.log(fam["C0"][0]), math.log(fam["C0"][1])))
    start = [float(v) for v in cfg["starts"][index % len(cfg["starts"])]]
    r = cfg["region"]
    for _ in range(10000):
        x0 = rng.uniform(r["x_min"], r["x_max"])
        y0 = rng.uniform(r["y_min"], r["y_max"])
        if all(math.hypot(x0 - s[0], y0 - s[1]) > fam["source_min_distance_m"]
               for s in cfg["starts"]):
            break
    else:  # pragma: no cover - _check_room_for_sources makes this unreachable in practice
        raise ConfigError("family: no source position far enough from the starts was drawn")
    t_start = float(cfg["mission"]["t_start"])
    t0 = t_start + rng.uniform(*fam["t0_after_start"])
    speed = fam["wind_max"] * math.sqrt(rng.uniform())
    ang = rng.uniform(0.0, 2 * math.pi)
    wind = [speed * math.cos(ang), speed * math.sin(ang)]
    f = 1.0 + fam["prior_rel_offset"]
    truth = {"Dxx": dxx, "Dyy": dyy, "Dxy": dxy, "C0": c0, "x0": x0, "y0": y0, "t0": t0}
    # the prior's release time: the middle of the family's window (not the plume's own t0)
    prior = {"Dxx": f * dxx, "Dyy": f * dyy, "Dxy": f * dxy, "C0": f * c0,
             "x0": float(fam["prior_source"][0]), "y0": float(fam["prior_source"][1]),
             "t0": t_start + 0.5 * (fam["t0_after_start"][0] + fam["t0_after_start"][1])}
    return {"truth": truth, "prior": prior, "wind": wind, "start": start}


def _problem1_cfg(cfg: dict, *, theta_truth: dict | None, wind, noise: float,
                  prior: dict | None = None) -> dict:
    """A complete problem1 configuration for one plume and noise level."""
    p1 = defaults_of(problem1.SCHEMA)
    p1.update({k: copy.deepcopy(cfg[k]) for k in SHARED})
    p1["plume"]["model"] = cfg["plume"]["model"]
    p1["plume"]["normalisation"] = cfg["plume"]["normalisation"]
    if theta_truth is not None:
        p1["plume"]["truth"] = dict(theta_truth)
    if prior is not None:
        p1["plume"]["prior"] = dict(prior)
    p1["plume"]["wind"] = [float(wind[0]), float(wind[1])]
    p1["measurement"]["noise_std"] = float(noise)
    return p1


def _builder(cfg: dict):
    """The strategy builder of one study (problem1.build for the sweep and the local greedy)."""

    def build(p1: dict, strategy: str) -> dict:
        from optsample.planning.base import ExploreThenExploit
        from optsample.planning.horizon import HorizonPlanner
        from optsample.planning.robust_greedy import RobustGreedyDOptimal

        if strategy in ("greedy", "lawnmower"):
            return problem1.build(p1, strategy)
        b = problem1.build(p1, "greedy")
        greedy = b["planner"]
        if strategy == "robust-greedy":
            g = p1["greedy"]
            rb = cfg["robust"]
            exploit = RobustGreedyDOptimal(
                b["model"], greedy.exploit.formation, noise_std=b["noise_std"],
                epsilon=g["epsilon"], v_sat=g["v_sat"], Ts=b["Ts"], ridge=g["regularisation"],
                criterion=rb["criterion"], n_samples=int(rb["n_samples"]),
                smoothing=float(rb["smoothing"]), seed=int(rb["seed"]),
                max_rel_std=float(rb["max_rel_std"]), name="robust-greedy")
        elif strategy in ("horizon", "robust-horizon"):
            h = cfg["horizon"]
            rb = cfg["robust"]
            robust = {} if strategy == "horizon" else {
                "criterion": rb["criterion"], "n_samples": int(rb["n_samples"]),
                "smoothing": float(rb["smoothing"]), "robust_seed": int(rb["seed"]),
                "max_rel_std": float(rb["max_rel_std"])}
            exploit = HorizonPlanner(
                b["model"], greedy.exploit.formation, horizon=int(h["N"]), Ts=b["Ts"],
                noise_std=b["noise_std"], v_max=h["v_max"], omega_max=h["omega_max"],
                wind=b["wind"], region=b["region"], margin=1.0,
                regularisation=p1["greedy"]["regularisation"], solver=h["solver"],
                fallback=greedy.exploit, name=strategy, **robust)
        else:
            raise ConfigError(f"strategy must be one of {list(STRATEGIES)}, got {strategy!r}")
        b["planner"] = ExploreThenExploit(greedy.explore, exploit, name=strategy)
        return b

    return build


def normalised_errors(theta, truth, std_truth) -> np.ndarray:
    """``|theta - truth| / std_truth`` per parameter; ``inf`` where the CRLB at the truth is not
    finite (the mission's samples do not identify the parameter: the plume never seen), so such a
    mission is never "within", however close its prior happens to be."""
    std = np.asarray(std_truth, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.abs(np.asarray(theta, float) - np.asarray(truth, float)) / std
    return np.where(np.isfinite(std) & (std > 0), e, np.inf)


def run_one(task: dict) -> dict:
    """One mission: plume ``task["plume"]``, noise ``task["noise"]``, strategy; a plain record."""
    from optsample.estimation import crlb, fisher_information, logdet_spd, parameter_scale, scale_fim

    cfg = task["cfg"]
    tic = time.perf_counter()
    plume = draw_plume(cfg, int(task["plume"]))
    p1 = _problem1_cfg(cfg, theta_truth=plume["truth"], wind=plume["wind"], noise=task["noise"],
                       prior=plume["prior"])
    seed = int(cfg["seed"]) + int(task["plume"])
    b, log = problem1.simulate(p1, task["strategy"], plume["start"], seed,
                               builder=_builder(cfg))
    model = b["model"]
    truth = np.array([plume["truth"][k] for k in PARAMS])
    theta = np.asarray(log.final_theta, dtype=float)
    F_true = fisher_information(model, log.q, truth, noise_std=b["noise_std"], wind=b["wind"])
    std_truth = np.sqrt(np.maximum(np.diag(crlb(F_true)), 0.0))
    norm_err = normalised_errors(theta, truth, std_truth)
    k_std = float(cfg["within_std"])
    switched = getattr(b["planner"], "switched_at", None)
    first_trusted = int(np.argmax(log.trusted)) if np.any(log.trusted) else None
    Ts = float(cfg["mission"]["Ts"])
    return {
        "strategy": task["strategy"], "plume": int(task["plume"]), "noise_std": float(task["noise"]),
        "start": plume["start"], "seed": seed,
        "truth": plume["truth"], "wind": plume["wind"],
        "estimate": dict(zip(PARAMS, theta.tolist())),
        "crlb_std_at_truth": dict(zip(PARAMS, std_truth.tolist())),
        "normalised_error": dict(zip(PARAMS, norm_err.tolist())),
        "within": bool(np.all(np.isfinite(norm_err)) and np.all(norm_err <= k_std)),
        "engaged": switched is not None,
        "switched_at_step": switched,
        "localised_after_s": None if first_trusted is None else (first_trusted + 1) * Ts,
        "final_logdet_at_truth": float(logdet_spd(scale_fim(F_true,
                                                             parameter_scale(model, truth)))[0]),
        "n_fits": len(log.fits), "n_fits_failed": log.n_fits_failed,
        **log.status_counts(),
        "wall_time_s": time.perf_counter() - tic,
    }


# ----------------------------------------------------------------------------------------------
# the study
# ----------------------------------------------------------------------------------------------
def _median(values) -> float | None:
    """Median of the values that exist (None and NaN dropped); an infinite value (a parameter never
    identified) stays in, as the largest."""
    v = [x for x in values if x is not None and not math.isnan(x)]
    return float(np.median(v)) if v else None


def group_stats(records: list[dict]) -> dict:
    """Shares and medians of one strategy at one noise level (docs/experiments.md)."""
    n = len(records)
    if n == 0:
        return {"n_runs": 0}
    return {
        "n_runs": n,
        "engaged_share": float(np.mean([r["engaged"] for r in records])),
        "within_share": float(np.mean([r["within"] for r in records])),
        "median_normalised_error": {
            k: _median([r["normalised_error"][k] for r in records]) for k in PARAMS},
        "median_max_normalised_error": _median(
            [max(r["normalised_error"].values()) for r in records]),
        "median_localised_after_s": _median([r["localised_after_s"] for r in records]),
        "localised_share": float(np.mean([r["localised_after_s"] is not None for r in records])),
        "median_final_logdet_at_truth": _median([r["final_logdet_at_truth"] for r in records]),
    }


def versus_baseline(records: list[dict], baseline: str = "lawnmower") -> dict:
    """Errors on a common yardstick: per noise level and strategy, the median over plumes of
    ``|error| / (the baseline's CRLB std at the truth on the same plume and noise)`` per parameter
    and its maximum over the parameters. Each strategy's own normalised error is ~1 for an
    efficient estimator whatever its design; this one is smaller where the design bought more
    information than the baseline's samples did. Empty when the baseline did not run."""
    base = {(r["plume"], r["noise_std"]): r for r in records if r["strategy"] == baseline}
    if not base:
        return {}
    out: dict = {}
    for r in records:
        b = base.get((r["plume"], r["noise_std"]))
        if b is None:
            continue
        errs = {}
        for k in PARAMS:
            std = b["crlb_std_at_truth"][k]
            e = abs(r["estimate"][k] - r["truth"][k])
            errs[k] = e / std if (std is not None and math.isfinite(std) and std > 0) else math.inf
        key = f"{float(r['noise_std']):g}"
        out.setdefault(key, {}).setdefault(r["strategy"], []).append(errs)
    return {nz: {s: {"n_runs": len(v),
                     "median": {k: _median([e[k] for e in v]) for k in PARAMS},
                     "median_max": _median([max(e.values()) for e in v])}
                 for s, v in by.items()} for nz, by in out.items()}


def run(cfg: dict, ctx) -> dict:
    """Run every strategy on every plume at every noise level; summarise per (strategy, noise)."""
    from optsample.runner import map_runs

    tasks = [{"cfg": cfg, "strategy": s, "plume": i, "noise": float(nz)}
             for nz in cfg["noise_levels"] for i in range(int(cfg["family"]["n_plumes"]))
             for s in cfg["strategies"]]
    t0 = time.perf_counter()
    # finished runs only, in task order (failed ones are in records.failed: run_study lists them)
    records = list(map_runs(run_one, tasks, ctx=ctx, key=("strategy", "plume", "noise"),
                            desc="family missions"))
    wall = time.perf_counter() - t0
    groups: dict = {}
    for nz in cfg["noise_levels"]:
        key = f"{float(nz):g}"
        groups[key] = {s: group_stats([r for r in records if r["strategy"] == s
                                       and r["noise_std"] == float(nz)])
                       for s in cfg["strategies"]}
    files = []
    if cfg["figures"] and records:
        files += _figures(cfg, records, Path(ctx.out))
    return {"runs": records, "groups": groups, "versus_lawnmower": versus_baseline(records),
            "plumes": [draw_plume(cfg, i) for i in range(int(cfg["family"]["n_plumes"]))],
            "n_missions": len(records), "missions_wall_time_s": wall, "files": files}


def _figures(cfg: dict, records: list[dict], out: Path) -> list[str]:
    from optsample.plotting import close
    from optsample.plotting.family import normalised_error_figure

    fig = normalised_error_figure(records, cfg["strategies"], cfg["noise_levels"],
                                  within=float(cfg["within_std"]))
    fig.savefig(out / "normalised_errors.png", dpi=110)
    close(fig)
    return ["normalised_errors.png"]


def summary(results: dict) -> str:
    """Per noise level, one row per strategy: engaged, within k std, medians; then the errors in
    units of the lawnmower's CRLB std on the same plume (a common yardstick)."""
    lines = []
    vs = results.get("versus_lawnmower") or versus_baseline(results["runs"])
    for nz, groups in results["groups"].items():
        lines.append(f"noise std {nz}")
        lines.append(f"  {'strategy':<15}{'runs':>5}{'engaged':>9}{'within':>8}"
                     f"{'med max err/std':>16}{'med t0 err/std':>15}{'localised s':>12}")
        for s, g in groups.items():
            if not g.get("n_runs"):
                lines.append(f"  {s:<15}{0:>5}")
                continue
            t0e = g["median_normalised_error"]["t0"]
            loc = g["median_localised_after_s"]
            lines.append(f"  {s:<15}{g['n_runs']:>5}{100 * g['engaged_share']:>8.0f}%"
                         f"{100 * g['within_share']:>7.0f}%"
                         f"{_fmt(g['median_max_normalised_error']):>16}{_fmt(t0e):>15}"
                         f"{_fmt(loc):>12}")
        if nz in vs:
            lines.append("  |error| / lawnmower's CRLB std on the same plume, median: "
                         + ", ".join(f"{s} max {_fmt(v['median_max'])} t0 {_fmt(v['median']['t0'])}"
                                     f" C0 {_fmt(v['median']['C0'])}" for s, v in vs[nz].items()))
    return "\n".join(lines)


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3g}"
