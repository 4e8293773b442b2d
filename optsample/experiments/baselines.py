"""The field's baselines: infotaxis and Bayesian source-term estimation (STE) on the robots'
own computation of the room's flow (Problem 2), infotaxis over the open region (Problem 1).

The planners are built from what the robots are assumed to know (:func:`robot_room`; never the
truth's concentration field); :func:`study_planner` is what Problem 2 calls for ``"infotaxis"``
and ``"ste"``. Settings (:data:`SETTINGS_SCHEMA`, :data:`PROBLEM1_INFOTAXIS`) are argued in
docs/sensors-and-baselines.md; see also ``docs/experiments.md``, "The field's baselines".
"""

from __future__ import annotations

import copy
import json
from functools import lru_cache

import numpy as np

from optsample.config import Field, defaults_of
from optsample.errors import ConfigError
from optsample.experiments.common import (
    GRID,
    mission_end,
    rate_grid,
    realistic_sensor,
    region,
    seek_metrics,
    t0_window,
)

__all__ = ["BASELINES", "SETTINGS_SCHEMA", "baseline_defaults", "realistic_sensor", "robot_room",
           "robot_flow", "residence_time", "build_infotaxis", "study_planner", "build_ste",
           "PROBLEM1_INFOTAXIS", "problem1_infotaxis", "PROBLEM1_STE", "problem1_ste",
           "seek_metrics"]

BASELINES = ("infotaxis", "ste")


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
                       expect=GRID, doc="the emission is unknown: the belief is over (cell, "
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
                                expect=GRID, doc="release concentrations of an inlet, 4 decades"),
        "rates_cells": Field([0.01, 1000.0, 25], length=3, items=Field(0.0, gt=0.0), expect=GRID,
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
    "rates": Field([0.1, 1000.0, 9], length=3, items=Field(0.0, gt=0.0), expect=GRID,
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


def _problem1_no_fly(cfg: dict, spacing: float, margin: float):
    """Where the centre may go in Problem 1: the region on a grid of ``spacing`` m, less
    ``margin`` m along its sides."""
    from optsample.world.occupancy import OccupancyGrid

    r = cfg["region"]
    fine = region(cfg).rasterise(float(spacing))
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
    cells = region(cfg).rasterise(float(c["cell_spacing"]))
    no_fly = _problem1_no_fly(cfg, 0.5 * float(c["cell_spacing"]), c["margin"])
    hits = HitModel(rate=1.0, diffusivity=c["diffusivity"], lifetime=c["lifetime"],
                    sensor_radius=c["sensor_radius"])
    noise = float(cfg["measurement"]["noise_std"])
    return InfotaxisPlanner(cells, no_fly, hits, threshold=float(c["threshold_sigma"]) * noise,
                            speed=c["speed"], dt=float(cfg["mission"]["Ts"]), step=c["step"],
                            found_radius=c["found_radius"],
                            rates=rate_grid(c["rates"], "infotaxis.rates"), name="infotaxis")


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
    from optsample.experiments.sensing import realistic_problem1
    from optsample.planning.ste_plume import PlumeSTEPlanner

    c = cfg["ste"]
    prior = cfg["plume"]["prior"]
    cells = region(cfg).rasterise(float(c["cell_spacing"]))
    source_xy = cells.cell_to_world(np.argwhere(cells.free))
    lo, hi = t0_window(cfg)
    n_t0 = int(np.floor((hi - lo) / float(c["t0_step"]) + 1e-9)) + 1
    t0 = lo + float(c["t0_step"]) * np.arange(n_t0)
    amounts = float(prior["C0"]) * rate_grid(c["amounts"], "ste.amounts")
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


def baseline_defaults() -> dict:
    """The baselines' settings (:data:`SETTINGS_SCHEMA`'s defaults)."""
    return defaults_of(SETTINGS_SCHEMA)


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
    rates = None if c.get("rates") is None else rate_grid(c["rates"], "infotaxis.rates")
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
    rc = rate_grid(s["rates_cells"], "ste.rates_cells")
    ro = rate_grid(s["rates_openings"], "ste.rates_openings")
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
        return build_ste(b, cfg["room"], no_fly, Ts, noise, mission_end(cfg) + Ts, rng,
                         detection_limit=detection_limit, outlier_prob=outlier_prob)
    raise ConfigError(f"strategy must be one of {list(BASELINES)}, got {strategy!r}")


