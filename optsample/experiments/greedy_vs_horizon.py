"""Greedy D-optimal ascent (6.5)-(6.6) against receding-horizon D-optimal plans (issue 6).

The Problem 1 scenario (thesis Secs. 6.1, 7.1): Table 7.1's plume as the truth, its a-priori
values as the prior, the three starts of Table 7.2, the closed loop of :func:`optsample.mission`.
Strategies: ``greedy`` (:class:`~optsample.planning.greedy.GreedyDOptimal`) and ``horizon-N``
(:class:`~optsample.planning.horizon.HorizonPlanner` with horizon N) for every N in ``horizons``.

Both face the same first problem: 60-85 m from the source nothing but noise is measured, and a
D-optimal step at the a-priori estimate (source at (1, 1)) leads nowhere (THESIS_NOTES.md). So
every strategy shares the same **search phase**: until the first *trusted* fit
(:class:`~optsample.mission.FitPolicy`, with its global start) the centre sweeps the region on a
lawnmower path; from then on the strategy plans. The comparison is therefore about what the
planners do with an estimate, which is what distinguishes them.

Per run the experiment records the final relative error per parameter, log det of the FIM over
time (of the samples so far, at the TRUE parameters, in the truth's parameter scale, so that the
curves compare designs and not estimates; the mission's own log det at the estimate is kept too),
the time until every parameter is within 5 % of the truth (first time, from the mission's start),
and the planning time per step (planner steps only). ``results.json`` summarises them per strategy
(median, interquartile range, 95th percentile).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np

from optsample.errors import ConfigError

__all__ = ["defaults", "validate", "quick", "run", "summary", "run_one", "SweepPlanner",
           "PhasedPlanner", "strategies"]

PARAMS = ("Dxx", "Dyy", "Dxy", "C0", "x0", "y0", "t0")


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------
def defaults() -> dict:
    """The full schema with its defaults (the bundled study sets every value with a reason)."""
    truth = {"Dxx": 0.07, "Dyy": 0.07, "Dxy": -0.01, "C0": 5.0e6, "x0": 80.0, "y0": 80.0,
             "t0": 30.0}
    prior = {"Dxx": 0.084, "Dyy": 0.084, "Dxy": -0.012, "C0": 6.0e6, "x0": 1.0, "y0": 1.0,
             "t0": 36.0}
    return {
        "seed": 0,
        "plume": {"normalisation": "thesis", "truth": truth, "prior": prior, "wind": [0.0, 0.0]},
        "region": {"x": [0.0, 160.0], "y": [0.0, 160.0]},
        "starts": [[20.0, 20.0], [120.0, 20.0], [20.0, 120.0]],
        "seeds": 20,
        "measurement": {"noise_std": 1.0e-3},
        "mission": {"Ts": 5.0, "steps": 200, "t_start": 1000.0, "heading": 0.0},
        "formation": {"shape": "square", "size": 10.0},
        "controller": {"gamma": 1.0, "alpha": 0.5, "k": 0.2, "d": 0.5, "v_max": 3.0,
                       "omega_max": 3.0},
        "fit": {"every": 5, "min_samples": 20, "trust_rel_std": 0.1, "method": "gauss-newton",
                "max_iter": 200, "global_start": {"n_xy": 21, "n_t0": 7, "refine": 2,
                                                 "t0_range": [0.0, 900.0]}},
        "search": {"speed": 1.0, "lane_spacing_m": 30.0, "margin_m": 8.0, "switch_std_m": 2.0},
        "greedy": {"epsilon": 50.0, "v_sat": 1.0, "ridge": 1.0e-6},
        "horizon": {"v_max": 1.0, "omega_max": 0.2, "effort_weight": 1.0e-3,
                    "regularisation": 1.0e-6, "solver": "ipopt", "max_iter": 100,
                    "margin_m": 1.0, "accel_max": None, "omega_accel_max": None},
        "horizons": [5, 10, 20],
        "tolerance_rel": 0.05,
        "figures": True,
    }


def _get(cfg: dict, dotted: str):
    node: Any = cfg
    for k in dotted.split("."):
        node = node[k]
    return node


def _positive(cfg: dict, dotted: str) -> None:
    v = _get(cfg, dotted)
    if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise ConfigError(f"{dotted} must be a finite number > 0, got {v!r}")


def _pair(cfg: dict, dotted: str) -> tuple[float, float]:
    v = _get(cfg, dotted)
    if not (isinstance(v, (list, tuple)) and len(v) == 2
            and all(isinstance(a, (int, float)) and math.isfinite(a) for a in v) and v[1] > v[0]):
        raise ConfigError(f"{dotted} must be [low, high] with high > low, got {v!r}")
    return float(v[0]), float(v[1])


def validate(cfg: dict) -> None:
    """Semantic checks; ConfigError names the field, the value and what was expected."""
    from optsample.models import plume_model

    model = plume_model("advection-diffusion-2d", normalisation=cfg["plume"]["normalisation"])
    model.check_theta(cfg["plume"]["truth"], name="plume.truth")
    model.check_theta(cfg["plume"]["prior"], name="plume.prior")
    w = cfg["plume"]["wind"]
    if not (isinstance(w, list) and len(w) == 2 and all(isinstance(a, (int, float)) for a in w)):
        raise ConfigError(f"plume.wind must be [Vx, Vy] in m/s, got {w!r}")
    for key in ("measurement.noise_std", "mission.Ts", "formation.size", "controller.gamma",
                "controller.alpha", "controller.k", "controller.d", "controller.v_max",
                "controller.omega_max", "fit.trust_rel_std", "search.speed",
                "search.lane_spacing_m", "search.switch_std_m", "greedy.epsilon", "greedy.v_sat",
                "greedy.ridge",
                "horizon.v_max", "horizon.omega_max", "horizon.regularisation",
                "tolerance_rel"):
        _positive(cfg, key)
    for key in ("mission.steps", "seeds", "fit.every", "fit.min_samples", "horizon.max_iter"):
        v = _get(cfg, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{key} must be an integer >= 1, got {v!r}")
    if cfg["horizon"]["effort_weight"] < 0:
        raise ConfigError(f"horizon.effort_weight must be >= 0, got {cfg['horizon']['effort_weight']}")
    if cfg["horizon"]["margin_m"] < 0 or cfg["search"]["margin_m"] < 0:
        raise ConfigError("horizon.margin_m and search.margin_m must be >= 0, got "
                          f"{cfg['horizon']['margin_m']}, {cfg['search']['margin_m']}")
    for key in ("horizon.accel_max", "horizon.omega_accel_max"):
        v = _get(cfg, key)
        if v is not None:
            _positive(cfg, key)
    if cfg["horizon"]["solver"] not in ("ipopt", "sqpmethod"):
        raise ConfigError(f"horizon.solver must be 'ipopt' or 'sqpmethod', got "
                          f"{cfg['horizon']['solver']!r}")
    if cfg["formation"]["shape"] not in ("square", "triangle", "line"):
        raise ConfigError(f"formation.shape must be 'square', 'triangle' or 'line', got "
                          f"{cfg['formation']['shape']!r}")
    if cfg["fit"]["method"] not in ("gauss-newton", "levenberg-marquardt", "ipopt"):
        raise ConfigError(f"fit.method must be 'gauss-newton', 'levenberg-marquardt' or 'ipopt', "
                          f"got {cfg['fit']['method']!r}")
    hs = cfg["horizons"]
    if not isinstance(hs, list) or not all(isinstance(h, int) and not isinstance(h, bool)
                                           and h >= 1 for h in hs):
        raise ConfigError(f"horizons must be a list of integers >= 1, got {hs!r}")
    if len(set(hs)) != len(hs):
        raise ConfigError(f"horizons must not repeat a value, got {hs!r}")
    if cfg["mission"]["t_start"] < 0:
        raise ConfigError(f"mission.t_start must be >= 0 s, got {cfg['mission']['t_start']}")
    x0, x1 = _pair(cfg, "region.x")
    y0, y1 = _pair(cfg, "region.y")
    _pair(cfg, "fit.global_start.t0_range")
    starts = cfg["starts"]
    if not starts:
        raise ConfigError("starts must list at least one [x, y] start, got []")
    half = 0.5 * float(cfg["formation"]["size"]) * math.sqrt(2.0)
    for k, s in enumerate(starts):
        if not (isinstance(s, (list, tuple)) and len(s) == 2
                and all(isinstance(v, (int, float)) and math.isfinite(v) for v in s)):
            raise ConfigError(f"starts[{k}] must be [x, y] in m, got {s!r}")
        if not (x0 + half <= s[0] <= x1 - half and y0 + half <= s[1] <= y1 - half):
            raise ConfigError(f"starts[{k}] = {list(s)} puts the formation outside the region "
                              f"x {[x0, x1]}, y {[y0, y1]}")


def quick(cfg: dict) -> dict:
    """The --quick form: two starts, one seed, 80 steps, horizons {5, 10}, the figures kept."""
    out = copy.deepcopy(cfg)
    out["starts"] = out["starts"][:2]
    out["seeds"] = 1
    out["mission"]["steps"] = min(int(out["mission"]["steps"]), 80)
    out["horizons"] = [h for h in out["horizons"] if h <= 10][:2] or out["horizons"][:1]
    return out


def strategies(cfg: dict) -> list[str]:
    """Strategy names of a study: ``greedy`` and ``horizon-N`` for each N."""
    return ["greedy"] + [f"horizon-{int(h)}" for h in cfg["horizons"]]


# ----------------------------------------------------------------------------------------------
# the search phase
# ----------------------------------------------------------------------------------------------
class SweepPlanner:
    """Lawnmower search: lanes along x, ``lane_spacing`` m apart in y, inside ``bounds`` shrunk
    by ``margin``; starts with the lane nearest the centre and goes towards the farther side.

    Parameters
    ----------
    bounds : (x_min, y_min, x_max, y_max) in m.
    speed : m/s. lane_spacing, margin : m. Ts : s.
    """

    name = "sweep"

    def __init__(self, bounds, speed: float, lane_spacing: float, margin: float, Ts: float):
        self.bounds = tuple(float(b) for b in bounds)
        self.speed, self.lane, self.margin, self.Ts = float(speed), float(lane_spacing), \
            float(margin), float(Ts)
        self._waypoints: list[np.ndarray] | None = None

    def reset(self) -> None:
        self._waypoints = None

    def _plan_waypoints(self, centre: np.ndarray) -> list[np.ndarray]:
        x0, y0, x1, y1 = self.bounds
        m = self.margin
        xa, xb, ya, yb = x0 + m, x1 - m, y0 + m, y1 - m
        up = centre[1] - ya <= yb - centre[1]
        ys = np.arange(centre[1], yb + 1e-9, self.lane) if up else \
            np.arange(centre[1], ya - 1e-9, -self.lane)
        right = centre[0] - xa <= xb - centre[0]
        pts = []
        for i, yy in enumerate(ys):
            go_right = right if i % 2 == 0 else not right
            pts.append(np.array([xb if go_right else xa, yy]))
            if i + 1 < len(ys):
                pts.append(np.array([xb if go_right else xa, ys[i + 1]]))
        return pts

    def plan(self, ctx):
        from optsample.mission import PlanDecision

        c = np.asarray(ctx.centre, dtype=float)
        if self._waypoints is None:
            self._waypoints = self._plan_waypoints(c)
        while self._waypoints and np.linalg.norm(self._waypoints[0] - c) < 1e-6:
            self._waypoints.pop(0)
        if not self._waypoints:  # sweep done: sweep again from here
            self._waypoints = self._plan_waypoints(c)
            if not self._waypoints:
                return PlanDecision(np.zeros(2), mode="hold")
        d = self._waypoints[0] - c
        dist = float(np.linalg.norm(d))
        v = d / dist * min(self.speed, dist / self.Ts) if dist > 0 else np.zeros(2)
        return PlanDecision(v, mode="sweep", target=self._waypoints[0].copy())


class PhasedPlanner:
    """The search planner until the source is located, then the D-optimal planner for good.

    Located: the fit is trusted (:class:`~optsample.mission.FitPolicy`), or the latest accepted
    fit puts the source inside the region with Cramér-Rao standard deviations of ``x0`` and
    ``y0`` below ``switch_std_m``.
    """

    def __init__(self, search, planner, name: str, *, switch_std_m: float = 2.0, bounds=None,
                 param_names=PARAMS):
        self.search, self.planner, self.name = search, planner, name
        self.switch_std_m = float(switch_std_m)
        self.bounds = bounds
        self._ix, self._iy = param_names.index("x0"), param_names.index("y0")
        self._found = False

    def _located(self, ctx) -> bool:
        if ctx.trusted:
            return True
        e = ctx.estimate
        if e is None or not getattr(e, "success", False):
            return False
        std = np.sqrt(np.abs(np.diag(np.asarray(e.covariance, dtype=float))))
        x, y = float(e.theta[self._ix]), float(e.theta[self._iy])
        inside = self.bounds is None or (self.bounds[0] <= x <= self.bounds[2]
                                         and self.bounds[1] <= y <= self.bounds[3])
        return bool(inside and np.isfinite(std[[self._ix, self._iy]]).all()
                    and max(std[self._ix], std[self._iy]) < self.switch_std_m)

    def reset(self) -> None:
        self._found = False
        for p in (self.search, self.planner):
            if hasattr(p, "reset"):
                p.reset()

    def plan(self, ctx):
        if not self._found and self._located(ctx):
            self._found = True
        return self.planner.plan(ctx) if self._found else self.search.plan(ctx)


# ----------------------------------------------------------------------------------------------
# builders
# ----------------------------------------------------------------------------------------------
def _model(cfg: dict):
    from optsample.models import plume_model

    return plume_model("advection-diffusion-2d", normalisation=cfg["plume"]["normalisation"])


def _formation(cfg: dict):
    from optsample.robots import Formation

    f = cfg["formation"]
    size = float(f["size"])
    if f["shape"] == "square":
        return Formation.square(size)
    if f["shape"] == "triangle":
        return Formation.triangle(size)
    return Formation.line(4, size / 3.0)


def _controller(cfg: dict):
    from optsample.robots import CommunicationGraph, FormationController

    form = _formation(cfg)
    c = cfg["controller"]
    return FormationController(form, CommunicationGraph.complete(form.n_agents), gamma=c["gamma"],
                               alpha=c["alpha"], k=c["k"], d=c["d"], v_max=c["v_max"],
                               omega_max=c["omega_max"])


def _region(cfg: dict):
    from optsample.world.region import Region

    (x0, x1), (y0, y1) = cfg["region"]["x"], cfg["region"]["y"]
    return Region.rectangle(x1 - x0, y1 - y0, origin=(x0, y0))


def _truth_field(cfg: dict):
    from optsample.world.analytic import ImpulsePlumeField

    t = cfg["plume"]["truth"]
    return ImpulsePlumeField(**{k: float(t[k]) for k in PARAMS},
                             velocity=tuple(float(v) for v in cfg["plume"]["wind"]),
                             normalisation=cfg["plume"]["normalisation"])


def _planner(cfg: dict, strategy: str, model, form, region):
    from optsample.planning.greedy import GreedyDOptimal
    from optsample.planning.horizon import HorizonPlanner

    Ts = float(cfg["mission"]["Ts"])
    noise = float(cfg["measurement"]["noise_std"])
    g = cfg["greedy"]
    greedy = GreedyDOptimal(model=model, formation=form, noise_std=noise, epsilon=g["epsilon"],
                            v_sat=g["v_sat"], Ts=Ts, ridge=g["ridge"])
    if strategy == "greedy":
        inner = greedy
    else:
        h = cfg["horizon"]
        n = int(strategy.split("-", 1)[1])
        inner = HorizonPlanner(
            model, form, horizon=n, Ts=Ts, noise_std=noise, v_max=h["v_max"],
            omega_max=h["omega_max"], wind=np.asarray(cfg["plume"]["wind"], float),
            region=region, margin=h["margin_m"], accel_max=h["accel_max"],
            omega_accel_max=h["omega_accel_max"], effort_weight=h["effort_weight"],
            regularisation=h["regularisation"], solver=h["solver"], max_iter=h["max_iter"],
            fallback=greedy, name=strategy)
    s = cfg["search"]
    search = SweepPlanner(region.bounds, s["speed"], s["lane_spacing_m"],
                          s["margin_m"] + 0.5 * float(cfg["formation"]["size"]) * math.sqrt(2), Ts)
    return PhasedPlanner(search, inner, strategy, switch_std_m=float(s["switch_std_m"]),
                         bounds=region.bounds, param_names=tuple(model.param_names))


# ----------------------------------------------------------------------------------------------
# one run
# ----------------------------------------------------------------------------------------------
def _logdet_truth_curve(model, log, truth: np.ndarray, noise: float, wind) -> np.ndarray:
    """log det (scaled at the truth) of the FIM at the truth of the samples up to each step."""
    from optsample.estimation import logdet_spd, parameter_scale

    s = parameter_scale(model, truth)
    jac = model.jacobian(log.q, truth, wind) * s[None, :]
    steps = np.asarray(log.sample_step)
    out = np.full(log.n_steps, -np.inf)
    F = np.zeros((len(s), len(s)))
    for k in range(log.n_steps):
        J = jac[steps == k]
        F = F + J.T @ J / noise**2
        out[k] = logdet_spd(F)[0]
    return out


def _first_time_within(rel_err: np.ndarray, t: np.ndarray, tol: float) -> float | None:
    ok = np.all(rel_err <= tol, axis=1)
    idx = np.flatnonzero(ok)
    return float(t[idx[0]] - t[0]) if len(idx) else None


def run_one(task: dict) -> dict:
    """One mission: ``task`` holds ``cfg``, ``strategy``, ``start``, ``start_index``, ``seed`` and
    ``out`` (folder for the .npz log, or None). Returns the run's numbers and curves."""
    from optsample.estimation import Estimator
    from optsample.mission import FitPolicy, mission

    cfg, strategy = task["cfg"], task["strategy"]
    model = _model(cfg)
    form = _formation(cfg)
    region = _region(cfg)
    noise = float(cfg["measurement"]["noise_std"])
    wind = np.asarray(cfg["plume"]["wind"], dtype=float)
    f = cfg["fit"]
    gs = dict(f["global_start"])
    gs.update({"x_range": tuple(cfg["region"]["x"]), "y_range": tuple(cfg["region"]["y"]),
               "t0_range": tuple(gs["t0_range"])})
    policy = FitPolicy(every=int(f["every"]), min_samples=int(f["min_samples"]),
                       global_start=gs, trust_rel_std=float(f["trust_rel_std"]))
    estimator = Estimator(model, wind=wind, noise_std=noise, method=f["method"],
                          max_iter=int(f["max_iter"]))
    planner = _planner(cfg, strategy, model, form, region)
    m = cfg["mission"]
    # the same noise for every strategy: the seed depends on (study seed, run seed, start) only
    rng = np.random.default_rng([int(cfg["seed"]), int(task["seed"]), int(task["start_index"])])
    log = mission(field=_truth_field(cfg), model=model, planner=planner,
                  controller=_controller(cfg), start=task["start"], theta0=cfg["plume"]["prior"],
                  noise_std=noise, Ts=float(m["Ts"]), n_steps=int(m["steps"]), rng=rng,
                  estimator=estimator, fit=policy, wind=wind, region=region,
                  heading=float(m["heading"]), t_start=float(m["t_start"]))
    truth = model.check_theta(cfg["plume"]["truth"])
    theta = np.asarray(log.theta_hat, dtype=float)
    rel = np.abs(theta - truth[None, :]) / np.abs(truth)[None, :]
    t = np.asarray(log.t[:-1], dtype=float)
    ld_truth = _logdet_truth_curve(model, log, truth, noise, wind)
    own = np.array([md not in ("sweep", "hold") for md in log.modes])
    plan_t = np.asarray(log.plan_time_s, dtype=float)
    n_fallback = int(sum(1 for md in log.modes if md == "greedy")) if strategy != "greedy" else 0
    out = {
        "strategy": strategy, "start": list(map(float, task["start"])),
        "start_index": int(task["start_index"]), "seed": int(task["seed"]),
        "final_estimate": dict(zip(PARAMS, theta[-1].tolist())),
        "final_rel_error": dict(zip(PARAMS, rel[-1].tolist())),
        "time_within_tol_s": _first_time_within(rel, t, float(cfg["tolerance_rel"])),
        "final_logdet_fim_truth": float(ld_truth[-1]),
        "final_logdet_fim": float(log.logdet_fim[-1]),
        "search_steps": int(np.count_nonzero(~own)),
        "planner_steps": int(np.count_nonzero(own)),
        "fallback_steps": n_fallback,
        "plan_time_median_s": float(np.median(plan_t[own])) if own.any() else None,
        "plan_time_p95_s": float(np.percentile(plan_t[own], 95)) if own.any() else None,
        "converged": bool(log.converged), "n_fits_failed": int(log.n_fits_failed),
        "wall_time_s": float(log.wall_time_s),
        "_curves": {"t": t - t[0], "logdet_truth": ld_truth, "logdet": np.asarray(log.logdet_fim),
                    "max_rel_error": rel.max(axis=1), "plan_time": plan_t[own]},
        "_path": {"centre": np.asarray(log.reference), "sensors": np.asarray(log.sensor_xy),
                  "modes": list(log.modes)},
    }
    if task.get("out"):
        path = Path(task["out"]) / (f"log_{strategy}_start{task['start_index']}"
                                    f"_seed{task['seed']}.npz")
        np.savez_compressed(path, **log.as_arrays())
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
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            q = np.nanpercentile(A, [25, 50, 75], axis=0)
    return {"q25": q[0].tolist(), "median": q[1].tolist(), "q75": q[2].tolist()}


def run(cfg: dict, ctx) -> dict:
    """Run every strategy from every start for every seed; write the figures and .npz logs."""
    from optsample.study import map_runs

    strats = strategies(cfg)
    tasks = [{"cfg": cfg, "strategy": s, "start": st, "start_index": i, "seed": seed,
              "out": str(ctx.out)}
             for seed in range(int(cfg["seeds"])) for i, st in enumerate(cfg["starts"])
             for s in strats]
    runs = map_runs(run_one, tasks, workers=ctx.workers, progress=ctx.progress,
                    desc="greedy_vs_horizon")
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
            "final_logdet_fim_truth": _median_iqr([r["final_logdet_fim_truth"] for r in sel]),
            "time_within_tol_s": {**_median_iqr(reached), "n_reached": len(reached),
                                  "n_runs": len(sel)},
            "plan_time_s": {"median": float(np.median(plan_all)) if plan_all.size else None,
                            "p95": float(np.percentile(plan_all, 95)) if plan_all.size else None,
                            "n_steps": int(plan_all.size)},
            "search_steps_median": float(np.median([r["search_steps"] for r in sel])),
            "fallback_steps_total": int(sum(r["fallback_steps"] for r in sel)),
            "converged_rate": float(np.mean([r["converged"] for r in sel])),
        }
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
    import matplotlib.pyplot as plt

    from optsample.plotting.horizon import plot_bands, plot_trajectories

    names = []
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    plot_bands(t, {s: bands[s]["logdet"] for s in strats}, ax=axes[0],
               ylabel="log det FIM at the truth (scaled)")
    plot_bands(t, {s: bands[s]["error"] for s in strats}, ax=axes[1], log=True,
               ylabel="max relative error over parameters")
    axes[1].axhline(float(cfg["tolerance_rel"]), color="0.5", lw=0.8, ls=":")
    fig.tight_layout()
    fig.savefig(out / "logdet_error_bands.png", dpi=110)
    plt.close(fig)
    names.append("logdet_error_bands.png")
    field = _truth_field(cfg)
    (x0, x1), (y0, y1) = cfg["region"]["x"], cfg["region"]["y"]
    t_end = float(cfg["mission"]["t_start"]) + float(cfg["mission"]["Ts"]) * int(cfg["mission"]["steps"])
    X, Y = np.meshgrid(np.linspace(x0, x1, 161), np.linspace(y0, y1, 161))
    C = field.concentration(np.column_stack([X.ravel(), Y.ravel()]), t_end).reshape(X.shape)
    for i in range(len(cfg["starts"])):
        sel = [next(r for r in runs if r["strategy"] == s and r["seed"] == 0
                    and r["start_index"] == i) for s in strats]
        fig = plot_trajectories({"x": X, "y": Y, "c": C, "source": (float(cfg["plume"]["truth"]["x0"]),
                                                                    float(cfg["plume"]["truth"]["y0"]))},
                                [r["_path"] for r in sel],
                                [f"{r['strategy']}: max err {max(r['final_rel_error'].values()):.3f}"
                                 for r in sel])
        name = f"trajectories_start{i}_seed0.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        names.append(name)
    return names


def summary(results: dict) -> str:
    """A table per strategy: median final relative errors, time to 5 %, planning time."""
    tol = results.get("tolerance_rel", 0.05)
    head = (f"{'strategy':<12}" + "".join(f"{p:>9}" for p in PARAMS)
            + f"{'logdet':>9}{f't<{tol:.0%} (s)':>14}{'plan med':>10}{'plan p95':>10}")
    lines = ["greedy vs horizon: median final relative error per parameter", head]

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    for s, row in results.get("by_strategy", {}).items():
        errs = "".join(f"{fmt(row['final_rel_error'][p]['median'], '.2e'):>9}" for p in PARAMS)
        tw = row["time_within_tol_s"]
        reach = f"{fmt(tw['median'], '.0f')} ({tw['n_reached']}/{tw['n_runs']})"
        pt = row["plan_time_s"]
        lines.append(f"{s:<12}{errs}{fmt(row['final_logdet_fim_truth']['median'], '.1f'):>9}"
                     f"{reach:>14}{fmt(pt['median'] and pt['median'] * 1e3, '.1f') + ' ms':>10}"
                     f"{fmt(pt['p95'] and pt['p95'] * 1e3, '.1f') + ' ms':>10}")
    return "\n".join(lines)
