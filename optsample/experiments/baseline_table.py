"""The baselines' table: every strategy of the rooms (and of Problem 1) from the same starts and
seeds, with a Gaussian and a realistic sensor (docs/sensors-and-baselines.md).

:func:`run_baseline` runs one Problem 2 mission of a non-fitting strategy with a sensor seen
through a :class:`~optsample.world.sensors.SensedField`; :func:`table_run` one mission of any
strategy; :func:`main` (``optsample baselines``) runs the table, appending one JSON line per
mission, and prints it.
"""

from __future__ import annotations

import copy
import json
import time

import numpy as np

from optsample.errors import ConfigError
from optsample.experiments.baselines import BASELINES, realistic_sensor, study_planner
from optsample.experiments.common import wilson_interval

__all__ = ["run_baseline", "table_run", "baseline_rows", "row_key", "summary_table",
           "TABLE_STRATEGIES", "main", "problem1_rows", "problem1_table", "problem1_key",
           "PROBLEM1_TABLE_STRATEGIES"]


def run_baseline(cfg: dict, strategy: str, start, seed: int = 0, start_index: int = 0,
                 baselines: dict | None = None, sensor: dict | None = None) -> dict:
    """One Problem 2 mission of ``strategy`` (``"infotaxis"``, ``"ste"``, or any strategy of
    :mod:`optsample.experiments.problem2` that does not fit, e.g. ``"anemotaxis"``) from
    ``start`` with the study ``cfg`` (a resolved problem2 configuration).

    ``sensor`` None: the mission's Gaussian noise (``measurement.noise_std``). Otherwise a sensor
    configuration (:func:`optsample.world.sensors.sensor_from_config`; its ``noise_std`` replaces
    the study's): the truth is seen through a :class:`~optsample.world.sensors.SensedField`
    with its own generator, and the mission adds no noise of its own (a negligible 1e-12). The
    robots are assumed to know their sensor's data sheet: the detection limit (infotaxis's
    threshold is at least the limit; the STE treats readings at or below it as censored) and the
    outlier rate (the STE's outlier mixture). Returns the run's metrics and wall time."""
    from optsample.experiments import problem2 as p2
    from optsample.mission import FitPolicy, mission
    from optsample.models import plume_model
    from optsample.planning.anemotaxis import check_free_start

    truth = p2.room_truth(cfg["room"])
    walls = truth.planning_walls(float(cfg["no_fly"]["grid_spacing_m"]))
    no_fly = walls.inflate(float(cfg["no_fly"]["margin_m"]))
    start = check_free_start(no_fly, walls, start, name=f"starts[{start_index}]")
    rng = np.random.default_rng([int(cfg["seed"]), int(seed), int(start_index)])
    noise = float(cfg["measurement"]["noise_std"])
    field, mission_noise, limit, p_out = truth.field, noise, None, 0.0
    if sensor is not None:
        from optsample.world.sensors import SensedField, sensor_from_config

        model_s = sensor_from_config(sensor)
        noise = model_s.noise_std
        if not noise > 0:
            raise ConfigError(f"sensor.noise_std must be > 0 for the baselines, got {noise}")
        field = SensedField(truth.field, model_s,
                            np.random.default_rng([int(cfg["seed"]), int(seed), int(start_index), 1]))
        mission_noise = 1e-12
        limit = model_s.detection_limit if np.isfinite(model_s.detection_limit) else None
        p_out = model_s.outlier_rate
    m = cfg["mission"]
    Ts = float(m["Ts"])
    if strategy in BASELINES:
        planner = study_planner(cfg, strategy, no_fly, rng, baselines=baselines, noise_std=noise,
                                detection_limit=limit, outlier_prob=p_out)
    else:
        planner = p2._planner(cfg, strategy, no_fly, None, rng)
    model = plume_model("diffusion-2d")  # not fitted (FitPolicy never fits): the loop needs one
    theta0 = {"Dxx": 0.5, "Dyy": 0.5, "Dxy": 0.0, "C0": 1e6, "x0": 80.0, "y0": 80.0, "t0": 0.0}
    t0 = time.perf_counter()
    log = mission(field=field, model=model, planner=planner, controller=p2._controller(cfg),
                  start=start, theta0=theta0, noise_std=mission_noise, Ts=Ts, n_steps=int(m["steps"]),
                  rng=rng, estimator=object(), fit=FitPolicy(every=10**9), region=walls,
                  t_start=float(m["t_start"]))
    wall = time.perf_counter() - t0
    maximum = p2.field_maximum(truth, cfg)
    metrics = p2.mission_metrics(log.reference, log.modes, log.t, maximum,
                                 float(cfg["success"]["radius_m"]),
                                 p2.optimal_length(no_fly, start, maximum))
    est = getattr(planner, "estimate", None)
    err = float(np.hypot(*(est() - maximum))) if callable(est) else None
    flags = {}
    if sensor is not None:
        fl = field.flags()
        flags = {f"share_{k}": float(fl[k].mean()) for k in ("censored", "saturated", "dropped",
                                                              "outlier")}
    flags["centre_steps_in_no_fly"] = int((~no_fly.is_free(log.reference)).sum())
    flags["sensor_samples_in_walls"] = int((~walls.is_free(log.sensor_xy.reshape(-1, 2))).sum())
    return {"strategy": strategy, "start": start.tolist(), "seed": int(seed), **metrics, **flags,
            "estimate_error_m": err, "wall_time_s": wall,
            "mode_counts": {mo: int(sum(1 for x in log.modes if x == mo)) for mo in sorted(set(log.modes))}}


TABLE_STRATEGIES = ("switching-diffusion", "switching-advection", "switching-surrogate",
                    "infotaxis", "ste", "anemotaxis", "chemotaxis")


def table_run(cfg: dict, strategy: str, start, start_index: int, seed: int, sensor: str) -> dict:
    """One mission of the baselines' table: ``sensor`` ``"gaussian"`` (the study's noise) or
    ``"realistic"`` (:func:`realistic_sensor` at the study's noise level). Fitting strategies
    run through :func:`optsample.experiments.problem2.run_one` (the realistic sensor as the
    study's ``sensor.preset: realistic``, in the mission loop); the non-fitting ones through
    :func:`run_baseline` (the sensor as a :class:`~optsample.world.sensors.SensedField`): the
    same seeds, starts, mission and sensor model, not the same sensor random numbers."""
    from optsample.experiments import problem2 as p2

    noise = float(cfg["measurement"]["noise_std"])
    if strategy in p2.BASELINES:
        return run_baseline(cfg, strategy, start, seed=seed, start_index=start_index,
                            sensor=None if sensor == "gaussian" else realistic_sensor(noise))
    c = copy.deepcopy(cfg)
    if sensor != "gaussian":
        # the study's realistic preset: realistic_sensor at the study's noise (problem2's)
        c["sensor"] = {**c.get("sensor", {}), "preset": "realistic"}
    r = p2.run_one({"cfg": c, "strategy": strategy, "start": start, "start_index": start_index,
                    "seed": seed, "out": None})
    r.pop("_path", None)
    r.setdefault("estimate_error_m", None)
    return r


def baseline_rows(study: tuple, strategies, start_indices, sensors=("gaussian", "realistic"), *,
                  seeds=(0,), done=()):
    """Yield :func:`table_run` records (with ``room``, ``sensor``, ``start_index``) for a problem2
    study ``(name, cfg, starts)`` (its resolved configuration, the --quick form in the table, and
    its full start list), each sensor, strategy, start (by index into the start list) and noise
    seed. ``done``: keys ``(room, sensor, strategy, start_index, seed)`` to skip (a resumed
    run)."""
    study, cfg, starts = study
    done = set(done)
    for sen in sensors:
        for st in strategies:
            for i in start_indices:
                for seed in seeds:
                    if (study, sen, st, int(i), int(seed)) in done:
                        continue
                    r = table_run(cfg, st, starts[i], int(i), int(seed), sen)
                    r.update(room=study, sensor=sen, start_index=int(i), seed=int(seed))
                    yield r


def row_key(r: dict) -> tuple:
    """``(room, sensor, strategy, start_index, seed)`` of a table record."""
    return (r["room"], r["sensor"], r["strategy"], int(r["start_index"]), int(r["seed"]))


PROBLEM1_TABLE_STRATEGIES = ("greedy", "infotaxis", "ste")


def problem1_rows(cfg: dict, starts, strategies=PROBLEM1_TABLE_STRATEGIES, start_indices=(0, 1, 2),
                  seeds=(0, 1, 2), *, done=()):
    """Yield Problem 1 run records (:func:`optsample.experiments.problem1.run_one`, with
    ``start_index``) of a resolved problem1 study ``cfg`` (the table uses its --quick form, 500
    steps), each strategy, start (by index into the full start list ``starts``) and noise seed
    (the study's ``seed`` plus it). ``done``: keys ``("problem1", strategy, start_index, seed)``
    to skip."""
    from optsample.experiments import problem1

    done = set(done)
    for st in strategies:
        for i in start_indices:
            for seed in seeds:
                if ("problem1", st, int(i), int(seed)) in done:
                    continue
                r = problem1.run_one({"cfg": cfg, "strategy": st, "start": list(starts[i]),
                                      "seed": int(cfg["seed"]) + int(seed), "keep_log": False})
                r.update(problem="problem1", start_index=int(i), noise_seed=int(seed))
                yield r


def problem1_key(r: dict) -> tuple:
    """``("problem1", strategy, start_index, seed)`` of a Problem 1 table record."""
    return ("problem1", r["strategy"], int(r["start_index"]), int(r["noise_seed"]))


def problem1_table(rows) -> str:
    """A markdown table per strategy (all starts and seeds together) and per (strategy, start):
    reached (the centre within ``infotaxis.success_radius_m`` of the source) with its 95 %
    Wilson interval, mean time to the source of the runs that reached it and that time over the
    straight-line time, median final distance of the centre, median position error of the fit's
    estimate (the thesis's estimator, run on every strategy's samples) and of the STE's own
    estimate, and the runs whose fit met every target."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["strategy"], "all"), []).append(r)
        groups.setdefault((r["strategy"], f"({r['start'][0]:g}, {r['start'][1]:g})"), []).append(r)
    out = ["| strategy | start | reached (95 % CI) | time to source s | time / straight | "
           "final distance m | fit position error m | STE estimate error m | fit meets targets |",
           "|---|---|---|---|---|---|---|---|---|"]
    order = {s: k for k, s in enumerate(PROBLEM1_TABLE_STRATEGIES)}
    for (st, where), rs in sorted(groups.items(), key=lambda g: (order.get(g[0][0], 99), g[0][0],
                                                                 g[0][1] != "all", g[0][1])):
        n, k = len(rs), sum(bool(r["seek"]["reached"]) for r in rs)
        lo, hi = wilson_interval(k, n)
        tt = [r["seek"]["time_to_source_s"] for r in rs if r["seek"]["reached"]]
        tr = [r["seek"]["time_over_straight"] for r in rs if r["seek"]["time_over_straight"] is not None]
        fit = [float(np.hypot(r["error"]["x0"], r["error"]["y0"])) for r in rs]
        ste = [r["ste_estimate"]["position_error_m"] for r in rs if r.get("ste_estimate")]
        out.append(f"| {st} | {where} | {k}/{n} ({lo:.2f}-{hi:.2f}) | {_mean_or_dash(tt, '.0f')} | "
                   f"{_mean_or_dash(tr, '.2f')} | "
                   f"{float(np.median([r['seek']['final_distance_m'] for r in rs])):.1f} | "
                   f"{float(np.median(fit)):.2f} | "
                   f"{'-' if not ste else format(float(np.median(ste)), '.2f')} | "
                   f"{sum(bool(r['success']) for r in rs)}/{n} |")
    return "\n".join(out)


def _read_rows(path: str) -> list:
    """The JSON lines of a table's ``--out`` file ([] when there is none yet)."""
    try:
        with open(path) as f:
            return [json.loads(line) for line in f if line.strip()]
    except FileNotFoundError:
        return []


def _main_problem1(a, load) -> None:
    rows = _read_rows(a.out)
    if not a.table:
        done = {problem1_key(r) for r in rows}
        cfg = load("problem1_table72", quick=not a.full).config
        starts = load("problem1_table72").config["starts"]
        with open(a.out, "a") as f:
            for r in problem1_rows(cfg, starts, a.strategies or PROBLEM1_TABLE_STRATEGIES,
                                   a.starts, a.seeds, done=done):
                f.write(json.dumps(r, default=float) + "\n")
                f.flush()
                rows.append(r)
                print(f"problem1 {r['strategy']} start {r['start_index']} seed {r['noise_seed']}: "
                      f"{'reached' if r['seek']['reached'] else 'not reached'}, final distance "
                      f"{r['seek']['final_distance_m']:.1f} m, {r['wall_time_s']:.0f} s", flush=True)
    print(problem1_table(rows))


def main(argv, load) -> None:
    """``optsample baselines``: run the table's missions, appending one JSON line per mission to
    ``--out`` (resumable: missions already there are skipped), or print the table of an existing
    file with ``--table``. ``load(name, quick=False)`` returns a loaded study (the command passes
    :func:`optsample.study.load_study`: the studies are read above this layer)."""
    import argparse

    ap = argparse.ArgumentParser(prog="optsample baselines")
    ap.add_argument("--studies", nargs="+", default=["problem2_room1", "problem2_room2",
                                                     "problem2_room3"])
    ap.add_argument("--strategies", nargs="+", default=None,
                    help=f"default: {' '.join(TABLE_STRATEGIES)}; with --problem1: "
                         f"{' '.join(PROBLEM1_TABLE_STRATEGIES)}")
    ap.add_argument("--starts", nargs="+", type=int, default=None,
                    help="indices into each study's starts (default: 0 1 2 3; with --problem1: 0 1 2)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--sensors", nargs="+", default=["gaussian", "realistic"],
                    choices=["gaussian", "realistic"])
    ap.add_argument("--out", default="baselines_rows.jsonl")
    ap.add_argument("--table", action="store_true", help="print the table of --out and stop")
    ap.add_argument("--problem1", action="store_true",
                    help="Problem 1 (problem1_table72, --quick missions; starts index its three "
                         "starts, seeds are added to its seed): run, then print its table")
    ap.add_argument("--full", action="store_true",
                    help="with --problem1: the study's full missions (1000 steps), not --quick")
    a = ap.parse_args(argv)
    if a.problem1:
        a.starts = a.starts or [0, 1, 2]
        _main_problem1(a, load)
        return
    a.strategies = a.strategies or list(TABLE_STRATEGIES)
    a.starts = a.starts or [0, 1, 2, 3]
    rows = _read_rows(a.out)
    if a.table:
        print(summary_table(rows))
        return
    done = {row_key(r) for r in rows}
    # the studies are read once, before any mission
    loaded = {s: (s, load(s, quick=True).config, load(s).config["starts"])
              for s in a.studies}
    with open(a.out, "a") as f:
        for st in a.strategies:
            for study in a.studies:
                for r in baseline_rows(loaded[study], [st], a.starts, a.sensors, seeds=a.seeds,
                                       done=done):
                    f.write(json.dumps(r, default=float) + "\n")
                    f.flush()
                    print(f"{study} {r['sensor']} {st} start {r['start_index']} seed {r['seed']}: "
                          f"{'found' if r['success'] else 'not found'} "
                          f"{r['final_distance_m']:.1f} m, {r['wall_time_s']:.0f} s", flush=True)


def _mean_or_dash(v, f: str) -> str:
    return "-" if not v else format(float(np.mean(v)), f)


def summary_table(rows, speed: float = 1.0) -> str:
    """A markdown table per (room, sensor, strategy): success with its 95 % Wilson interval, the
    runs that reached the success radius, mean time to the source and that time over the A*
    optimal travel time (the A* length at ``speed`` m/s, the strategies' common top speed) of
    those that reached it, median final distance and median error of the strategy's own
    estimate of the source (where it has one)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["room"], r["sensor"], r["strategy"]), []).append(r)
    out = ["| room | sensor | strategy | success (95 % CI) | reached | time to source s | time / A* time "
           "| final distance m | estimate error m |", "|---|---|---|---|---|---|---|---|---|"]
    for (room, sen, st), rs in sorted(groups.items()):
        n, k = len(rs), sum(bool(r["success"]) for r in rs)
        lo, hi = wilson_interval(k, n)
        tt = [r["time_to_source_s"] for r in rs if r["time_to_source_s"] is not None]
        tr = [r["time_to_source_s"] / (r["astar_optimal_m"] / speed) for r in rs
              if r["time_to_source_s"] is not None and r["astar_optimal_m"] > 0]
        ee = [r["estimate_error_m"] for r in rs if r.get("estimate_error_m") is not None]
        out.append(f"| {room.replace('problem2_', '')} | {sen} | {st} | {k}/{n} ({lo:.2f}-{hi:.2f}) | "
                   f"{sum(bool(r['reached']) for r in rs)}/{n} | {_mean_or_dash(tt, '.0f')} | "
                   f"{_mean_or_dash(tr, '.2f')} | "
                   f"{float(np.median([r['final_distance_m'] for r in rs])):.1f} | "
                   f"{'-' if not ee else format(float(np.median(ee)), '.1f')} |")
    return "\n".join(out)
