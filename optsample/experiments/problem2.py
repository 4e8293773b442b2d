"""Problem 2 (thesis Secs. 6.2, 7.2): find the contaminated inlet of a ventilated walled room.

Strategies ``estimation-<model>`` (Fig. 7.5a), ``switching-<model>`` (Fig. 7.5b; the switch is
:class:`~optsample.estimation.trust.TrustRule` under ``switch.rule: localised``), and the
baselines ``anemotaxis``, ``chemotaxis``, ``infotaxis``, ``ste``; ``<model>`` is a key of the
``models`` section. The truth is :func:`room_truth` (:mod:`optsample.world.rooms`); a model on the
room's wall is mapped to ``x0, y0`` by :class:`SourceMap`. Per run :func:`mission_metrics`
(success, time to source, path ratio, switches); over runs, rates with Wilson intervals
(:func:`wilson_interval`). The strategies, the switch and the record: ``docs/experiments.md``,
"Problem 2", and ``docs/problem2.md``.
"""

from __future__ import annotations

import json
import math
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from optsample.estimation.windowed import WallSearchEstimator, WindowedEstimator
from optsample.experiments import sensing
from optsample.experiments.common import controller, mission_end, realistic_sensor, wilson_interval
from optsample.experiments.problem2_schema import (
    BASELINES,
    CHECKS,
    SCHEMA,
    SWITCH_RULES,
    VARIANTS,
    model_options,
    quick,
    strategy_parts,
)
from optsample.memo import per_object
from optsample.models.source_map import SourceMap
from optsample.planning.trust_seek import MappedSeeker, TrustSeeker

__all__ = ["SCHEMA", "CHECKS", "quick", "run", "summary", "BASELINES", "VARIANTS",
           "SWITCH_RULES", "run_one", "room_truth", "RoomTruth", "WindowedEstimator", "TrustSeeker",
           "WallSearchEstimator", "SourceMap", "MappedSeeker", "model_options",
           "mission_metrics", "wilson_interval", "formation_size"]

# ----------------------------------------------------------------------------------------------
# the truth
# ----------------------------------------------------------------------------------------------
class RoomTruth:
    """What a run needs from the room: ``field`` (concentration, wind), ``walls``
    (OccupancyGrid of the room), ``maximum`` (2,) m, ``name``, and optionally ``region`` (the
    room's polygons, rasterised at the planning grid's spacing when given)."""

    def __init__(self, field, walls, maximum, name: str, region=None) -> None:
        self.field = field
        self.walls = walls
        self.maximum = np.asarray(maximum, dtype=float).reshape(2)
        self.name = name
        self.region = region

    def planning_walls(self, spacing: float):
        """The walls on the planning grid: the region rasterised at ``spacing`` m (0, or no
        region: the field's own grid)."""
        if spacing <= 0 or self.region is None:
            return self.walls
        return _raster_cached(self.region, float(spacing))


@per_object
def _raster_cached(region, spacing: float):
    """``region.rasterise(spacing)``, built once per region (a Region compares by identity)."""
    return region.rasterise(spacing)


@lru_cache(maxsize=4)
def _room_cached(room_json: str) -> RoomTruth:
    from optsample.world import rooms

    room_cfg = json.loads(room_json)
    built = rooms.build_room(room_cfg)
    return RoomTruth(built.field, built.walls, built.field.maximum(), str(built.config["name"]),
                     region=built.field.region)


def room_truth(room_cfg: dict) -> RoomTruth:
    """The room of a study's ``room`` section (built once per process; the flow and transport
    are cached on disk by :mod:`optsample.world.rooms`)."""
    return _room_cached(json.dumps(room_cfg, sort_keys=True))


# ----------------------------------------------------------------------------------------------
# one run
# ----------------------------------------------------------------------------------------------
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
    return controller(cfg, _formation(cfg), "complete")


def _planner(cfg: dict, strategy: str, no_fly, model, rng):
    from optsample.planning.anemotaxis import AnemotaxisPlanner
    from optsample.planning.chemotaxis import ChemotaxisPlanner
    Ts = float(cfg["mission"]["Ts"])
    a = cfg["anemotaxis"]
    anemo = AnemotaxisPlanner(no_fly, a["speed"], Ts, wind_floor=a["wind_floor"],
                              lookahead_m=a["lookahead_m"], turn_step_deg=a["turn_step_deg"],
                              max_turn_deg=a["max_turn_deg"], rng=rng)
    if strategy == "anemotaxis":
        return anemo
    if strategy in ("infotaxis", "ste"):  # the field's baselines (docs/sensors-and-baselines.md)
        from optsample.experiments.baselines import study_planner

        return study_planner(cfg, strategy, no_fly, rng)
    if strategy == "chemotaxis":
        c = cfg["chemotaxis"]
        return ChemotaxisPlanner(no_fly, c["speed"], Ts, c["window_s"], rng,
                                 min_t_stat=c["min_t_stat"], lookahead_m=a["lookahead_m"],
                                 turn_step_deg=a["turn_step_deg"], name="chemotaxis")
    variant, key = strategy_parts(strategy, cfg["models"])
    s = cfg["seek"]
    sm = SourceMap(model)
    kw = dict(speed=s["speed"], Ts=Ts, tau=s["tau"], advance_radius=s["advance_radius"],
              anemotaxis=anemo, arrive_radius=s["arrive_radius"], name=strategy)
    if variant != "switching":
        return MappedSeeker(no_fly, sm.names, j_min=None, source_map=sm, **kw)
    sw = cfg["switch"]
    if sw["rule"] == "thesis-calibrated":
        return MappedSeeker(no_fly, sm.names, j_min=float(cfg["models"][key]["j_min"]),
                            source_map=sm, **kw)
    from optsample.estimation.trust import TrustRule

    rule = TrustRule("localised", length=sw["length_m"], alpha=float(sw["alpha"]),
                     model_error=float(sw["model_error"]))
    # j_min is a placeholder that makes SourceSeeker a switching seeker; TrustSeeker.trusted
    # replaces its test
    return TrustSeeker(no_fly, sm.names, j_min=0.0, source_map=sm, rule=rule, model=model,
                       formation_size=formation_size(cfg),
                       noise_std=float(cfg["measurement"]["noise_std"]), **kw)


def formation_size(cfg: dict) -> float:
    """The formation's size, m: the largest distance between two of its agents."""
    off = np.asarray(_formation(cfg).offsets, dtype=float)
    return float(np.max(np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1))))


def _group(mode: str) -> str:
    return "seek" if mode in ("seek", "arrived") else mode


def mission_metrics(centre: np.ndarray, modes, t: np.ndarray, maximum: np.ndarray, radius: float,
                    optimal_m: float) -> dict:
    """The per-run numbers of ``results.json`` from the centre's path ``centre`` (m+1, 2) m at
    times ``t`` (m+1,) s, the modes (m,), the field's maximum (2,) m, the success radius (m) and
    the A*-optimal length (m)."""
    centre = np.asarray(centre, dtype=float)
    dist = np.hypot(*(centre - maximum[None, :]).T)
    inside = np.flatnonzero(dist <= radius)
    k_end = int(inside[0]) if len(inside) else len(centre) - 1
    steps = np.hypot(*np.diff(centre[:k_end + 1], axis=0).T)
    length = float(steps.sum())
    groups = [_group(m) for m in modes]
    n_switches = sum(1 for a, b in zip(groups[:-1], groups[1:])
                     if a != b and "seek" in (a, b))
    return {
        "success": bool(dist[-1] <= radius),
        "reached": bool(len(inside) > 0),
        "time_to_source_s": float(t[k_end] - t[0]) if len(inside) else None,
        "path_length_m": length,
        "astar_optimal_m": float(optimal_m),
        "path_ratio": (length / optimal_m if optimal_m > 0 else None) if len(inside) else None,
        "final_distance_m": float(dist[-1]),
        "min_distance_m": float(dist.min()),
        "n_switches": int(n_switches),
    }


def field_maximum(truth: RoomTruth, cfg: dict) -> np.ndarray:
    """Where the field peaks at the mission's end (the contaminated inlet's cell; it can shift by
    a cell along the inlet while the plume develops), (2,) m; ``truth.maximum`` for a field whose
    ``maximum`` takes no time."""
    try:
        return np.asarray(truth.field.maximum(mission_end(cfg)), dtype=float).reshape(2)
    except TypeError:
        return truth.maximum


def optimal_length(no_fly, start, maximum) -> float:
    """A* length (m) from ``start`` to the field's maximum moved into the start's free piece of
    the no-fly grid (the closest a formation's centre can get to it)."""
    from optsample.planning.astar import astar
    from optsample.planning.seek import FreeSpace

    goal = FreeSpace(no_fly).project(np.asarray(maximum, float), np.asarray(start, float))
    s = no_fly.world_to_cell(np.asarray(start, float))[0]
    g = no_fly.world_to_cell(goal)[0]
    path = astar(no_fly.blocked, tuple(s), tuple(g), spacing=no_fly.spacing, snap=True)
    return float(path.cost) if path.found else math.inf


def _fitting(cfg: dict, key: str | None, model, walls, sensor) -> tuple:
    """``(policy, estimator, wind)`` of a strategy fitting ``models.<key>`` (key None: a
    baseline, which never fits): the fit policy, the estimator (on the wall with its search,
    windowed) and the model's wind (``"measured"`` or None)."""
    from optsample.mission import FitPolicy

    if key is None:
        return FitPolicy(every=10**9), None, None
    f = cfg["fit"]
    mcfg = cfg["models"][key]
    noise = float(cfg["measurement"]["noise_std"])
    gs = None
    g = f["global_start"]
    if g["enabled"]:  # not in the thesis: a coarse search over the room and t0
        x0r, x1r, y0r, y1r = walls.extent
        gs = {"x_range": (x0r, x1r), "y_range": (y0r, y1r),
              "t0_range": (float(g["t0_min"]), float(g["t0_max"])), "n_xy": int(g["n_xy"]),
              "n_t0": int(g["n_t0"]), "refine": int(g["refine"])}
    policy = FitPolicy(every=int(f["every"]), min_samples=int(f["min_samples"]),
                       trust_rel_std=float(f["trust_rel_std"]), global_start=gs,
                       global_every=int(f["global_every"]))
    wind = "measured" if mcfg["wind"] == "measured" else None
    # with the measured wind the mission refits through a copy of this estimator carrying
    # the new wind (window_s is 0 there, checked by CHECKS)
    on_wall = "boundary" in model.options
    estimator = sensing.estimator_for(
        model, cfg, wind=None, noise_std=noise, sensor=sensor, method=f["method"],
        max_iter=int(f["max_iter"]),
        # the inlet's rate and the room's background are not negative
        bounds={"q0": (0.0, math.inf), "background": (0.0, math.inf)} if on_wall else None)
    if on_wall and float(mcfg.get("wall_search_m", 0.0)) > 0:
        estimator = WallSearchEstimator(estimator, model, float(mcfg["wall_search_m"]))
    if float(mcfg["window_s"]) > 0:
        estimator = WindowedEstimator(estimator, float(mcfg["window_s"]))
    return policy, estimator, wind


def run_one(task: dict) -> dict:
    """One mission: ``task`` holds ``cfg``, ``strategy``, ``start`` (2,), ``start_index``, ``seed``
    and ``out`` (a folder for the .npz log, or None). Returns the run's metrics and its path."""
    from optsample.mission import mission
    from optsample.models import plume_model
    from optsample.planning.anemotaxis import check_free_start

    cfg, strategy = task["cfg"], task["strategy"]
    truth = task.get("truth") or room_truth(cfg["room"])
    walls = truth.planning_walls(float(cfg["no_fly"]["grid_spacing_m"]))
    no_fly = walls.inflate(float(cfg["no_fly"]["margin_m"]))
    start = check_free_start(no_fly, walls, task["start"], name=f"starts[{task['start_index']}]")
    rng = np.random.default_rng([int(cfg["seed"]), int(task["seed"]), int(task["start_index"])])
    variant, key = strategy_parts(strategy, cfg["models"])
    mkey = key if key is not None else sorted(cfg["models"])[0]
    mcfg = cfg["models"][mkey]
    model = plume_model(mcfg["name"], **model_options(cfg, mkey, walls))
    noise = float(cfg["measurement"]["noise_std"])
    sensor = sensing.sensor_model(cfg, realistic_sensor)  # None: Gaussian noise at noise_std
    policy, estimator, wind = _fitting(cfg, key, model, walls, sensor)
    planner = _planner(cfg, strategy, no_fly, model, rng)
    m = cfg["mission"]
    t0 = time.perf_counter()
    log = mission(field=truth.field, model=model, planner=planner, controller=_controller(cfg),
                  start=start, theta0=mcfg["prior"], noise_std=noise, Ts=float(m["Ts"]),
                  n_steps=int(m["steps"]), rng=rng, estimator=estimator if key else object(),
                  fit=policy, wind=wind, region=walls, t_start=float(m["t_start"]), sensor=sensor)
    wall = time.perf_counter() - t0
    maximum = field_maximum(truth, cfg)
    metrics = mission_metrics(log.reference, log.modes, log.t, maximum,
                              float(cfg["success"]["radius_m"]),
                              optimal_length(no_fly, start, maximum))
    sensors = log.sensor_xy
    entered = int((~walls.is_free(sensors.reshape(-1, 2))).sum())
    no_fly_hits = int((~no_fly.is_free(log.reference)).sum())
    out = {
        "strategy": strategy, "start": start.tolist(), "start_index": int(task["start_index"]),
        "seed": int(task["seed"]), **metrics, "fits_failed": int(log.n_fits_failed),
        "n_fits": len(log.fits), "final_theta": dict(zip(log.param_names, log.final_theta.tolist()))
        if key else None, "final_logdet_fim": float(log.logdet_fim[-1]) if key else None,
        "sensor_samples_in_walls": entered, "centre_steps_in_no_fly": no_fly_hits,
        "mode_counts": {mo: int(sum(1 for x in log.modes if x == mo)) for mo in sorted(set(log.modes))},
        "wall_time_s": wall,
        **log.status_counts(),  # the planner's and the fits' statuses
        **({"sensor_counts": log.sensor_counts()} if sensor is not None else {}),
    }
    if task.get("out"):
        path = Path(task["out"]) / f"log_{strategy}_start{task['start_index']}_seed{task['seed']}.npz"
        np.savez_compressed(path, **log.as_arrays())
    out["_path"] = {"centre": log.reference, "modes": list(log.modes), "targets": log.targets,
                    "sensors": sensors[:: max(1, len(sensors) // 300)], "t": log.t[:-1],
                    "logdet": log.logdet_fim}
    return out


# ----------------------------------------------------------------------------------------------
# the study
# ----------------------------------------------------------------------------------------------
def _background(truth: RoomTruth, cfg: dict) -> dict:
    walls = truth.planning_walls(float(cfg["no_fly"]["grid_spacing_m"]))
    xc, yc = walls.cell_centres()
    X, Y = np.meshgrid(xc, yc)
    t_end = mission_end(cfg)
    c = np.asarray(truth.field.concentration(np.column_stack([X.ravel(), Y.ravel()]), t_end))
    x0, x1, y0, y1 = walls.extent
    return {"concentration": c.reshape(walls.shape), "extent": (x0, x1, y0, y1),
            "walls": walls.blocked, "no_fly": walls.inflate(float(cfg["no_fly"]["margin_m"])).blocked,
            "maximum": field_maximum(truth, cfg), "radius": float(cfg["success"]["radius_m"]),
            "openings": {**dict(getattr(truth.field, "inlets", {}) or {}),
                         **dict(getattr(truth.field, "outlets", {}) or {})}}


def run(cfg: dict, ctx) -> dict:
    """Run every strategy from every start for every seed; write one figure per start and seed
    (one panel per strategy) and one .npz log per run under ``ctx.out``."""
    from optsample.planning.anemotaxis import check_free_start
    from optsample.runner import map_runs

    truth = room_truth(cfg["room"])
    walls = truth.planning_walls(float(cfg["no_fly"]["grid_spacing_m"]))
    no_fly = walls.inflate(float(cfg["no_fly"]["margin_m"]))
    for i, st in enumerate(cfg["starts"]):  # bad starts fail before any mission runs
        check_free_start(no_fly, walls, st, name=f"starts[{i}]")
    # worker processes rebuild it from the cache
    inline = truth if getattr(ctx, "in_process", ctx.workers <= 1) else None
    tasks = [{"cfg": cfg, "strategy": s, "start": st, "start_index": i, "seed": seed,
              "out": str(ctx.out), "truth": inline}
             for seed in range(int(cfg["seeds"])) for i, st in enumerate(cfg["starts"])
             for s in cfg["strategies"]]
    # ok runs only, in task order; the runs that raised are in runs.failed (run_study lists them)
    runs = map_runs(run_one, tasks, ctx=ctx, key=("strategy", "start_index", "seed"), desc="problem2")
    failed = getattr(runs, "failed", [])
    figures = _figures(cfg, runs, truth, Path(ctx.out)) if cfg["figures"] else []
    for r in runs:
        r.pop("_path", None)
    by_strategy = {s: _strategy_summary([r for r in runs if r["strategy"] == s],
                                        sum(1 for f in failed if f["key"]["strategy"] == s))
                   for s in cfg["strategies"]}
    return {"room": truth.name, "field_maximum": field_maximum(truth, cfg).tolist(),
            "success_radius_m": float(cfg["success"]["radius_m"]), "runs": runs,
            "by_strategy": by_strategy, "figures": figures}


def _figures(cfg: dict, runs: list[dict], truth: RoomTruth, out: Path) -> list[str]:
    """Per start and seed, the paths of every strategy (one panel each) and the log det FIM of
    the fitting strategies, as PNG in ``out``. Returns the files' names."""
    from optsample.plotting import close, subplots
    from optsample.plotting.problem2 import plot_logdet_runs, plot_room_runs

    figures = []
    bg = _background(truth, cfg)
    for seed in range(int(cfg["seeds"])):
        for i in range(len(cfg["starts"])):
            sel = [r for r in runs if r["seed"] == seed and r["start_index"] == i]
            titles = [f"{r['strategy']}: {'found' if r['success'] else 'not found'}"
                      f" ({r['final_distance_m']:.1f} m)" for r in sel]
            fig = plot_room_runs(bg, [r["_path"] for r in sel], titles)
            name = f"paths_start{i}_seed{seed}.png"
            fig.savefig(out / name, dpi=110)
            close(fig)
            figures.append(name)
            fitted = [r for r in sel if r["strategy"] not in BASELINES]
            if fitted:
                fig, ax = subplots(figsize=(7, 4))
                j = []
                for r in fitted:
                    variant, key = strategy_parts(r["strategy"], cfg["models"])
                    j.append(float(cfg["models"][key]["j_min"]) if variant == "switching"
                             and cfg["switch"]["rule"] == "thesis-calibrated" else None)
                plot_logdet_runs([r["_path"] for r in fitted],
                                 [r["strategy"] for r in fitted], j, ax=ax)
                ax.set_title(f"start {i} {cfg['starts'][i]}: log det FIM, switches x")
                name = f"logdet_start{i}_seed{seed}.png"
                fig.tight_layout()
                fig.savefig(out / name, dpi=110)
                close(fig)
                figures.append(name)
    return figures


def _strategy_summary(sel: list[dict], n_failed: int) -> dict:
    """One strategy's outcome over its finished runs ``sel``: success and reach rates with
    their 95 % Wilson intervals, medians, totals; ``n_failed`` runs that raised."""
    if not sel:
        return {"n_runs": 0, "n_failed": n_failed}
    ratios = [r["path_ratio"] for r in sel if r["path_ratio"] is not None]
    times = [r["time_to_source_s"] for r in sel if r["time_to_source_s"] is not None]
    k = int(sum(bool(r["success"]) for r in sel))
    k_reached = int(sum(bool(r["reached"]) for r in sel))
    return {
        "n_runs": len(sel),
        "n_success": k,
        "success_rate": k / len(sel),
        "success_wilson95": list(wilson_interval(k, len(sel))),
        "n_reached": k_reached,
        "reached_wilson95": list(wilson_interval(k_reached, len(sel))),
        "median_time_to_source_s": float(np.median(times)) if times else None,
        "median_final_distance_m": float(np.median([r["final_distance_m"] for r in sel])),
        "median_path_ratio": float(np.median(ratios)) if ratios else None,
        "total_switches": int(sum(r["n_switches"] for r in sel)),
        "total_fits_failed": int(sum(r["fits_failed"] for r in sel)),
        **({"n_failed": n_failed} if n_failed else {}),
    }


def summary(results: dict) -> str:
    """A table: per strategy, success rate, median final distance and path ratio."""
    lines = [f"Problem 2, room {results.get('room', '')!s}: maximum at "
             f"{results.get('field_maximum')}, success radius {results.get('success_radius_m')} m",
             f"{'strategy':<26}{'runs':>5}{'success':>9}{'95% Wilson':>15}{'t src (s)':>11}"
             f"{'final d (m)':>13}{'path ratio':>12}{'switches':>10}{'fits failed':>13}"]
    for s, row in results.get("by_strategy", {}).items():
        if not row.get("n_runs"):
            lines.append(f"{s:<26}{0:>5}  every run failed ({row.get('n_failed', 0)})")
            continue
        ratio = row.get("median_path_ratio")
        lo, hi = row.get("success_wilson95") or (math.nan, math.nan)
        tts = row.get("median_time_to_source_s")
        lines.append(f"{s:<26}{row['n_runs']:>5}{row['success_rate']:>9.2f}"
                     f"{f'[{lo:.2f}, {hi:.2f}]':>15}{(f'{tts:.0f}' if tts is not None else '-'):>11}"
                     f"{row['median_final_distance_m']:>13.1f}"
                     f"{(f'{ratio:.2f}' if ratio is not None else '-'):>12}"
                     f"{row['total_switches']:>10}{row['total_fits_failed']:>13}")
    return "\n".join(lines)
