"""The field's baselines: infotaxis and Bayesian source-term estimation (STE) on the robots'
own computation of the room's flow (Problem 2), infotaxis over the open region (Problem 1).

This module builds the planners (it sits above ``world`` and ``planning``) from what the robots
are assumed to know (:func:`robot_room`: the room's geometry, inlet speeds, outlet pressures,
viscosity and diffusivity; never the truth's concentration field, nor which inlet carries the
release), see :mod:`optsample.planning.ste`. :func:`study_planner` is what
:mod:`optsample.experiments.problem2` calls for the strategies ``"infotaxis"`` and ``"ste"``;
:func:`run_baseline` runs one Problem 2 mission of a non-fitting strategy with a sensor seen
through a :class:`~optsample.world.sensors.SensedField`; :func:`main` runs the baselines' table.

Settings (:data:`SETTINGS_SCHEMA`, :data:`PROBLEM1_INFOTAXIS`) are argued from the problems'
scales beside each. Infotaxis's in the rooms were revised after a diagnosis on room 1's starts
4-7 (not those of the table), see docs/sensors-and-baselines.md.
"""

from __future__ import annotations

import copy
import json
import time
from functools import lru_cache

import numpy as np

from optsample.config import Field, defaults_of
from optsample.errors import ConfigError

__all__ = ["BASELINES", "SETTINGS_SCHEMA", "baseline_defaults", "realistic_sensor", "robot_room",
           "robot_flow",
           "residence_time", "build_infotaxis", "study_planner", "build_ste", "run_baseline",
           "table_run", "baseline_rows", "row_key", "summary_table", "TABLE_STRATEGIES", "main",
           "PROBLEM1_INFOTAXIS", "problem1_infotaxis", "PROBLEM1_STE", "problem1_ste",
           "seek_metrics", "problem1_rows", "problem1_table", "problem1_key",
           "PROBLEM1_TABLE_STRATEGIES"]

BASELINES = ("infotaxis", "ste")


_GRID = "[lowest, highest, count] (log-spaced)"

#: The ``infotaxis`` and ``ste`` sections of a problem2 study (the defaults, with the reason for
#: each; set once from the rooms' scales, never from an outcome in a room).
SETTINGS_SCHEMA = {
    "infotaxis": {
        "speed": Field(1.0, gt=0.0, unit="m/s", doc="as the thesis's strategies in the studies"),
        "step": Field(4.0, gt=0.0, unit="m", doc="one move: two planning cells"),
        "threshold_sigma": Field(5.0, gt=0.0, doc="a detection is a reading above this many noise "
                                                  "stds (and above the detection limit)"),
        "rate": Field(1.0, gt=0.0, unit="hits/s", doc="the source's emission as the sensor sees "
                                                      "it; used only with rates null"),
        "rates": Field([0.1, 1000.0, 9], nullable=True, length=3, items=Field(0.0, gt=0.0),
                       expect=_GRID, doc="the emission is unknown: the belief is over (cell, "
                                         "rate), these rates (hits/s), 4 decades"),
        "diffusivity": Field(5.0, gt=0.0, unit="m^2/s", doc="an effective (turbulent) spread, "
                                                            "10x the rooms' eddy diffusivity"),
        "lifetime": Field(None, type=float, gt=0.0, nullable=True, unit="s",
                          doc="null: the room's mean residence time (free area / inflow, from "
                              "the geometry and the inlet speeds; room 1: 2992 s)"),
        "sensor_radius": Field(2.0, gt=0.0, unit="m", doc="one planning cell"),
        "found_radius": Field(3.0, gt=0.0, unit="m",
                              doc="above the belief cell's half-diagonal (2.83 m), so an agent "
                                  "anywhere in a cell rules it out; below the 4 m a sensor can "
                                  "get to a source at a wall (8 m margin less the half-size)"),
        "cell_spacing": Field(4.0, gt=0.0, unit="m", doc="belief cells (the room's flow grid)"),
    },
    "ste": {
        "speed": Field(1.0, gt=0.0, unit="m/s", doc="as the thesis's strategies"),
        "step": Field(4.0, gt=0.0, unit="m", doc="one move: two planning cells"),
        "snapshot_dt": Field(30.0, gt=0.0, unit="s", doc="as the rooms' stored snapshots"),
        "rel_error": Field(0.3, ge=0.0, doc="the upwind model's error against the truth's TVD "
                                            "transport"),
        "n_draws": Field(128, ge=2, doc="posterior draws for the information gain"),
        "rates_openings": Field([0.01, 100.0, 25], length=3, items=Field(0.0, gt=0.0),
                                expect=_GRID, doc="release concentrations of an inlet, 4 decades"),
        "rates_cells": Field([0.01, 1000.0, 25], length=3, items=Field(0.0, gt=0.0), expect=_GRID,
                             doc="point sources, concentration m^2/s, 5 decades"),
        "commit_std": Field(8.0, gt=0.0, unit="m", doc="go to the estimate once its spread is "
                                                       "below the no-fly margin"),
        "prefetch": Field(1, ge=0, doc="the 3 x 3 cells around a new receptor in the same "
                                       "backward run"),
    },
}


#: The ``infotaxis`` section of a problem1 study: infotaxis over the open region (defaults argued
#: from Problem 1's scales and its a-priori values, never from the truth).
PROBLEM1_INFOTAXIS = {
    "speed": Field(1.0, gt=0.0, unit="m/s", doc="the sweep's speed and the greedy's v_sat"),
    "step": Field(4.0, gt=0.0, unit="m", doc="one move: one belief cell"),
    "threshold_sigma": Field(5.0, gt=0.0, doc="a detection is a reading above 5 noise stds, as "
                                              "the fit's detect_sigma"),
    "rates": Field([0.1, 1000.0, 9], length=3, items=Field(0.0, gt=0.0), expect=_GRID,
                   doc="hits/s; the emission is unknown: belief over (cell, rate), 4 decades"),
    "diffusivity": Field(0.084, gt=0.0, unit="m^2/s", doc="Table 7.1's a-priori Dxx"),
    "lifetime": Field(1000.0, gt=0.0, unit="s", doc="the mission's length: lambda = sqrt(D tau) "
                                                    "= 9 m, the puff's scale over the mission"),
    "sensor_radius": Field(2.0, gt=0.0, unit="m", doc="half a belief cell"),
    "found_radius": Field(3.0, gt=0.0, unit="m", doc="above a belief cell's half-diagonal "
                                                     "(2.83 m): an agent in a cell rules it out"),
    "cell_spacing": Field(4.0, gt=0.0, unit="m", doc="belief cells over the region"),
    "margin": Field(10.0, ge=0.0, unit="m", doc="moves keep the centre this far inside the "
                                                "region (as the sweep's margin)"),
    "success_radius_m": Field(8.5, gt=0.0, unit="m",
                              doc="reached: the centre within the formation's diagonal (6 m "
                                  "square) of the source"),
}


def _problem1_region(cfg: dict):
    from optsample.world.region import Region

    r = cfg["region"]
    return Region.rectangle(r["x_max"] - r["x_min"], r["y_max"] - r["y_min"],
                            origin=(r["x_min"], r["y_min"]))


def _problem1_no_fly(cfg: dict, spacing: float, margin: float):
    """Where the centre may go in Problem 1: the region on a grid of ``spacing`` m, less
    ``margin`` m along its sides."""
    from optsample.world.occupancy import OccupancyGrid

    r = cfg["region"]
    fine = _problem1_region(cfg).rasterise(float(spacing))
    xy = fine.cell_to_world(np.argwhere(np.ones(fine.shape, bool)))
    m = float(margin)
    inside = ((xy[:, 0] >= r["x_min"] + m) & (xy[:, 0] <= r["x_max"] - m)
              & (xy[:, 1] >= r["y_min"] + m) & (xy[:, 1] <= r["y_max"] - m))
    return OccupancyGrid(fine.origin, fine.spacing, ~inside.reshape(fine.shape))


def problem1_infotaxis(cfg: dict):
    """Infotaxis for Problem 1 (a problem1 study ``cfg``): the belief over the region on a grid
    of ``infotaxis.cell_spacing``, the Poisson hit model with the wind the agents measure, the
    unknown emission rate marginalised, detections from a threshold on the reading, the
    formation's king moves inside the region less ``infotaxis.margin``."""
    from optsample.planning.infotaxis import HitModel, InfotaxisPlanner

    c = cfg["infotaxis"]
    cells = _problem1_region(cfg).rasterise(float(c["cell_spacing"]))
    no_fly = _problem1_no_fly(cfg, 0.5 * float(c["cell_spacing"]), c["margin"])
    hits = HitModel(rate=1.0, diffusivity=c["diffusivity"], lifetime=c["lifetime"],
                    sensor_radius=c["sensor_radius"])
    noise = float(cfg["measurement"]["noise_std"])
    return InfotaxisPlanner(cells, no_fly, hits, threshold=float(c["threshold_sigma"]) * noise,
                            speed=c["speed"], dt=float(cfg["mission"]["Ts"]), step=c["step"],
                            found_radius=c["found_radius"],
                            rates=_rate_grid(c["rates"], "infotaxis.rates"), name="infotaxis")


#: The ``ste`` section of a problem1 study: Bayesian STE on the analytic plume
#: (:mod:`optsample.planning.ste_plume`); defaults argued from Problem 1's scales and a-priori
#: values, never from the truth.
PROBLEM1_STE = {
    "speed": Field(1.0, gt=0.0, unit="m/s", doc="as infotaxis and the sweep"),
    "step": Field(4.0, gt=0.0, unit="m", doc="one move: one source cell"),
    "cell_spacing": Field(4.0, gt=0.0, unit="m",
                          doc="candidate sources at the region's 4 m cells' centres (1600), as "
                              "infotaxis's belief; the plume is seen 15-30 m from its centre"),
    "t0_step": Field(20.0, gt=0.0, unit="s",
                     doc="release times every 20 s over the a-priori window (the fit's global "
                         "start: fit.global_start.t0_min/max, else the mission's span)"),
    "amounts": Field([0.1, 10.0, 13], length=3, items=Field(0.0, gt=0.0),
                     expect="[lowest, highest, count] factors of plume.prior.C0 (log-spaced)",
                     doc="C0 over two decades around its a-priori value, 1.47x apart"),
    "rel_error": Field(0.3, ge=0.0, doc="model error: the dispersion fixed at its a-priori value "
                                        "and the t0 (20 s) and C0 (+-20 %) grids"),
    "n_draws": Field(256, ge=2, doc="posterior draws for the information gain"),
    "commit_std": Field(3.0, gt=0.0, unit="m",
                        doc="go to the estimate once the position's posterior std is below 3 m "
                            "(the 6 m formation's half-side)"),
    "margin": Field(10.0, ge=0.0, unit="m", doc="moves keep the centre this far inside the "
                                                "region (as the sweep's margin)"),
}


def problem1_ste(cfg: dict, rng=None):
    """The Bayesian STE for Problem 1 (:class:`~optsample.planning.ste_plume.PlumeSTEPlanner`),
    from what the robots know: the study's model form and normalisation, the region, the
    a-priori dispersion and amount (``plume.prior``), the a-priori release-time window
    (:func:`optsample.experiments.problem1.t0_window`), the sensor's data sheet; the ``ste``
    section's settings. ``rng``: the Monte-Carlo draws' generator (default: from the study's
    ``seed``). Never reads ``plume.truth``."""
    from optsample.experiments.problem1 import t0_window
    from optsample.experiments.sensing import realistic_problem1
    from optsample.planning.ste_plume import PlumeSTEPlanner

    c = cfg["ste"]
    prior = cfg["plume"]["prior"]
    cells = _problem1_region(cfg).rasterise(float(c["cell_spacing"]))
    source_xy = cells.cell_to_world(np.argwhere(cells.free))
    lo, hi = t0_window(cfg)
    n_t0 = int(np.floor((hi - lo) / float(c["t0_step"]) + 1e-9)) + 1
    t0 = lo + float(c["t0_step"]) * np.arange(n_t0)
    amounts = float(prior["C0"]) * _rate_grid(c["amounts"], "ste.amounts")
    sheet = _sheet(cfg, realistic_problem1)
    size = sheet["outlier_size"]
    rng = np.random.default_rng([int(cfg["seed"]), 5]) if rng is None else rng
    return PlumeSTEPlanner(_problem1_no_fly(cfg, 0.5 * float(c["cell_spacing"]), c["margin"]),
                           source_xy, t0, amounts,
                           [prior["Dxx"], prior["Dyy"], prior["Dxy"]], sheet["noise_std"],
                           speed=c["speed"], dt=float(cfg["mission"]["Ts"]), rng=rng,
                           normalisation=cfg["plume"]["normalisation"],
                           advect=cfg["plume"]["model"] == "advection-diffusion-2d",
                           step=c["step"], rel_error=c["rel_error"],
                           detection_limit=sheet["detection_limit"],
                           outlier_prob=sheet["outlier_rate"],
                           outlier_density=1.0 / (2.0 * size) if size > 0 else 1.0,
                           n_draws=int(c["n_draws"]), commit_std=c["commit_std"], name="ste")


def seek_metrics(centre, t, source, radius: float, speed: float) -> dict:
    """Source-seeking numbers of a path: ``centre`` (m+1, 2) m at times ``t`` (m+1,) s, the
    true ``source`` (2,) m (for reporting only), the success ``radius`` m and the strategies'
    speed m/s: ``reached`` (ever within the radius), ``time_to_source_s`` (first time within),
    ``time_over_straight`` (that time over the straight-line travel time from the start to the
    radius), ``final_distance_m``."""
    c = np.asarray(centre, dtype=float)
    d = np.hypot(*(c - np.asarray(source, dtype=float)[None, :]).T)
    inside = np.flatnonzero(d <= radius)
    tt = float(t[inside[0]] - t[0]) if len(inside) else None
    straight = max(float(d[0]) - radius, 0.0) / speed
    return {"reached": bool(len(inside)), "time_to_source_s": tt,
            "time_over_straight": (tt / straight if tt is not None and straight > 0 else None),
            "final_distance_m": float(d[-1])}


def baseline_defaults() -> dict:
    """The baselines' settings (:data:`SETTINGS_SCHEMA`'s defaults)."""
    return defaults_of(SETTINGS_SCHEMA)


def _rate_grid(value, name: str) -> np.ndarray:
    lo, hi, n = value
    if not (float(hi) >= float(lo) > 0 and float(n) == int(n) and int(n) >= 1):
        raise ConfigError(f"{name} must be {_GRID} with 0 < lowest <= highest and an integer "
                          f"count >= 1, got {value!r}")
    return np.geomspace(float(lo), float(hi), int(n))


def realistic_sensor(noise_std: float = 0.01) -> dict:
    """A MOX-like sensor for the rooms (release concentration = 1): the given noise, a detection
    limit of 5 noise stds reported as zero, a 10 s lag (MOX sensors respond in seconds to tens of
    seconds), 1 % gross outliers of 0.5 (half the release concentration), 5 % dropouts."""
    return {"noise_std": noise_std, "detection_limit": 5.0 * noise_std, "below_limit": "zero",
            "lag_tau": 10.0, "outlier_rate": 0.01, "outlier_size": 0.5, "dropout_rate": 0.05}


def robot_room(room_cfg: dict) -> dict:
    """What the robots know of the room: the resolved ``room`` section with every mark of the
    source removed. The inlets keep their segment and speed but lose their ``concentration`` and
    their names (renamed ``inlet0``, ``inlet1``, ... in order of position, so neither a name nor
    the study's order tells the contaminated one); the outlets are renamed likewise; the room's
    own name is dropped. Two studies that differ only in which inlet is contaminated give the
    same result."""
    from optsample.world import rooms

    cfg = rooms.resolve_room(room_cfg)

    def key(o):
        return (tuple(map(float, o["p0"])), tuple(map(float, o["p1"])))

    inlets = [{"name": f"inlet{k}", "p0": [float(v) for v in i["p0"]],
               "p1": [float(v) for v in i["p1"]], "speed": float(i["speed"])}
              for k, i in enumerate(sorted(cfg["inlets"], key=key))]
    outlets = [{"name": f"outlet{k}", "p0": [float(v) for v in o["p0"]],
                "p1": [float(v) for v in o["p1"]], "pressure": float(o["pressure"])}
               for k, o in enumerate(sorted(cfg["outlets"], key=key))]
    keep = ("width", "height", "spacing", "walls", "viscosity", "diffusivity", "scheme")
    return {**{k: copy.deepcopy(cfg[k]) for k in keep}, "inlets": inlets, "outlets": outlets}


def residence_time(room: dict) -> float:
    """The room's mean residence time (s): its free area over the inlets' total inflow (speed
    times width, m^2/s), from the robots' room (:func:`robot_room`): how long the air, and a
    contaminant particle with it, stays in the room on average."""
    from optsample.world.rooms import room_geometry

    _, grid = room_geometry(room)
    area = float(grid.free.sum()) * float(grid.spacing) ** 2
    inflow = sum(float(i["speed"]) * float(np.hypot(*np.subtract(i["p1"], i["p0"])))
                 for i in room["inlets"])
    return area / inflow


@lru_cache(maxsize=4)
def _robot_flow(room_json: str):
    from optsample.world import rooms
    from optsample.world.flow import solve_flow

    cfg = json.loads(room_json)
    region, grid = rooms.room_geometry(cfg)
    problem = rooms.flow_problem(cfg, grid)
    return cfg, region, grid, problem, solve_flow(problem)


def robot_flow(room_cfg: dict):
    """``(robots' room cfg, Region, grid, FlowProblem, FlowSolution)``: the flow the robots
    compute from :func:`robot_room` (the room's geometry and inlet speeds; the same solver as the
    truth; no concentration field, no inlet's concentration or name)."""
    return _robot_flow(json.dumps(robot_room(room_cfg), sort_keys=True))


def build_infotaxis(cfg: dict, cells, no_fly, Ts: float, noise_std: float,
                    detection_limit: float | None = None):
    """An :class:`~optsample.planning.infotaxis.InfotaxisPlanner` for a room: belief over the
    free cells of ``cells`` (the walls rasterised at ``cell_spacing``)."""
    from optsample.planning.infotaxis import HitModel, InfotaxisPlanner

    c = cfg["infotaxis"]
    hits = HitModel(rate=c["rate"], diffusivity=c["diffusivity"], lifetime=c["lifetime"],
                    sensor_radius=c["sensor_radius"])
    threshold = float(c["threshold_sigma"]) * noise_std
    if detection_limit is not None:
        threshold = max(threshold, float(detection_limit))
    rates = None if c.get("rates") is None else _rate_grid(c["rates"], "infotaxis.rates")
    return InfotaxisPlanner(cells, no_fly, hits, threshold=threshold,
                            speed=c["speed"], dt=Ts, step=c["step"], found_radius=c["found_radius"],
                            rates=rates, name="infotaxis")


def build_ste(cfg: dict, room_cfg: dict, no_fly, Ts: float, noise_std: float, t_max: float, rng,
              detection_limit: float | None = None, outlier_prob: float = 0.0):
    """A :class:`~optsample.planning.ste.FlowSTEPlanner` on the robots' computed flow: candidates
    every fluid cell (point sources) and every inlet (release concentration)."""
    from optsample.planning.ste import FlowSTEPlanner
    from optsample.world.adjoint import TransientSourceReceptor, inflow_source
    from optsample.world.flow import boundary_segment

    s = cfg["ste"]
    rcfg, _, grid, problem, flow = robot_flow(room_cfg)
    K = float(rcfg["diffusivity"])
    openings = {i.name: inflow_source(problem, flow, K, {i.name: 1.0}) for i in problem.inlets}
    centres = {}
    for k, inlet in enumerate(problem.inlets):
        # the centre of the opening's first fluid cells (its source acts there)
        side, idx = boundary_segment(grid, inlet.p0, inlet.p1, f"inlets[{k}]")
        mid = int(np.median(idx))
        ny, nx = grid.shape
        cell = {"left": (mid, 0), "right": (mid, nx - 1), "bottom": (0, mid), "top": (ny - 1, mid)}[side]
        centres[inlet.name] = grid.cell_to_world(np.array(cell))[0]
    tsr = TransientSourceReceptor(grid, flow.u, flow.v, K, snapshot_dt=float(s["snapshot_dt"]),
                                  t_max=float(t_max), openings=openings,
                                  prefetch=int(s["prefetch"]))
    rc = _rate_grid(s["rates_cells"], "ste.rates_cells")
    ro = _rate_grid(s["rates_openings"], "ste.rates_openings")
    if len(rc) != len(ro):
        raise ConfigError(f"ste.rates_cells and ste.rates_openings must have as many rates, got "
                          f"{len(rc)} and {len(ro)}")
    rates = np.vstack([np.broadcast_to(rc, (tsr.cells.size, len(rc))),
                       np.broadcast_to(ro, (len(openings), len(ro)))])
    return FlowSTEPlanner(no_fly, tsr, tsr.source_xy(centres), rates, noise_std, speed=s["speed"],
                          dt=Ts, rng=rng, step=s["step"], rel_error=s["rel_error"],
                          detection_limit=detection_limit, outlier_prob=outlier_prob,
                          n_draws=int(s["n_draws"]),
                          commit_std=s["commit_std"], name="ste")


def _sheet(cfg: dict, realistic=None) -> dict:
    """A study's sensor as its data sheet gives it to the robots: ``noise_std``,
    ``detection_limit`` (None when there is none), ``outlier_rate`` and ``outlier_size``, from
    the ``sensor`` section where the study has one (its preset, ``realistic(noise_std)`` for
    ``preset: realistic``, default :func:`realistic_sensor`, and overrides), else the Gaussian
    ``measurement.noise_std``."""
    noise = float(cfg["measurement"]["noise_std"])
    plain = {"noise_std": noise, "detection_limit": None, "outlier_rate": 0.0, "outlier_size": 0.0}
    if not isinstance(cfg.get("sensor"), dict):
        return plain
    from optsample.experiments import sensing

    s = sensing.sensor_settings(cfg, realistic or realistic_sensor)
    if s is None:
        return plain
    limit = s.get("detection_limit")
    limit = float(limit) if limit is not None and np.isfinite(float(limit)) else None
    return {"noise_std": float(s.get("noise_std", noise)), "detection_limit": limit,
            "outlier_rate": float(s.get("outlier_rate") or 0.0),
            "outlier_size": float(s.get("outlier_size") or 0.0)}


def _datasheet(cfg: dict) -> tuple[float, float | None, float]:
    """``(noise_std, detection_limit or None, outlier_rate)`` of a problem2 study's sensor
    (:func:`_sheet`)."""
    s = _sheet(cfg)
    return s["noise_std"], s["detection_limit"], s["outlier_rate"]


def study_planner(cfg: dict, strategy: str, no_fly, rng, *, baselines: dict | None = None,
                  noise_std: float | None = None, detection_limit: float | None = None,
                  outlier_prob: float = 0.0):
    """The ``"infotaxis"`` or ``"ste"`` planner of a problem2 study ``cfg``, built only from what
    the robots know: the room's geometry and inlet speeds (:func:`robot_room`), the no-fly grid,
    the mission's timing, the sensor's noise level, detection limit and outlier rate (its data
    sheet; ``noise_std`` None: the study's ``measurement.noise_std``), and the settings
    ``baselines`` (default: the study's ``infotaxis`` and ``ste`` sections where it has them,
    else :func:`baseline_defaults`)."""
    from optsample.experiments import problem2 as p2
    from optsample.world.rooms import room_geometry

    b = copy.deepcopy(baselines) if baselines is not None else baseline_defaults()
    if baselines is None:
        for k in BASELINES:
            if isinstance(cfg.get(k), dict):
                b[k].update(copy.deepcopy(cfg[k]))
    if noise_std is None:
        noise_std, limit, p_out = _datasheet(cfg)
        detection_limit = limit if detection_limit is None else detection_limit
        outlier_prob = outlier_prob or p_out
    noise = float(noise_std)
    Ts = float(cfg["mission"]["Ts"])
    if strategy == "infotaxis":
        room = robot_room(cfg["room"])
        region, _ = room_geometry(room)
        cells = region.rasterise(float(b["infotaxis"]["cell_spacing"]))
        if b["infotaxis"]["lifetime"] is None:
            b["infotaxis"]["lifetime"] = residence_time(room)
        return build_infotaxis(b, cells, no_fly, Ts, noise, detection_limit=detection_limit)
    if strategy == "ste":
        return build_ste(b, cfg["room"], no_fly, Ts, noise, p2.mission_end(cfg) + Ts, rng,
                         detection_limit=detection_limit, outlier_prob=outlier_prob)
    raise ConfigError(f"strategy must be one of {list(BASELINES)}, got {strategy!r}")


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
        if "sensor" not in p2.SCHEMA:
            raise ConfigError("the realistic sensor for fitting strategies needs problem2's "
                              "'sensor' section (not in this version)")
        # the study's realistic preset: realistic_sensor at the study's noise (problem2's)
        c["sensor"] = {**c.get("sensor", {}), "preset": "realistic"}
    r = p2.run_one({"cfg": c, "strategy": strategy, "start": start, "start_index": start_index,
                    "seed": seed, "out": None})
    r.pop("_path", None)
    r.setdefault("estimate_error_m", None)
    return r


def baseline_rows(study: str, strategies, start_indices, sensors=("gaussian", "realistic"), *,
                  seeds=(0,), quick: bool = True, done=()):
    """Yield :func:`table_run` records (with ``room``, ``sensor``, ``start_index``) for a bundled
    problem2 study, each sensor, strategy, start (by index into the study's full start list) and
    noise seed (``study``: a bundled study's name, or ``(name, cfg, starts)``). ``quick``: the
    study's --quick mission length and start time. ``done``: keys
    ``(room, sensor, strategy, start_index, seed)`` to skip (a resumed run)."""
    from optsample.study import load_study

    if isinstance(study, tuple):  # (name, quick cfg, full start list), loaded once by main
        study, cfg, starts = study
    else:
        cfg = load_study(study, quick=quick).config
        starts = load_study(study).config["starts"]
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


def problem1_rows(strategies=PROBLEM1_TABLE_STRATEGIES, start_indices=(0, 1, 2), seeds=(0, 1, 2), *,
                  study: str = "problem1_table72", quick: bool = True, overrides=(), done=()):
    """Yield Problem 1 run records (:func:`optsample.experiments.problem1.run_one`, with
    ``start_index``) of each strategy, start (by index into the study's full start list) and
    noise seed (the study's ``seed`` plus it), the study's --quick mission (500 steps) unless
    ``quick`` is False. ``done``: keys ``("problem1", strategy, start_index, seed)`` to skip."""
    from optsample.experiments import problem1
    from optsample.study import load_study

    cfg = load_study(study, list(overrides), quick=quick).config
    starts = load_study(study, list(overrides)).config["starts"]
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
        lo, hi = _wilson(k, n)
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


def _main_problem1(a) -> None:
    rows = _read_rows(a.out)
    if not a.table:
        done = {problem1_key(r) for r in rows}
        with open(a.out, "a") as f:
            for r in problem1_rows(a.strategies or PROBLEM1_TABLE_STRATEGIES, a.starts, a.seeds,
                                   quick=not a.full, done=done):
                f.write(json.dumps(r, default=float) + "\n")
                f.flush()
                rows.append(r)
                print(f"problem1 {r['strategy']} start {r['start_index']} seed {r['noise_seed']}: "
                      f"{'reached' if r['seek']['reached'] else 'not reached'}, final distance "
                      f"{r['seek']['final_distance_m']:.1f} m, {r['wall_time_s']:.0f} s", flush=True)
    print(problem1_table(rows))


def main(argv=None) -> None:
    """``python -m optsample.experiments.baselines``: run the table's missions, appending one
    JSON line per mission to ``--out`` (resumable: missions already there are skipped), or print
    the table of an existing file with ``--table``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m optsample.experiments.baselines")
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
        _main_problem1(a)
        return
    a.strategies = a.strategies or list(TABLE_STRATEGIES)
    a.starts = a.starts or [0, 1, 2, 3]
    rows = _read_rows(a.out)
    if a.table:
        print(summary_table(rows))
        return
    from optsample.study import load_study

    done = {row_key(r) for r in rows}
    # the studies are read once, before any mission
    loaded = {s: (s, load_study(s, quick=True).config, load_study(s).config["starts"])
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


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * float(np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))) / d
    return max(0.0, c - h), min(1.0, c + h)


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
        lo, hi = _wilson(k, n)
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

if __name__ == "__main__":  # pragma: no cover
    main()
