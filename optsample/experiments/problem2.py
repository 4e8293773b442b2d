"""Problem 2 (thesis Secs. 6.2, 7.2): find the contaminated inlet of a ventilated walled room.

Strategies, each named ``<variant>-<model>`` or a baseline:

* ``estimation-<model>``: after each fit the formation goes to the estimated source along A*
  paths, whatever the fit's quality (Fig. 7.5a);
* ``switching-<model>``: the same while the latest fit is *trusted*, anemotaxis otherwise
  (Fig. 7.5b); see "The switch" below;
* ``anemotaxis``: upwind only; ``chemotaxis``: gradient climbing on the formation's samples;
  ``infotaxis`` and ``ste`` (Bayesian source-term estimation on the robots' own computation of
  the room's flow): the field's baselines, :mod:`optsample.experiments.baselines`.

``<model>`` is a key of the ``models`` section (the study files use ``diffusion``, ``advection``,
``continuous``, ``surrogate``: (3.7) with V = 0, (3.7) with the measured wind, (6.7), and the
Chapter 8 surrogate of an inlet jet, :mod:`optsample.models.surrogate`).

The switch
----------
``switch.rule`` decides when a switching strategy seeks its estimate. The default,
``"localised"``, uses only what the robots have: the latest accepted fit's own Cramer-Rao bound
and residuals, and the noise level they were given (:class:`optsample.estimation.trust.TrustRule`):
seek while the CRLB std of ``x0`` and of ``y0`` is below ``switch.length_m`` (null: the
formation's size, the largest distance between two agents) *and* the weighted residuals pass a
chi-square test at level ``switch.alpha``; anemotaxis otherwise. The test allows for the local
model's error: each residual's variance is ``noise_std^2 + (kappa C)^2``, ``C`` the fit's
prediction at the sample and ``kappa = switch.model_error`` a relative model error
(:func:`optsample.estimation.trust.model_error_chi2`; 0 is the test against the stated noise
alone). ``kappa = 0.2`` was calibrated on room 1 only and is the same in every room
(``docs/problem2.md``, "The model error"). The same rule, re-evaluated at every fit, switches
back: a fit that fails it (or a mission with no accepted fit yet) returns the formation to
anemotaxis. One setting serves every room.

A model on the room's wall (the surrogate with ``options.boundary: room``, parameters ``s, q0,
background``) has no ``x0, y0`` of its own: :class:`SourceMap` gives the seekers and the rule the
wall's point ``B(s)`` and its CRLB by the delta method, and :class:`WallSearchEstimator` starts
every fit from a search along the wall (``models.<model>.wall_search_m``); ``docs/problem2.md``.

``"thesis-calibrated"`` keeps the earlier reproduction's rule, seek while ``log det FIM >=
models.<model>.j_min``. Those thresholds were calibrated on the true source (the J at which the
anemotaxis path first came within ``success.radius_m`` of the field's maximum), so the option is
for reproducing those numbers only; no bundled study uses it.

Outcomes over runs are reported as rates with 95 % Wilson score intervals
(:func:`wilson_interval`), with the median time to source and the median path length over the A*
length from the start (runs that reached the source).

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

import numpy as np

from optsample.config import Field, Renamed, defaults_of, validate_config
from optsample.errors import ConfigError
from optsample.estimation.windowed import WallSearchEstimator, WindowedEstimator
from optsample.experiments import sensing
from optsample.experiments.baselines import SETTINGS_SCHEMA as _BASELINE_SETTINGS
from optsample.experiments.common import controller, mission_end, realistic_sensor, wilson_interval
from optsample.models.source_map import SourceMap
from optsample.planning.trust_seek import MappedSeeker, TrustSeeker

__all__ = ["SCHEMA", "CHECKS", "defaults", "validate", "quick", "run", "summary", "BASELINES", "VARIANTS",
           "SWITCH_RULES", "run_one", "room_truth", "RoomTruth", "WindowedEstimator", "TrustSeeker",
           "WallSearchEstimator", "SourceMap", "MappedSeeker", "model_options",
           "mission_metrics", "wilson_interval", "formation_size"]

BASELINES = ("anemotaxis", "chemotaxis", "infotaxis", "ste")
VARIANTS = ("estimation", "switching")
#: ``switch.rule`` values (module notes, "The switch").
SWITCH_RULES = ("localised", "thesis-calibrated")


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------
def _prior(values: dict) -> dict:
    """A model's a-priori parameters as fields (the model checks their meaning: check_theta)."""
    return {k: Field(float(v), doc=f"a-priori {k} (the first estimate)") for k, v in values.items()}


_IMPULSE_PRIOR = {"Dxx": 0.1, "Dyy": 0.1, "Dxy": 0.0, "C0": 1.0e4, "x0": 50.0, "y0": 50.0, "t0": 0.0}


def _model(name: str, wind: str, window_s: float, prior: dict, what: str) -> dict:
    return {
        "name": Field(name, doc=f"{what}: a key of optsample.models.MODELS"),
        "options": Field({}, doc="keyword arguments of the model (free-form, checked by the model)"),
        "wind": Field(wind, choices=("zero", "measured"),
                      doc="the model's wind: zero, or measured at the agents (mean over the step)"),
        "j_min": Field(0.0, doc="only with switch.rule 'thesis-calibrated': seek while log det FIM "
                                "(scaled) >= j_min (no bundled study uses it: the old values were "
                                "calibrated on the true source)"),
        "window_s": Field(window_s, ge=0.0, unit="s", expect=">= 0 s (0: every sample)",
                          doc="fit only the samples of the last window_s seconds (0: every "
                              "sample, as (6.1))"),
        "wall_search_m": Field(0.0, ge=0.0, unit="m", expect=">= 0 m (0: off)",
                               doc="only for a model on the room's wall (options.boundary): start "
                                   "every fit from the best of a search along the wall at this "
                                   "step (0: warm start only)"),
        "prior": _prior(prior),
    }


def _surrogate_section() -> dict:
    """The Chapter 8 surrogate on the room's wall: ``(s, q0, background)``, every fit started
    from a search along the wall (module notes of :mod:`optsample.models.surrogate`)."""
    sec = _model("surrogate", "zero", 0.0, {"s": 0.0, "q0": 128.0, "background": 0.0},
                 "the Chapter 8 surrogate of an inlet jet (8.1)-(8.14)")
    sec["options"] = Field({"boundary": "room"},
                           doc="keyword arguments of the model; boundary 'room': the inlet lies "
                               "on the room's outer wall (the rectangle of its extent)")
    sec["wall_search_m"] = Field(4.0, ge=0.0, unit="m", expect=">= 0 m (0: off)",
                                 doc="start every fit from the best of a search along the wall "
                                     "at this step (one flow cell; 0: warm start only)")
    return sec


#: The problem2 schema. Its defaults are a small generic room's (the unit tests' stand-in); the
#: bundled studies set every value with its reason.
SCHEMA = {
    "seed": Field(0, ge=0, doc="base of every run's noise seed"),
    "room": Field({}, doc="the room, handed unchanged to optsample.world.rooms (which checks it)"),
    "formation": {
        "shape": Field("square", choices=("square", "triangle", "line"),
                       doc="four agents on a square see a plane's gradient and a plume's curvature"),
        "size": Field(3.0, gt=0.0, unit="m", doc="side of the formation"),
    },
    "controller": {
        "gamma": Field(1.0, gt=0.0, unit="1/s", doc="(4.1) consensus gain"),
        "alpha": Field(0.5, gt=0.0, unit="1/s", doc="(4.8) tracking gain"),
        "k": Field(0.2, gt=0.0, unit="1/s", doc="(4.8) coupling gain"),
        "d": Field(1.0, gt=0.0, unit="m", doc="(5.2) sensor offset ahead of the axle"),
        "v_max": Field(2.0, gt=0.0, unit="m/s", doc="unicycle speed limit"),
        "omega_max": Field(1.0, gt=0.0, unit="rad/s", doc="turn-rate limit"),
    },
    "no_fly": {
        "margin_m": Field(8.0, gt=0.0, unit="m", doc="walls inflated by this for the centre's paths"),
        "grid_spacing_m": Field(2.0, ge=0.0, unit="m", expect=">= 0 m (0: the field's grid)",
                                doc="A* planning grid spacing (0: the field's own grid)"),
    },
    "measurement": {"noise_std": Field(0.01, gt=0.0, doc="measurement noise std, concentration "
                                                         "units")},
    "sensor": sensing.sensor_schema("realistic: the rooms' MOX-like sensor (baselines."
                                    "realistic_sensor: a 5-std limit as zero, 10 s lag, 1 % "
                                    "outliers of 0.5, 5 % dropouts)"),
    "mission": {
        "Ts": Field(1.0, gt=0.0, unit="s", doc="sampling time"),
        "dt": Renamed("mission.Ts"),
        "steps": Field(600, ge=1, doc="samples per agent"),
        "t_start": Field(60.0, ge=0.0, unit="s", doc="first sample, after the release began"),
    },
    "fit": {
        "every": Field(10, ge=1, doc="estimator period p: a fit every 10 samples per agent"),
        "min_samples": Field(40, ge=1, doc="samples before the first fit"),
        "trust_rel_std": Field(0.1, gt=0.0, doc="the mission's trust flag (every CRLB std below "
                                                "this share of the parameter's scale)"),
        "method": Field("gauss-newton", choices=("gauss-newton", "levenberg-marquardt", "ipopt"),
                        doc="local NLS warm-started from the last estimate, as (6.1)"),
        "max_iter": Field(50, ge=1, doc="iterations per fit; a fit not converged counts as failed"),
        "global_every": Field(5, ge=1, doc="(with global_start.enabled) the search at every 5th "
                                           "untrusted fit"),
        "global_start": {
            "enabled": Field(False, doc="not in the thesis: a coarse search over the room and "
                                        "t0 while untrusted (off: the thesis's warm starts only)"),
            "n_xy": Field(21, ge=2, doc="grid points per axis over the room"),
            "n_t0": Field(7, ge=2, doc="release-time grid points"),
            "refine": Field(2, ge=0, doc="refinement rounds of the search"),
            "t0_min": Field(-1200.0, unit="s", doc="earliest release time searched"),
            "t0_max": Field(1200.0, unit="s", doc="latest release time searched"),
        },
        "t0_range": Renamed("fit.global_start.t0_min"),
        **sensing.fit_loss_fields(),
    },
    "models": {
        "diffusion": _model("diffusion-2d", "zero", 0.0, _IMPULSE_PRIOR, "(3.7) with V = 0"),
        "advection": _model("advection-diffusion-2d", "measured", 0.0, _IMPULSE_PRIOR,
                            "(3.7) with the measured wind"),
        "continuous": _model("continuous-source", "zero", 0.0,
                             {"K": 0.1, "q0": 1.0, "x0": 50.0, "y0": 50.0, "t0": 0.0},
                             "(6.7), a continuous source"),
        "local": _model("diffusion-2d", "zero", 60.0, _IMPULSE_PRIOR,
                        "(3.7), V = 0, fitted to the last window_s of samples"),
        "surrogate": _surrogate_section(),
    },
    "switch": {
        "rule": Field("localised", choices=SWITCH_RULES,
                      doc="'localised': seek while the fit's CRLB localises the source and its "
                          "residuals pass a chi-square test (module notes); 'thesis-calibrated': "
                          "log det FIM >= models.<model>.j_min (reproduction only)"),
        "length_m": Field(None, type=float, gt=0.0, unit="m", nullable=True,
                          doc="bound on the CRLB std of x0 and y0 (null: the formation's size)"),
        "alpha": Field(1.0e-3, gt=0.0, lt=1.0,
                       doc="level of the chi-square test of the residuals (the chance of "
                           "rejecting a fit that matches the data to the stated noise)"),
        "model_error": Field(0.2, ge=0.0,
                             doc="relative model error kappa of the residual test: residual "
                                 "variance noise_std^2 + (kappa C)^2, C the fit's prediction "
                                 "(0: the stated noise alone); 0.2 calibrated on room 1 only "
                                 "(docs/problem2.md, 'The model error')"),
    },
    "strategies": Field(["estimation-diffusion", "switching-diffusion", "anemotaxis", "chemotaxis"],
                        min_length=1, items=Field("", type=str), expect="strategy names",
                        doc="'<variant>-<model>' (variant estimation or switching) or a baseline "
                            "(anemotaxis, chemotaxis, infotaxis, ste)"),
    "seek": {
        "speed": Field(1.0, gt=0.0, unit="m/s", doc="reference top speed"),
        "tau": Field(4.0, gt=0.0, unit="s", doc="low-pass time constant of the reference (6.9)"),
        "advance_radius": Field(0.5, gt=0.0, unit="m", doc="corner cut at each waypoint"),
        "arrive_radius": Field(1.0, gt=0.0, unit="m", doc="hold at the target within this"),
    },
    "anemotaxis": {
        "speed": Field(1.0, gt=0.0, unit="m/s", doc="upwind speed"),
        "wind_floor": Field(0.02, ge=0.0, unit="m/s", doc="weaker wind gives no direction "
                                                           "(explore instead)"),
        "lookahead_m": Field(1.0, ge=0.0, unit="m", doc="turn before touching the no-fly edge"),
        "turn_step_deg": Field(15.0, gt=0.0, unit="deg", doc="resolution of the wall-sliding "
                                                              "search"),
        "max_turn_deg": Field(75.0, gt=0.0, unit="deg", doc="a wall that turns upwind by more "
                                                             "stops the formation"),
    },
    "chemotaxis": {
        "speed": Field(1.0, gt=0.0, unit="m/s", doc="gradient-climbing speed"),
        "window_s": Field(10.0, gt=0.0, unit="s", doc="samples of the last window_s enter the "
                                                       "local gradient"),
        "min_t_stat": Field(3.0, ge=0.0, doc="follow the gradient only this many standard errors "
                                             "from zero"),
    },
    # the field's baselines' settings (optsample.experiments.baselines)
    "infotaxis": _BASELINE_SETTINGS["infotaxis"],
    "ste": _BASELINE_SETTINGS["ste"],
    "starts": Field([[20.0, 20.0]], min_length=1, expect="[x, y] starts",
                    items=Field([0.0, 0.0], length=2, items=Field(0.0), expect="[x, y] in m"),
                    doc="virtual-centre starts, m (checked against the walls before any run)"),
    "seeds": Field(1, ge=1, doc="noise seeds per start (the studies use >= 10)"),
    "success": {"radius_m": Field(8.0, gt=0.0, unit="m", doc="success: the centre ends within "
                                                              "this of the field's maximum")},
    "figures": Field(True, doc="one path figure and one log det FIM figure per start and seed"),
}


def defaults() -> dict:
    """Every key of a problem2 study with its default (:data:`SCHEMA`'s)."""
    return defaults_of(SCHEMA)


def _strategy_parts(name: str, models: dict) -> tuple[str, str | None]:
    if name in BASELINES:
        return name, None
    variant, _, model = str(name).partition("-")
    if variant not in VARIANTS or model not in models:
        raise ConfigError(
            f"strategies entry {name!r} must be one of {list(BASELINES)} or '<variant>-<model>' with"
            f" variant in {list(VARIANTS)} and model in {sorted(models)}")
    return variant, model


def _check_seek(cfg: dict) -> None:
    """The reference's low-pass must outrun its corner cut: speed * tau > 2 advance_radius."""
    sk = cfg["seek"]
    if sk["speed"] * sk["tau"] <= 2 * sk["advance_radius"]:
        raise ConfigError(
            f"seek.speed * seek.tau must exceed 2 * seek.advance_radius, got "
            f"{sk['speed']} * {sk['tau']} <= 2 * {sk['advance_radius']}")


def _check_t0_range(cfg: dict) -> None:
    g = cfg["fit"]["global_start"]
    if not g["t0_max"] > g["t0_min"]:
        raise ConfigError(f"fit.global_start.t0_max must be > fit.global_start.t0_min, got "
                          f"{g['t0_min']}..{g['t0_max']}")


def _room_outline(cfg: dict, walls=None) -> tuple:
    """The room's outer wall as corners ``((x, y), ...)``, m, counter-clockwise: the rectangle of
    the planning grid's extent (what the robots are given), or before the room is built that of
    ``room.width`` x ``room.height`` from the origin (the rooms of :mod:`optsample.world.rooms`)."""
    if walls is not None:
        x0, x1, y0, y1 = (float(v) for v in walls.extent)
    else:
        room = cfg.get("room") or {}
        x0, y0 = 0.0, 0.0
        x1, y1 = float(room.get("width", 1.0)), float(room.get("height", 1.0))
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def _hashable(value):
    if isinstance(value, (list, tuple)):
        return tuple(_hashable(v) for v in value)
    return value


def model_options(cfg: dict, key: str, walls=None) -> dict:
    """The options of ``models.<key>`` for :func:`optsample.plume_model`: lists become tuples and
    ``boundary: room`` the room's outer wall (:func:`_room_outline`)."""
    opts = {k: _hashable(v) for k, v in dict(cfg["models"][key].get("options") or {}).items()}
    if opts.get("boundary") == "room":
        opts["boundary"] = _room_outline(cfg, walls)
    return opts


def _check_models(cfg: dict) -> None:
    """Each model exists with its options, its prior is valid for it, and a windowed fit does
    not use the measured wind."""
    from optsample.models import plume_model

    for key, m in cfg["models"].items():
        opts = model_options(cfg, key)
        model = plume_model(m["name"], **opts)
        model.check_theta(m["prior"], name=f"models.{key}.prior")
        if float(m.get("wall_search_m", 0.0)) > 0 and "boundary" not in opts:
            raise ConfigError(f"models.{key}.wall_search_m needs a model on the room's wall "
                              f"(options.boundary), got {m['wall_search_m']} with options "
                              f"{dict(m['options'] or {})}")
        if m["window_s"] > 0 and m["wind"] == "measured":
            raise ConfigError(f"models.{key}.window_s must be 0 with wind 'measured' (the mission"
                              f" fits a measured-wind model itself, on every sample), got "
                              f"{m['window_s']}")


def _check_strategies(cfg: dict) -> None:
    for s in cfg["strategies"]:
        _strategy_parts(s, cfg["models"])


#: Cross-field rules, run after the schema's own checks.
def _room_realistic(noise_std: float) -> dict:
    """The rooms' realistic sensor (one definition, :func:`optsample.experiments.common.realistic_sensor`)."""
    return realistic_sensor(noise_std)


CHECKS = (_check_seek, _check_t0_range, _check_models, _check_strategies,
          sensing.check_sensor(_room_realistic))


def validate(cfg: dict) -> None:
    """The schema's checks, then :data:`CHECKS`; ConfigError names the field, the value and what
    was expected."""
    validate_config(SCHEMA, cfg, CHECKS)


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
    # the region is kept with its raster: an id is unique only while its object lives (a region
    # collected and another made at the same address got the first one's raster)
    key = (id(region), spacing)
    hit = _RASTERS.get(key)
    if hit is None or hit[0] is not region:
        _RASTERS[key] = hit = (region, region.rasterise(spacing))
    return hit[1]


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
    variant, key = _strategy_parts(strategy, cfg["models"])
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


def run_one(task: dict) -> dict:
    """One mission: ``task`` holds ``cfg``, ``strategy``, ``start`` (2,), ``start_index``, ``seed``
    and ``out`` (a folder for the .npz log, or None). Returns the run's metrics and its path."""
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
    mkey = key if key is not None else sorted(cfg["models"])[0]
    mcfg = cfg["models"][mkey]
    model = plume_model(mcfg["name"], **model_options(cfg, mkey, walls))
    noise = float(cfg["measurement"]["noise_std"])
    sensor = sensing.sensor_model(cfg, _room_realistic)  # None: Gaussian noise at noise_std
    f = cfg["fit"]
    if key is None:  # baselines never fit
        policy, estimator, wind = FitPolicy(every=10**9), None, None
    else:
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
        # the new wind (window_s is 0 there, checked by validate)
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
                                 and cfg["switch"]["rule"] == "thesis-calibrated" else None)
                    plot_logdet_runs([r["_path"] for r in fitted],
                                     [r["strategy"] for r in fitted], j, ax=ax)
                    ax.set_title(f"start {i} {cfg['starts'][i]}: log det FIM, switches x")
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
        times = [r["time_to_source_s"] for r in sel if r["time_to_source_s"] is not None]
        k = int(sum(bool(r["success"]) for r in sel))
        k_reached = int(sum(bool(r["reached"]) for r in sel))
        by_strategy[s] = {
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
    return {"room": truth.name, "field_maximum": field_maximum(truth, cfg).tolist(),
            "success_radius_m": float(cfg["success"]["radius_m"]), "runs": runs,
            "by_strategy": by_strategy, "figures": figures}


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
