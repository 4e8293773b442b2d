"""Problem 2 (thesis Secs. 6.2, 7.2): find the contaminated inlet of a ventilated walled room.

Strategies, each named ``<variant>-<model>`` or a baseline:

* ``estimation-<model>``: after each fit the formation goes to the estimated source along A*
  paths, whatever the fit's quality (Fig. 7.5a);
* ``switching-<model>``: the same while ``log det FIM >= J_min``, anemotaxis below (Fig. 7.5b);
* ``anemotaxis``: upwind only; ``chemotaxis``: gradient climbing on the formation's samples.

``<model>`` is a key of the ``models`` section (the study files use ``diffusion``, ``advection``,
``continuous``: (3.7) with V = 0, (3.7) with the measured wind, and (6.7)).

Per run, ``results.json`` holds ``success`` (the virtual centre ends within ``success.radius_m`` of
the field's maximum), ``time_to_source_s`` (first time within that radius, from the mission's
start; None if never), ``path_length_m`` (the centre's path up to then, or to the end),
``path_ratio`` (that length over the A* length from the start to the maximum moved into the
no-fly grid's free space), ``final_distance_m``, ``n_switches`` (changes between seeking and
anemotaxis), ``fits_failed`` and ``n_fits``.

The truth field comes from :mod:`optsample.world.rooms` (computed flow and transport, cached on
disk); the section ``room`` of the study is handed to it unchanged.
"""

from __future__ import annotations

import copy
import json
import math
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from optsample.errors import ConfigError

__all__ = ["defaults", "validate", "quick", "run", "summary", "BASELINES", "VARIANTS",
           "run_one", "room_truth", "RoomTruth", "WindowedEstimator", "mission_metrics"]

BASELINES = ("anemotaxis", "chemotaxis")
VARIANTS = ("estimation", "switching")


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------
def _impulse_prior() -> dict:
    return {"Dxx": 0.1, "Dyy": 0.1, "Dxy": 0.0, "C0": 1.0e4, "x0": 50.0, "y0": 50.0, "t0": 0.0}


def defaults() -> dict:
    """The full schema with its defaults (the bundled studies set every value with a reason)."""
    return {
        "seed": 0,
        "room": {},  # free-form: optsample.world.rooms validates it
        "formation": {"shape": "square", "size": 3.0},
        "controller": {"gamma": 1.0, "alpha": 0.5, "k": 0.2, "d": 1.0, "v_max": 2.0,
                       "omega_max": 1.0},
        "no_fly": {"margin_m": 8.0, "grid_spacing_m": 2.0},
        "measurement": {"noise_std": 0.01},
        "mission": {"Ts": 1.0, "steps": 600, "t_start": 60.0},
        "fit": {"every": 10, "min_samples": 40, "trust_rel_std": 0.1, "method": "gauss-newton",
                "max_iter": 50, "global_start": False, "global_every": 5,
                "t0_range": [-1200.0, 1200.0]},
        "models": {
            "diffusion": {"name": "diffusion-2d", "options": {}, "wind": "zero", "j_min": 0.0,
                          "window_s": 0.0, "prior": _impulse_prior()},
            "advection": {"name": "advection-diffusion-2d", "options": {}, "wind": "measured",
                          "j_min": 0.0, "window_s": 0.0, "prior": _impulse_prior()},
            "continuous": {"name": "continuous-source", "options": {}, "wind": "zero",
                           "j_min": 0.0, "window_s": 0.0,
                           "prior": {"K": 0.1, "q0": 1.0, "x0": 50.0, "y0": 50.0, "t0": 0.0}},
            "local": {"name": "diffusion-2d", "options": {}, "wind": "zero", "j_min": 0.0,
                      "window_s": 60.0, "prior": _impulse_prior()},
        },
        "strategies": ["estimation-diffusion", "switching-diffusion", "anemotaxis", "chemotaxis"],
        "seek": {"speed": 1.0, "tau": 4.0, "advance_radius": 0.5, "arrive_radius": 1.0},
        "anemotaxis": {"speed": 1.0, "wind_floor": 0.02, "lookahead_m": 1.0,
                       "turn_step_deg": 15.0, "max_turn_deg": 75.0},
        "chemotaxis": {"speed": 1.0, "window_s": 10.0, "min_t_stat": 3.0},
        "starts": [[20.0, 20.0]],
        "seeds": 1,
        "success": {"radius_m": 8.0},
        "figures": True,
    }


def _positive(cfg: dict, dotted: str) -> None:
    node: Any = cfg
    for k in dotted.split("."):
        node = node[k]
    if not (isinstance(node, (int, float)) and math.isfinite(node) and node > 0):
        raise ConfigError(f"{dotted} must be a finite number > 0, got {node!r}")


def _strategy_parts(name: str, models: dict) -> tuple[str, str | None]:
    if name in BASELINES:
        return name, None
    variant, _, model = str(name).partition("-")
    if variant not in VARIANTS or model not in models:
        raise ConfigError(
            f"strategies entry {name!r} must be one of {list(BASELINES)} or '<variant>-<model>' with"
            f" variant in {list(VARIANTS)} and model in {sorted(models)}")
    return variant, model


def validate(cfg: dict) -> None:
    """Semantic checks; ConfigError names the field, the value and what was expected."""
    from optsample.models import plume_model

    for key in ("formation.size", "no_fly.margin_m", "measurement.noise_std", "mission.Ts",
                "controller.d", "controller.v_max", "controller.omega_max", "seek.speed",
                "seek.tau", "seek.advance_radius", "seek.arrive_radius", "anemotaxis.speed",
                "anemotaxis.turn_step_deg", "anemotaxis.max_turn_deg", "chemotaxis.speed",
                "chemotaxis.window_s", "success.radius_m"):
        _positive(cfg, key)
    if cfg["formation"]["shape"] not in ("square", "triangle", "line"):
        raise ConfigError(f"formation.shape must be 'square', 'triangle' or 'line', got "
                          f"{cfg['formation']['shape']!r}")
    if cfg["no_fly"]["grid_spacing_m"] < 0:
        raise ConfigError(f"no_fly.grid_spacing_m must be >= 0 (0: the field's grid), got "
                          f"{cfg['no_fly']['grid_spacing_m']}")
    if cfg["mission"]["steps"] < 1:
        raise ConfigError(f"mission.steps must be >= 1, got {cfg['mission']['steps']}")
    if cfg["mission"]["t_start"] < 0:
        raise ConfigError(f"mission.t_start must be >= 0 s, got {cfg['mission']['t_start']}")
    if cfg["seeds"] < 1:
        raise ConfigError(f"seeds must be >= 1, got {cfg['seeds']}")
    if cfg["fit"]["every"] < 1:
        raise ConfigError(f"fit.every must be >= 1, got {cfg['fit']['every']}")
    if cfg["fit"]["global_every"] < 1:
        raise ConfigError(f"fit.global_every must be >= 1, got {cfg['fit']['global_every']}")
    tr = cfg["fit"]["t0_range"]
    if not (len(tr) == 2 and all(isinstance(v, (int, float)) for v in tr) and tr[0] < tr[1]):
        raise ConfigError(f"fit.t0_range must be [low, high] in s with low < high, got {tr!r}")
    if cfg["seek"]["speed"] * cfg["seek"]["tau"] <= 2 * cfg["seek"]["advance_radius"]:
        raise ConfigError(
            f"seek.speed * seek.tau must exceed 2 * seek.advance_radius, got "
            f"{cfg['seek']['speed']} * {cfg['seek']['tau']} <= 2 * {cfg['seek']['advance_radius']}")
    if not cfg["strategies"]:
        raise ConfigError("strategies must name at least one strategy, got []")
    models = cfg["models"]
    for key, m in models.items():
        if not isinstance(m, dict):
            raise ConfigError(f"models.{key} must be a mapping, got {m!r}")
        if m.get("wind") not in ("zero", "measured"):
            raise ConfigError(f"models.{key}.wind must be 'zero' or 'measured', got {m.get('wind')!r}")
        model = plume_model(m["name"], **dict(m.get("options") or {}))
        model.check_theta(m["prior"], name=f"models.{key}.prior")
        if not (isinstance(m.get("j_min"), (int, float)) and math.isfinite(m["j_min"])):
            raise ConfigError(f"models.{key}.j_min must be a finite number, got {m.get('j_min')!r}")
        w = m.get("window_s")
        if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
            raise ConfigError(f"models.{key}.window_s must be >= 0 s (0: every sample), got {w!r}")
        if w > 0 and m["wind"] == "measured":
            raise ConfigError(f"models.{key}.window_s must be 0 with wind 'measured' (the mission"
                              f" fits a measured-wind model itself, on every sample), got {w}")
    for s in cfg["strategies"]:
        _strategy_parts(s, models)
    starts = cfg["starts"]
    if not starts:
        raise ConfigError("starts must list at least one [x, y] start, got []")
    for k, s in enumerate(starts):
        if not (isinstance(s, (list, tuple)) and len(s) == 2
                and all(isinstance(v, (int, float)) and math.isfinite(v) for v in s)):
            raise ConfigError(f"starts[{k}] must be [x, y] in m, got {s!r}")


def quick(cfg: dict) -> dict:
    """The --quick form: one start, one seed, few steps, the figures kept."""
    out = copy.deepcopy(cfg)
    out["starts"] = out["starts"][:1]
    out["seeds"] = 1
    out["mission"]["steps"] = min(int(out["mission"]["steps"]), 120)
    room = out.get("room")
    if isinstance(room, dict) and room:
        # the rooms' quick form stores the plume only up to rooms.QUICK_T_END (900 s)
        room["quick"] = True
        out["mission"]["t_start"] = min(float(out["mission"]["t_start"]), 600.0)
    return out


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


_RASTERS: dict = {}


def _raster_cached(region, spacing: float):
    key = (id(region), spacing)
    if key not in _RASTERS:
        _RASTERS[key] = region.rasterise(spacing)
    return _RASTERS[key]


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
class WindowedEstimator:
    """An estimator that fits only the samples of the last ``window_s`` seconds (a *local* model
    in time and hence in space, Chapter 3's locally averaged plume), delegating to ``base``
    (an :class:`optsample.estimation.Estimator`). ``window_s = 0`` fits every sample, the
    thesis's (6.1). The mission's Fisher information (and J) still covers every sample."""

    def __init__(self, base, window_s: float) -> None:
        self.base = base
        self.window_s = float(window_s)

    def fit(self, q, y, theta0):
        q = np.asarray(q, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.window_s > 0 and len(y):
            keep = q[:, -1] >= q[:, -1].max() - self.window_s
            q, y = q[keep], y[keep]
        return self.base.fit(q, y, theta0)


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


def _planner(cfg: dict, strategy: str, no_fly, model, rng):
    from optsample.planning.anemotaxis import AnemotaxisPlanner
    from optsample.planning.chemotaxis import ChemotaxisPlanner
    from optsample.planning.seek import SourceSeeker

    Ts = float(cfg["mission"]["Ts"])
    a = cfg["anemotaxis"]
    anemo = AnemotaxisPlanner(no_fly, a["speed"], Ts, wind_floor=a["wind_floor"],
                              lookahead_m=a["lookahead_m"], turn_step_deg=a["turn_step_deg"],
                              max_turn_deg=a["max_turn_deg"], rng=rng)
    if strategy == "anemotaxis":
        return anemo
    if strategy == "chemotaxis":
        c = cfg["chemotaxis"]
        return ChemotaxisPlanner(no_fly, c["speed"], Ts, c["window_s"], rng,
                                 min_t_stat=c["min_t_stat"], lookahead_m=a["lookahead_m"],
                                 turn_step_deg=a["turn_step_deg"], name="chemotaxis")
    variant, key = _strategy_parts(strategy, cfg["models"])
    s = cfg["seek"]
    j_min = float(cfg["models"][key]["j_min"]) if variant == "switching" else None
    return SourceSeeker(no_fly, model.param_names, speed=s["speed"], dt=Ts, tau=s["tau"],
                        advance_radius=s["advance_radius"], j_min=j_min, anemotaxis=anemo,
                        arrive_radius=s["arrive_radius"], name=strategy)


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


def mission_end(cfg: dict) -> float:
    """Time (s) of a mission's last sample step end: ``t_start + steps * Ts``."""
    m = cfg["mission"]
    return float(m["t_start"]) + float(m["Ts"]) * int(m["steps"])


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


def run_one(task: dict) -> dict:
    """One mission: ``task`` holds ``cfg``, ``strategy``, ``start`` (2,), ``start_index``, ``seed``
    and ``out`` (a folder for the .npz log, or None). Returns the run's metrics and its path."""
    from optsample.estimation import Estimator
    from optsample.mission import FitPolicy, mission
    from optsample.models import plume_model
    from optsample.planning.anemotaxis import check_free_start

    cfg, strategy = task["cfg"], task["strategy"]
    truth = task.get("truth") or room_truth(cfg["room"])
    walls = truth.planning_walls(float(cfg["no_fly"]["grid_spacing_m"]))
    no_fly = walls.inflate(float(cfg["no_fly"]["margin_m"]))
    start = check_free_start(no_fly, walls, task["start"], name=f"starts[{task['start_index']}]")
    rng = np.random.default_rng([int(cfg["seed"]), int(task["seed"]), int(task["start_index"])])
    variant, key = _strategy_parts(strategy, cfg["models"])
    mcfg = cfg["models"][key if key is not None else sorted(cfg["models"])[0]]
    model = plume_model(mcfg["name"], **dict(mcfg.get("options") or {}))
    noise = float(cfg["measurement"]["noise_std"])
    f = cfg["fit"]
    if key is None:  # baselines never fit
        policy, estimator, wind = FitPolicy(every=10**9), None, None
    else:
        gs = None
        if f["global_start"]:  # not in the thesis: a coarse search over the room and t0_range
            x0r, x1r, y0r, y1r = walls.extent
            gs = {"x_range": (x0r, x1r), "y_range": (y0r, y1r),
                  "t0_range": tuple(float(v) for v in f["t0_range"])}
        policy = FitPolicy(every=int(f["every"]), min_samples=int(f["min_samples"]),
                           trust_rel_std=float(f["trust_rel_std"]), global_start=gs,
                           global_every=int(f["global_every"]))
        wind = "measured" if mcfg["wind"] == "measured" else None
        # with the measured wind the mission refits through a copy of this estimator carrying
        # the new wind (window_s is 0 there, checked by validate)
        estimator = Estimator(model, noise_std=noise, method=f["method"],
                              max_iter=int(f["max_iter"]))
        if float(mcfg["window_s"]) > 0:
            estimator = WindowedEstimator(estimator, float(mcfg["window_s"]))
    planner = _planner(cfg, strategy, no_fly, model, rng)
    m = cfg["mission"]
    t0 = time.perf_counter()
    log = mission(field=truth.field, model=model, planner=planner, controller=_controller(cfg),
                  start=start, theta0=mcfg["prior"], noise_std=noise, Ts=float(m["Ts"]),
                  n_steps=int(m["steps"]), rng=rng, estimator=estimator if key else object(),
                  fit=policy, wind=wind, region=walls, t_start=float(m["t_start"]))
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
    from optsample.study import map_runs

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
    figures = []
    if cfg["figures"]:
        from optsample.plotting import close, subplots
        from optsample.plotting.problem2 import plot_logdet_runs, plot_room_runs

        bg = _background(truth, cfg)
        for seed in range(int(cfg["seeds"])):
            for i in range(len(cfg["starts"])):
                sel = [r for r in runs if r["seed"] == seed and r["start_index"] == i]
                titles = [f"{r['strategy']}: {'found' if r['success'] else 'not found'}"
                          f" ({r['final_distance_m']:.1f} m)" for r in sel]
                fig = plot_room_runs(bg, [r["_path"] for r in sel], titles)
                name = f"paths_start{i}_seed{seed}.png"
                fig.savefig(Path(ctx.out) / name, dpi=110)
                close(fig)
                figures.append(name)
                fitted = [r for r in sel if r["strategy"] not in BASELINES]
                if fitted:
                    fig, ax = subplots(figsize=(7, 4))
                    j = []
                    for r in fitted:
                        variant, key = _strategy_parts(r["strategy"], cfg["models"])
                        j.append(float(cfg["models"][key]["j_min"]) if variant == "switching"
                                 else None)
                    plot_logdet_runs([r["_path"] for r in fitted],
                                     [r["strategy"] for r in fitted], j, ax=ax)
                    ax.set_title(f"start {i} {cfg['starts'][i]}: log det FIM, J_min dashed,"
                                 " switches x")
                    name = f"logdet_start{i}_seed{seed}.png"
                    fig.tight_layout()
                    fig.savefig(Path(ctx.out) / name, dpi=110)
                    close(fig)
                    figures.append(name)
    for r in runs:
        r.pop("_path", None)
    by_strategy = {}
    for s in cfg["strategies"]:
        sel = [r for r in runs if r["strategy"] == s]
        n_failed = sum(1 for f in failed if f["key"]["strategy"] == s)
        if not sel:
            by_strategy[s] = {"n_runs": 0, "n_failed": n_failed}
            continue
        ratios = [r["path_ratio"] for r in sel if r["path_ratio"] is not None]
        by_strategy[s] = {
            "n_runs": len(sel),
            "success_rate": float(np.mean([r["success"] for r in sel])),
            "median_final_distance_m": float(np.median([r["final_distance_m"] for r in sel])),
            "median_path_ratio": float(np.median(ratios)) if ratios else None,
            "total_switches": int(sum(r["n_switches"] for r in sel)),
            "total_fits_failed": int(sum(r["fits_failed"] for r in sel)),
            **({"n_failed": n_failed} if n_failed else {}),
        }
    return {"room": truth.name, "field_maximum": field_maximum(truth, cfg).tolist(),
            "success_radius_m": float(cfg["success"]["radius_m"]), "runs": runs,
            "by_strategy": by_strategy, "figures": figures}


def summary(results: dict) -> str:
    """A table: per strategy, success rate, median final distance and path ratio."""
    lines = [f"Problem 2, room {results.get('room', '')!s}: maximum at "
             f"{results.get('field_maximum')}, success radius {results.get('success_radius_m')} m",
             f"{'strategy':<26}{'runs':>5}{'success':>9}{'final d (m)':>13}{'path ratio':>12}"
             f"{'switches':>10}{'fits failed':>13}"]
    for s, row in results.get("by_strategy", {}).items():
        if not row.get("n_runs"):
            lines.append(f"{s:<26}{0:>5}  every run failed ({row.get('n_failed', 0)})")
            continue
        ratio = row.get("median_path_ratio")
        lines.append(f"{s:<26}{row['n_runs']:>5}{row['success_rate']:>9.2f}"
                     f"{row['median_final_distance_m']:>13.1f}"
                     f"{(f'{ratio:.2f}' if ratio is not None else '-'):>12}"
                     f"{row['total_switches']:>10}{row['total_fits_failed']:>13}")
    return "\n".join(lines)
