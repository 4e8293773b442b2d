"""The problem2 study's configuration: its schema, the cross-field checks, the --quick form and
the strategies' names (``docs/experiments.md``, "Problem 2"); :mod:`optsample.experiments.problem2`
runs the study and re-exports these names.
"""

from __future__ import annotations

import copy

from optsample.config import Field, Renamed
from optsample.errors import ConfigError
from optsample.experiments import sensing
from optsample.experiments.baselines import SETTINGS_SCHEMA as _BASELINE_SETTINGS
from optsample.experiments.common import realistic_sensor

__all__ = ["SCHEMA", "CHECKS", "quick", "BASELINES", "VARIANTS", "SWITCH_RULES",
           "model_options", "strategy_parts"]

BASELINES = ("anemotaxis", "chemotaxis", "infotaxis", "ste")
VARIANTS = ("estimation", "switching")
#: ``switch.rule`` values (docs/experiments.md, "Problem 2").
SWITCH_RULES = ("localised", "thesis-calibrated")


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


def strategy_parts(name: str, models: dict) -> tuple[str, str | None]:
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
        strategy_parts(s, cfg["models"])


#: Cross-field rules, run after the schema's own checks.
CHECKS = (_check_seek, _check_t0_range, _check_models, _check_strategies,
          sensing.check_sensor(realistic_sensor))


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
