"""Problem 1 (Sections 6.1, 7.1): estimate the Table 7.1 plume with a formation of unicycles, and
reproduce Table 7.2 from the starts (20, 20), (120, 20), (20, 120).

Strategies ``greedy`` (lawnmower sweep until the fit is trusted, then the ascent (6.5)-(6.6)),
``static``, ``lawnmower``, and the baselines ``infotaxis`` and ``ste``; every fit is (6.1) with a
warm start. :func:`build` makes a run's objects, :func:`run_one` runs one mission, :func:`run` the
study. The schema is :mod:`~optsample.experiments.problem1_schema`, the statistics
:mod:`~optsample.experiments.problem1_report` (both re-exported). The truth, the strategies and
``results.json``: ``docs/experiments.md``, "Problem 1"; what the study measured: docs/results.md.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from optsample.errors import ConfigError
from optsample.experiments import problem1_schema, sensing
from optsample.experiments.common import analytic_plume, controller, seek_metrics, t0_window
from optsample.experiments.common import formation as _formation
from optsample.experiments.common import region as _region
from optsample.experiments.problem1_report import stats, summary
from optsample.experiments.problem1_schema import CHECKS, PARAMS, SCHEMA, quick

__all__ = ["SCHEMA", "CHECKS", "quick", "run", "summary", "PARAMS", "THESIS_TABLE72",
           "build", "simulate", "run_one", "mission_figures"]

#: Table 7.2 of the thesis: estimates per start.
THESIS_TABLE72 = {
    "20,20": {"Dxx": 0.0699, "Dyy": 0.0697, "Dxy": -0.0099, "C0": 5.0043e6, "x0": 79.93,
              "y0": 79.89, "t0": 24.2717},
    "120,20": {"Dxx": 0.0703, "Dyy": 0.0703, "Dxy": -0.0101, "C0": 5.0149e6, "x0": 79.93,
               "y0": 80.08, "t0": 30.2394},
    "20,120": {"Dxx": 0.0702, "Dyy": 0.0702, "Dxy": -0.0101, "C0": 5.0124e6, "x0": 80.03,
               "y0": 79.95, "t0": 29.4507},
}

#: Targets: relative for D and C0, absolute (m, s) for x0, y0, t0.
_RELATIVE_TARGETS = ("Dxx", "Dyy", "Dxy", "C0")


# ------------------------------------------------------------------------------------ building
def _theta(cfg: dict, which: str) -> np.ndarray:
    return np.array([float(cfg["plume"][which][k]) for k in PARAMS])


def build(cfg: dict, strategy: str) -> dict:
    """The objects of one mission: model, truth, controller, region, planner, estimator, policy."""
    from optsample.mission import FitPolicy
    from optsample.planning.base import ExploreThenExploit, Hold, Lawnmower
    from optsample.planning.greedy import GreedyDOptimal

    plume = analytic_plume(cfg)  # the truth has the model's form: the inverse crime, Sec. 7.1
    model, truth, wind = plume["model"], plume["truth"], plume["wind"]
    form = _formation(cfg)
    ctrl = controller(cfg, form, cfg["formation"]["graph"])
    region = _region(cfg)
    noise = float(cfg["measurement"]["noise_std"])
    Ts = float(cfg["mission"]["Ts"])
    r = cfg["region"]
    m = float(cfg["sweep"]["margin"])
    bounds = (r["x_min"] + m, r["y_min"] + m, r["x_max"] - m, r["y_max"] - m)
    sweep = cfg["sweep"]

    def lawnmower():
        return Lawnmower(bounds, sweep["lane_spacing"], sweep["speed"], Ts)

    if strategy == "greedy":
        g = cfg["greedy"]
        planner = ExploreThenExploit(
            lawnmower(), GreedyDOptimal(model, form, noise_std=noise, epsilon=g["epsilon"],
                                        v_sat=g["v_sat"], Ts=Ts, regularisation=g["regularisation"]),
            name="greedy")
    elif strategy == "static":
        planner = Hold()
    elif strategy == "lawnmower":
        planner = lawnmower()
    elif strategy == "infotaxis":
        from optsample.experiments.baselines import problem1_infotaxis

        planner = problem1_infotaxis(cfg)
    elif strategy == "ste":
        from optsample.experiments.baselines import problem1_ste

        planner = problem1_ste(cfg)
    else:
        raise ConfigError(f"strategy must be one of {list(problem1_schema.STRATEGIES)}, got {strategy!r}")
    f = cfg["fit"]
    gl = f["global_start"]
    policy = FitPolicy(
        every=int(f["every"]), min_samples=int(f["min_samples"]),
        global_start={"x_range": (r["x_min"], r["x_max"]), "y_range": (r["y_min"], r["y_max"]),
                      "t0_range": t0_window(cfg), "n_xy": int(gl["n_xy"]),
                      "n_t0": int(gl["n_t0"]), "refine": int(gl["refine"])}
        if gl["enabled"] else None,
        trust_rel_std=float(f["trust_rel_std"]), detect_sigma=float(f["detect_sigma"]),
        global_every=int(f["global_every"]), trust=trust_rule(cfg),
        warm_from_prior=bool(f["warm_from_prior"]),
        every_trusted=None if f["every_trusted"] is None else int(f["every_trusted"]))
    sensor = sensing.sensor_model(cfg, sensing.realistic_problem1)  # None: Gaussian noise
    estimator = sensing.estimator_for(model, cfg, wind=wind, noise_std=noise, sensor=sensor,
                                      method=f["method"])
    return {"model": model, "truth": truth, "controller": ctrl, "region": region,
            "planner": planner, "estimator": estimator, "policy": policy, "wind": wind,
            "noise_std": noise, "Ts": Ts, "sensor": sensor,
            "model_lag": sensing.model_lag(cfg, sensor)}


def trust_rule(cfg: dict):
    """The hand-over rule of ``fit.trust`` (None for the relative-std rule, which the mission
    applies with ``fit.trust_rel_std``)."""
    from optsample.estimation.trust import TrustRule

    t = cfg["fit"]["trust"]
    if t["rule"] == "relative-std":
        return None
    return TrustRule(kind="localised", length=t["length_m"], alpha=float(t["alpha"]))


def _start_key(start) -> str:
    return f"{start[0]:g},{start[1]:g}"


def _errors(theta: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Signed error per parameter: relative for D and C0, absolute (m, s) for x0, y0, t0."""
    out = {}
    for i, name in enumerate(PARAMS):
        d = float(theta[i] - truth[i])
        out[name] = d / abs(truth[i]) if name in _RELATIVE_TARGETS else d
    return out


def mission_run(cfg: dict, strategy: str, start, seed: int, builder=None):
    """One mission of a study, not yet run: the strategy built by ``builder`` (default
    :func:`build`), a :class:`~optsample.mission.MissionRun` from ``start`` with the a-priori
    values as the first estimate.

    The noise stream is one per ``(seed, start)``: runs differ by seed, and strategies share the
    stream, so they are compared on the same noise. Returns ``(built, run)``: the dict of
    :func:`build` and the run.
    """
    from optsample.mission import MissionRun

    b = (builder or build)(cfg, strategy)
    rng = np.random.default_rng([int(seed), int(round(start[0] * 1000)),
                                 int(round(start[1] * 1000))])
    if strategy == "ste":  # the STE's Monte-Carlo draws: a stream of their own per (seed, start)
        b["planner"].rng = np.random.default_rng([int(seed), int(round(start[0] * 1000)),
                                                  int(round(start[1] * 1000)), 1])
    ms = cfg["mission"]
    run = MissionRun(field=b["truth"], model=b["model"], planner=b["planner"],
                     controller=b["controller"], start=np.array(start, dtype=float),
                     theta0=_theta(cfg, "prior"), noise_std=b["noise_std"], Ts=b["Ts"],
                     n_steps=int(ms["steps"]), rng=rng, estimator=b["estimator"],
                     fit=b["policy"], wind=b["wind"], region=b["region"], heading=ms["heading"],
                     t_start=ms["t_start"], substeps=int(ms["substeps"]),
                     dropouts=ms.get("dropouts") or None, sensor=b.get("sensor"),
                     model_lag=bool(b.get("model_lag", False)))
    return b, run


def simulate(cfg: dict, strategy: str, start, seed: int, builder=None):
    """:func:`mission_run` run to its end: ``(built, MissionLog)``."""
    b, run = mission_run(cfg, strategy, start, seed, builder)
    while not run.done:
        run.step()
    return b, run.log()


#: The strategies whose missions on one seed and start share their sweep: greedy explores with
#: the lawnmower's own sweep until its fit is trusted, on the same noise stream, so until then
#: the two missions are the same computation. The study runs them as one task of this name.
SHARED_SWEEP = "lawnmower+greedy"


def simulate_shared_sweep(cfg: dict, start, seed: int) -> tuple[tuple, tuple]:
    """The lawnmower's and greedy's missions on ``seed`` from ``start``, the sweep they share
    computed once: ``((built, log) of the lawnmower, (built, log) of greedy)``, each log the
    one :func:`simulate` gives (timings aside).

    The lawnmower's run is stepped; after the fit of its first trusted step (where greedy's
    planner hands over from its sweep) the run's state and planner are copied (a snapshot in
    memory), and greedy's run goes on from that copy with its own planner, whose sweep is the
    copied lawnmower. With dropouts in the config, or when the fit is never trusted, greedy's
    mission runs from its start.
    """
    b_lawn, run = mission_run(cfg, "lawnmower", start, seed)
    snapshot = None
    while not run.done:
        run.sense()
        if snapshot is None and run.state.belief.trusted and not cfg["mission"].get("dropouts"):
            snapshot = copy.deepcopy((run.state, run.planner))
        run.act()
    lawn = (b_lawn, run.log())
    if snapshot is None:
        return lawn, simulate(cfg, "greedy", start, seed)
    b_greedy, run = mission_run(cfg, "greedy", start, seed)
    run.state, run.planner.explore = snapshot  # the planner has not switched: it never planned
    while not run.done:
        run.step()
    return lawn, (b_greedy, run.log())


def run_one(task: dict) -> dict:
    """One mission (top-level so that the process pool can pickle it).

    ``task``: cfg, strategy, start, seed, keep_log, and optionally ``figures_out``: a folder
    where this mission's own figures are written (:func:`mission_figures`; drawn by the workers,
    beside the other missions). Returns the run record (plain values) and, with keep_log, the
    MissionLog under ``"log"`` (and the figures' names under ``"figure_files"``).

    The strategy :data:`SHARED_SWEEP` is the lawnmower's and greedy's missions
    (:func:`simulate_shared_sweep`): their two records under ``"runs"``.
    """
    if task["strategy"] == SHARED_SWEEP:
        pair = simulate_shared_sweep(task["cfg"], task["start"], task["seed"])
        return {"runs": [_mission_record({**task, "strategy": name}, sim)
                         for name, sim in zip(("lawnmower", "greedy"), pair)]}
    return _mission_record(task)


def _mission_record(task: dict, simulated: tuple | None = None) -> dict:
    """:func:`run_one`'s record of one mission; ``simulated``: its ``(built, log)`` when it has
    run already."""
    cfg, strategy, start, seed = task["cfg"], task["strategy"], task["start"], task["seed"]
    t0 = time.perf_counter()
    b, log = simulated or simulate(cfg, strategy, start, seed)
    truth = _theta(cfg, "truth")
    theta = np.asarray(log.final_theta, dtype=float)
    est = log.final_estimate
    std = (np.sqrt(np.maximum(np.diag(np.asarray(est.covariance)), 0.0)) if est is not None
           else np.full(len(PARAMS), np.inf))
    std_truth, logdet_true = _information_at_truth(b, log, truth)
    err = _errors(theta, truth)
    targets = cfg["targets"]
    within = {k: bool(abs(err[k]) <= targets[k]) for k in PARAMS}
    switched = getattr(b["planner"], "switched_at", None)
    rec = {
        "strategy": strategy,
        "start": [float(start[0]), float(start[1])],
        "seed": int(seed),
        "estimate": dict(zip(PARAMS, theta.tolist())),
        "truth": dict(zip(PARAMS, truth.tolist())),
        "crlb_std": dict(zip(PARAMS, std.tolist())),
        "crlb_std_at_truth": dict(zip(PARAMS, std_truth.tolist())),
        "error": err,
        "within_target": within,
        "success": bool(all(within.values())),
        "final_logdet_fim": float(log.logdet_fim[-1]),
        "final_logdet_fim_at_truth": float(logdet_true),
        "n_samples": log.n_samples,
        "converged": bool(log.converged),
        "n_fits": len(log.fits),
        "n_fits_failed": log.n_fits_failed,
        "first_trusted_step": (int(np.argmax(log.trusted)) if log.trusted.any() else None),
        "switched_at_step": switched,
        "saturation_share": float(np.mean(log.saturated)),
        "projected_share": float(np.mean(log.projected)),
        "fit_time_s": float(np.sum(log.fit_time_s)),
        "plan_time_s": float(np.sum(log.plan_time_s)),
        "wall_time_s": time.perf_counter() - t0,
        # reaching the source (the field's metric; the truth used for reporting only)
        "seek": _seek(cfg, log, truth),
        # the planner's and the fits' statuses (MissionLog.status_counts)
        **log.status_counts(),
    }
    return _with_extras(rec, task, b, log, truth)


def _information_at_truth(b: dict, log, truth: np.ndarray) -> tuple[np.ndarray, float]:
    """The design's information at the truth, what the samples could give at best (6.3): the
    (7,) CRLB std per parameter and the log det of the scaled FIM. With a sensor model, of the
    readings that carry information (neither dropped nor censored)."""
    from optsample.estimation import crlb, fisher_information, logdet_spd, parameter_scale, scale_fim

    q_info = log.q if b.get("sensor") is None else log.q[~(log.sensor_dropped | log.sensor_censored)]
    F_true = fisher_information(b["model"], q_info, truth, noise_std=b["noise_std"], wind=b["wind"])
    std_truth = np.sqrt(np.maximum(np.diag(crlb(F_true)), 0.0))
    return std_truth, logdet_spd(scale_fim(F_true, parameter_scale(b["model"], truth)))[0]


def _with_extras(rec: dict, task: dict, b: dict, log, truth: np.ndarray) -> dict:
    """``rec`` with the STE's estimate, the sensor's counts and, with ``keep_log``, the log, its
    log det curve at the truth and the mission's figures."""
    cfg, strategy, start = task["cfg"], task["strategy"], task["start"]
    model = b["model"]
    if strategy == "ste":  # the STE's own estimate of the release (truth for reporting only)
        rec["ste_estimate"] = _ste_estimate(b["planner"], truth)
    if b.get("sensor") is not None:  # what the sensor model did (the outliers: simulator's truth)
        rec["sensor_counts"] = log.sensor_counts()
        rec["fit_loss"] = getattr(b["estimator"], "loss", "linear")
    if task.get("keep_log"):
        rec["log"] = log
        rec["logdet_truth_curve"] = logdet_curve(model, log, truth, b["noise_std"], b["wind"])
        if task.get("figures_out"):
            rec["figure_files"] = mission_figures(cfg, strategy, _start_key(start), log,
                                                  Path(task["figures_out"]), model=model)
    return rec


def _ste_estimate(planner, truth: np.ndarray) -> dict:
    """The STE's final posterior summary (``release_summary``: the most probable position, the
    posterior mean t0 and geometric-mean C0, the position's spread) and its errors against the
    truth: ``position_error_m``, ``t0_error_s``, ``C0_rel_error``."""
    est = planner.release_summary()
    return {**est, "position_error_m": float(np.hypot(est["x0"] - truth[4], est["y0"] - truth[5])),
            "t0_error_s": est["t0"] - float(truth[6]), "C0_rel_error": est["C0"] / float(truth[3]) - 1.0}


def _seek(cfg: dict, log, truth: np.ndarray) -> dict:
    return seek_metrics(log.reference, log.t, truth[4:6], cfg["infotaxis"]["success_radius_m"],
                        cfg["infotaxis"]["speed"])


def logdet_curve(model, log, theta, noise_std: float, wind) -> np.ndarray:
    """(m,) log det of the scaled FIM (6.2) of the samples up to each step, at ``theta`` (the
    truth: a measure of the design alone, comparable between strategies). -inf where singular.
    ``log``: a MissionLog, or anything with its ``q``, ``sample_step``, ``n_steps`` and sensor
    flags (a loaded log's arrays)."""
    from optsample.estimation import parameter_scale

    s = parameter_scale(model, theta)
    J = model.jacobian(np.asarray(log.q), theta, wind) * s[None, :] / noise_std
    steps = np.asarray(log.sample_step)
    lost = getattr(log, "sensor_dropped", None)
    if lost is not None and (lost.any() or log.sensor_censored.any()):
        keep = ~(lost | log.sensor_censored)  # no information in dropped or censored readings
        J, steps = J[keep], steps[keep]
    m = log.n_steps
    per_step = np.zeros((m, J.shape[1], J.shape[1]))
    np.add.at(per_step, steps, J[:, :, None] * J[:, None, :])
    F = np.cumsum(per_step, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):  # singular before the plume is seen
        sign, val = np.linalg.slogdet(F)
    return np.where(sign > 0, val, -np.inf)


def _with_failed(stats: dict, failed: list[dict], strategy: str, key: str, seeds) -> dict:
    """``stats`` (over the runs that finished) with ``n_failed``, the group's runs that raised,
    when there are any (they enter no statistic)."""
    n = sum(1 for f in failed if strategy in f["key"]["strategy"].split("+")
            and _start_key(f["key"]["start"]) == key and f["key"]["seed"] in seeds)
    return {**stats, "n_failed": n} if n else stats


def run(cfg: dict, ctx) -> dict:
    """Run the study; figures (PNG) and logs (.npz) go to ``ctx.out``."""
    from optsample.runner import map_runs

    seed0 = int(cfg["seed"])
    n_mc = int(cfg["monte_carlo"]["seeds"])
    seeds = [seed0 + i for i in range(n_mc)]
    base_seeds = seeds[:min(int(cfg["baselines"]["seeds"]), n_mc)]
    strategies = ["greedy"] + [s for s in ("static", "lawnmower", "infotaxis", "ste")
                               if cfg["baselines"][s]]
    tasks = _tasks(cfg, ctx, strategies, seeds, base_seeds)
    # the SHARED_SWEEP tasks go first (the longest); records come back in the tasks' order
    pairs = "lawnmower" in strategies
    todo = [dict(t, strategy=SHARED_SWEEP) if pairs and t["strategy"] == "lawnmower" else t
            for t in tasks
            if not (pairs and t["strategy"] == "greedy" and t["seed"] in base_seeds)]
    rank = {SHARED_SWEEP: 0, "greedy": 1}
    todo.sort(key=lambda t: rank.get(t["strategy"], 2))
    t0 = time.perf_counter()
    # ok runs only; the runs that raised are in records.failed (run_study lists them)
    ran = map_runs(run_one, todo, ctx=ctx, key=("strategy", "start", "seed"),
                   desc="problem1 missions")
    failed = getattr(ran, "failed", [])
    ran = [rec for r in ran for rec in (r["runs"] if "runs" in r else [r])]
    wall = time.perf_counter() - t0
    position = {(t["strategy"], _start_key(t["start"]), t["seed"]): i for i, t in enumerate(tasks)}
    records = sorted(ran, key=lambda r: position[(r["strategy"], _start_key(r["start"]), r["seed"])])
    files = _write_outputs(cfg, records, Path(ctx.out))
    table, mc, base = _tables(cfg, records, failed, strategies, seeds, base_seeds)
    return {
        "runs": records,
        "table72": table,
        "monte_carlo": mc,
        "baselines": base,
        "targets": cfg["targets"],
        "truth": cfg["plume"]["truth"],
        "n_missions": len(records),
        "missions_wall_time_s": wall,
        "files": files,
    }


def _tasks(cfg: dict, ctx, strategies: list[str], seeds: list[int], base_seeds: list[int]) -> list[dict]:
    """One task per start, strategy and seed (greedy on every Monte-Carlo seed, the baselines on
    ``base_seeds``); the first seed's missions keep their logs when the study writes any."""
    keep = bool(cfg["output"]["figures"] or cfg["output"]["logs"] or cfg["output"]["animation"])
    figures_out = str(ctx.out) if cfg["output"]["figures"] else None
    tasks = []
    for start in cfg["starts"]:
        for strategy in strategies:
            for i, seed in enumerate(seeds if strategy == "greedy" else base_seeds):
                task = {"cfg": cfg, "strategy": strategy, "start": list(start),
                        "seed": seed, "keep_log": keep and i == 0}
                if task["keep_log"] and figures_out is not None:
                    task["figures_out"] = figures_out  # not part of the run's identity ("out")
                tasks.append(task)
    return tasks


def _write_outputs(cfg: dict, records: list[dict], out: Path) -> list[str]:
    """Take the kept logs, curves and figures' names out of ``records``; write the logs (.npz),
    the figures and the animations the study asks for into ``out``. Returns the files' names."""
    logs = {}
    curves = {}
    mission_files = {}
    for rec in records:
        log = rec.pop("log", None)
        curve = rec.pop("logdet_truth_curve", None)
        drawn = rec.pop("figure_files", None)
        if log is not None:
            logs[(rec["strategy"], _start_key(rec["start"]))] = log
            curves[(rec["strategy"], _start_key(rec["start"]))] = curve
            if drawn is not None:
                mission_files[(rec["strategy"], _start_key(rec["start"]))] = drawn
    files = []
    if cfg["output"]["logs"]:
        for (strategy, key), log in logs.items():
            name = f"log_{strategy}_{key.replace(',', '_')}.npz"
            np.savez_compressed(out / name, **log.as_arrays())
            files.append(name)
    if cfg["output"]["figures"]:
        files += _figures(cfg, logs, curves, out, drawn=mission_files)
    if cfg["output"]["animation"]:
        files += _animations(cfg, logs, out)
    return files


def _tables(cfg: dict, records: list[dict], failed: list[dict], strategies: list[str],
            seeds: list[int], base_seeds: list[int]) -> tuple[dict, dict, dict]:
    """Per start: the first seed's greedy estimates beside the thesis's (Table 7.2), the greedy
    Monte-Carlo statistics, and each strategy's statistics on the baseline seeds."""
    targets = cfg["targets"]
    table = {}
    mc = {}
    base = {}
    for start in cfg["starts"]:
        key = _start_key(start)
        greedy = [r for r in records if r["strategy"] == "greedy" and _start_key(r["start"]) == key]
        first = next((r for r in greedy if r["seed"] == int(cfg["seed"])), None)
        table[key] = None if first is None else {  # None: that run failed
            "estimate": first["estimate"], "error": first["error"],
            "within_target": first["within_target"], "crlb_std": first["crlb_std"],
            "thesis": THESIS_TABLE72.get(key)}
        mc[key] = _with_failed(stats(greedy, targets), failed, "greedy", key, seeds)
        base[key] = {}
        for strategy in strategies:
            rs = [r for r in records if r["strategy"] == strategy
                  and _start_key(r["start"]) == key and r["seed"] in base_seeds]
            base[key][strategy] = _with_failed(stats(rs, targets), failed, strategy, key,
                                               base_seeds)
    return table, mc, base


def mission_figures(cfg: dict, strategy: str, key: str, log, out: Path, *, model=None) -> list[str]:
    """One mission's figures (PNG in ``out``): its trajectories over the true field and, for the
    greedy strategy, its estimates with CRLB bands and the true against the estimated plume.
    ``key`` is the start as ``"x,y"``. Returns the files' names."""
    from optsample.plotting import close
    from optsample.plotting import problem1 as p1

    truth = _theta(cfg, "truth")
    model = analytic_plume(cfg)["model"] if model is None else model
    wind = np.array(cfg["plume"]["wind"], dtype=float)
    r = cfg["region"]
    extent = (r["x_min"], r["x_max"], r["y_min"], r["y_max"])
    tag = f"{strategy}_{key.replace(',', '_')}"
    files = []
    fig = p1.trajectory_figure(log, model, truth, wind, extent, title=f"{strategy}, start ({key})")
    fig.savefig(out / f"trajectories_{tag}.png", dpi=110)
    close(fig)
    files.append(f"trajectories_{tag}.png")
    if strategy == "greedy":
        fig = p1.estimates_figure(log, truth, title=f"estimates, start ({key})")
        fig.savefig(out / f"estimates_{tag}.png", dpi=110)
        close(fig)
        files.append(f"estimates_{tag}.png")
        fig = p1.plume_comparison_figure(model, truth, np.asarray(log.final_theta), wind,
                                         extent, t=float(log.t[-1]),
                                         title=f"true vs estimated plume, start ({key})")
        fig.savefig(out / f"plume_{tag}.png", dpi=110)
        close(fig)
        files.append(f"plume_{tag}.png")
    return files


def _figures(cfg: dict, logs: dict, curves: dict, out: Path, drawn: dict | None = None) -> list[str]:
    """Every mission's figures (drawn by :func:`run_one` where the mission ran: their names in
    ``drawn``), then the log det figure of each start."""
    from optsample.plotting import close
    from optsample.plotting import problem1 as p1

    files = [name for k in sorted(logs) for name in (drawn or {}).get(k, [])]
    for key in sorted({k for (_, k) in logs}):
        these = {s: lg for (s, k), lg in logs.items() if k == key}
        at_truth = {s: (np.asarray(logs[(s, k)].t[:-1]), c) for (s, k), c in curves.items()
                    if k == key}
        fig = p1.logdet_figure(these, at_truth, title=f"log det FIM (scaled), start ({key})")
        fig.savefig(out / f"logdet_{key.replace(',', '_')}.png", dpi=110)
        close(fig)
        files.append(f"logdet_{key.replace(',', '_')}.png")
    return files


def _animations(cfg: dict, logs: dict, out: Path) -> list[str]:
    """One GIF per start of the greedy mission (first seed): :mod:`optsample.plotting.animation`."""
    from optsample.plotting.animation import animate_mission

    plume = analytic_plume(cfg)
    files = []
    for (strategy, key), log in sorted(logs.items()):
        if strategy != "greedy":
            continue
        name = f"animation_{strategy}_{key.replace(',', '_')}.gif"
        curve = logdet_curve(plume["model"], log, plume["theta"],
                             float(cfg["measurement"]["noise_std"]), plume["wind"])
        animate_mission(log.as_arrays(), model=plume["model"], truth_theta=plume["theta"],
                        truth_field=plume["truth"], wind=plume["wind"], extent=plume["extent"],
                        out=out / name, logdet_truth=curve,
                        title=f"{strategy}, start ({key})")
        files.append(name)
    return files
