"""The problem1 study's configuration: its schema (every key, its default with its reason, type
and range), the cross-field checks and the --quick form. :mod:`optsample.experiments.problem1`
runs the study; it re-exports these names.
"""

from __future__ import annotations

import copy

import numpy as np

from optsample.config import Field, Renamed
from optsample.errors import ConfigError
from optsample.experiments import sensing
from optsample.experiments.baselines import PROBLEM1_INFOTAXIS, PROBLEM1_STE
from optsample.experiments.common import formation as _formation
from optsample.experiments.common import rate_grid, t0_window
from optsample.experiments.common import region as _region

__all__ = ["PARAMS", "STRATEGIES", "SCHEMA", "CHECKS", "quick"]

PARAMS = ("Dxx", "Dyy", "Dxy", "C0", "x0", "y0", "t0")


STRATEGIES = ("greedy", "static", "lawnmower", "infotaxis", "ste")


def _theta_fields(values: dict, what: str) -> dict:
    """The seven parameters of (3.7) as fields: D's diagonal and C0 > 0, the rest finite."""
    units = {"Dxx": "m^2/s", "Dyy": "m^2/s", "Dxy": "m^2/s", "C0": "", "x0": "m", "y0": "m",
             "t0": "s"}
    out = {}
    for name in PARAMS:
        positive = {"gt": 0.0} if name in ("Dxx", "Dyy", "C0") else {}
        out[name] = Field(float(values[name]), unit=units[name], doc=f"{what} {name}", **positive)
    return out


_PAIR = Field([0.0, 0.0], length=2, items=Field(0.0), expect="a pair [x, y] of finite numbers")

#: The problem1 schema: every key, its default (the values of the Table 7.2 study, each with its
#: reason), its type and range. studies/problem1_table72.yaml sets nothing else.
SCHEMA = {
    "seed": Field(0, ge=0, doc="base of every run's noise seed (seed + i for the i-th MC seed)"),
    "plume": {
        "model": Field("advection-diffusion-2d", choices=("advection-diffusion-2d", "diffusion-2d"),
                       doc="the thesis's impulse-response model (3.7); the truth has the same form "
                           "(inverse crime, Sec. 7.1)"),
        "normalisation": Field("thesis", choices=("thesis", "physical"),
                               doc="(3.7) as printed: Table 7.1's C0 = 5e6 only makes sense with it"),
        "truth": _theta_fields({"Dxx": 0.07, "Dyy": 0.07, "Dxy": -0.01, "C0": 5.0e6, "x0": 80.0,
                                "y0": 80.0, "t0": 30.0}, "Table 7.1 true value of"),
        "prior": _theta_fields({"Dxx": 0.084, "Dyy": 0.084, "Dxy": -0.012, "C0": 6.0e6, "x0": 1.0,
                                "y0": 1.0, "t0": 36.0}, "Table 7.1 a-priori value of"),
        "wind": Field([0.0, 0.0], length=2, items=Field(0.0), unit="m/s",
                      expect="a pair [x, y] of finite numbers",
                      doc="m/s; the thesis gives no wind for Problem 1: pure diffusion, known zero"),
    },
    "region": {
        "x_min": Field(0.0, unit="m", doc="the thesis's figures span about 0-160 m"),
        "y_min": Field(0.0, unit="m", doc="as x_min"),
        "x_max": Field(160.0, unit="m", doc="as x_min"),
        "y_max": Field(160.0, unit="m", doc="as x_min"),
    },
    "starts": Field([[20.0, 20.0], [120.0, 20.0], [20.0, 120.0]], min_length=1, items=_PAIR,
                    expect="[x, y] pairs", doc="Table 7.2's three starts (virtual centre, m)"),
    "measurement": {
        "noise_std": Field(0.1, gt=0.0, doc="not in the thesis; 0.1 kg/m^3 is 0.2-1 % of the "
                                            "plume's peak over the mission"),
    },
    "sensor": sensing.sensor_schema("realistic: a 5-std detection limit, a 2 s lag, 1 % outliers "
                                    "of 50 stds, 5 % dropouts (sensing.realistic_problem1)"),
    "mission": {
        "steps": Field(1000, ge=1, doc="samples per agent (4000 in all): the sweep finds the plume "
                                       "by ~500 s, then >= 400 greedy steps"),
        "Ts": Field(1.0, gt=0.0, unit="s", doc="sampling time; not in the thesis; 1 m between "
                                                "samples at 1 m/s"),
        "dt": Renamed("mission.Ts"),
        "t_start": Field(0.0, ge=0.0, unit="s", doc="sampling starts at t = 0, 30 s before the "
                                                     "release (Table 7.1's t0 = 30 s)"),
        "substeps": Field(5, ge=1, doc="control period Ts/5 = 0.2 s: short beside 1/alpha = 1 s, "
                                       "so the held feedback does not oscillate"),
        "heading": Field(0.0, unit="rad", doc="the formation keeps its orientation (no "
                                              "re-arranging when the gradient turns)"),
        "dropouts": Field([], items=Field([0, 0.0], type=list, length=2,
                                          expect="a pair [agent index, time in s]"),
                          doc="agents that stop mid-mission, [agent, t_s] each (none in the thesis)"),
    },
    "formation": {
        "shape": Field("square", choices=("square", "triangle", "polygon", "line"),
                       doc="4 agents on a square: the simplest 2-D control volume (Fig. 4.1)"),
        "size": Field(6.0, gt=0.0, unit="m", doc="side: a fraction of the plume's 1/e radius "
                                                  "(~10-17 m over the mission)"),
        "n_agents": Field(4, ge=1, doc="used by the polygon and line shapes only; the square has 4"),
        "graph": Field("ring", choices=("ring", "complete", "chain", "star"),
                       doc="directed ring with agent 0 the leader: a spanning tree, each agent "
                           "hears one other"),
    },
    "controller": {
        "gamma": Field(1.0, gt=0.0, unit="1/s", doc="(4.1) consensus gain: estimates converge in "
                                                     "~1 s"),
        "alpha": Field(1.0, gt=0.0, unit="1/s", doc="(4.8) tracking gain"),
        "k": Field(0.5, gt=0.0, unit="1/s", doc="(4.8) coupling gain: formation errors shared, "
                                                 "half the tracking gain"),
        "d": Field(0.5, gt=0.0, unit="m", doc="(5.2) sensor offset ahead of the axle: keeps "
                                               "omega = u/d moderate"),
        "v_max": Field(2.0, gt=0.0, unit="m/s", doc="unicycle speed limit: twice the centre's "
                                                     "speed, headroom for corrections"),
        "omega_max": Field(3.0, gt=0.0, unit="rad/s", doc="turn-rate limit"),
    },
    "fit": {
        "every": Field(10, ge=1, doc="estimator period p (6.1): a fit every 10 samples per agent"),
        "method": Field("gauss-newton", choices=("gauss-newton", "levenberg-marquardt", "ipopt"),
                        doc="trust-region Gauss-Newton with the exact Jacobian (the thesis "
                            "suggests LM; same family)"),
        "min_samples": Field(8, ge=1, doc="more samples than the 7 parameters"),
        "detect_sigma": Field(5.0, ge=0.0, doc="no fit until a sample exceeds 5 noise stds: "
                                               "before that the data are noise"),
        "trust_rel_std": Field(0.1, gt=0.0, doc="rule relative-std only: trusted once every CRLB "
                                                "std < 10 % of the parameter's scale"),
        "trust": {
            "rule": Field("localised", choices=("localised", "relative-std"),
                          doc="hand-over rule (docs/robust.md): source localised to the formation's "
                              "size and a chi-square residual test; no plume numbers in it"),
            "length_m": Field(None, type=float, nullable=True, gt=0.0, unit="m",
                              doc="localised: bound on the x0, y0 CRLB std; null: the formation's "
                                  "size (largest distance between two agents)"),
            "alpha": Field(1.0e-3, gt=0.0, lt=1.0, doc="localised: level of the chi-square test "
                                                       "(a good fit fails it 1 time in 1000)"),
        },
        "global_every": Field(5, ge=1, doc="while untrusted, a global start at the first fit "
                                           "after detection and every 5th fit"),
        "warm_from_prior": Field(False, doc="before the first accepted fit, local fits from "
                                            "the a-priori values too (false: only from the "
                                            "global searches' starts, in their rounds; "
                                            "docs/performance.md)"),
        "every_trusted": Field(50, ge=1, nullable=True,
                               doc="once trusted, a fit every 50 samples per agent and after the "
                                   "last: the estimate then moves by a fraction of its CRLB std "
                                   "between fits, and the greedy step uses it only through the "
                                   "FIM (null: every fit.every throughout; docs/performance.md)"),
        "global_start": {
            "enabled": Field(True, doc="a global start over (x0, y0, t0) while the fit is not "
                                       "trusted (the thesis's warm starts alone miss the plume)"),
            "n_xy": Field(11, ge=2, doc="coarse grid over the region (16 m spacing), refined: "
                                        "~2 s per search"),
            "n_t0": Field(4, ge=2, doc="release-time grid points"),
            "refine": Field(3, ge=0, doc="refinement rounds of the search"),
            "t0_min": Field(None, type=float, nullable=True, unit="s",
                            doc="earliest release searched; null: the start of sampling "
                                "(mission.t_start)"),
            "t0_max": Field(None, type=float, nullable=True, unit="s",
                            doc="latest release searched; null: the end of the mission (the search "
                                "also cuts t0 at the first detection)"),
        },
        "global": Renamed("fit.global_start"),
        **sensing.fit_loss_fields(),
        **sensing.sensor_lag_field(),
    },
    "greedy": {
        "epsilon": Field(1.0, gt=0.0, doc="gain of (6.6), m/s per unit of dJ/dchi (1/m); "
                                          "|grad J| ~ 1/m near the plume, so ~ v_sat"),
        "v_sat": Field(1.0, gt=0.0, unit="m/s", doc="(6.6) saturation speed of the centre: half "
                                                     "the unicycles' v_max"),
        "regularisation": Field(1.0e-6, gt=0.0, doc="delta added to the scaled FIM so log det "
                                                    "stays finite before the plume is seen"),
        "ridge": Renamed("greedy.regularisation"),
    },
    "sweep": {
        "lane_spacing": Field(30.0, gt=0.0, unit="m", doc="lawnmower lanes: the plume is seen "
                                                           "~15 m from its centre within ~400 s"),
        "speed": Field(1.0, gt=0.0, unit="m/s", doc="the greedy's v_sat, so both cover ground "
                                                     "equally fast"),
        "margin": Field(10.0, ge=0.0, unit="m", doc="lanes stay inside the region (the "
                                                     "formation's half-size plus room)"),
    },
    "monte_carlo": {"seeds": Field(20, ge=1, doc="noise seeds per start (>= 20 for the RMSE)")},
    "baselines": {
        "static": Field(True, doc="the formation stays at its start for the whole mission"),
        "lawnmower": Field(True, doc="the sweep for the whole mission (same samples as greedy)"),
        "infotaxis": Field(False, doc="infotaxis (section infotaxis) for the whole mission, the "
                                      "fits as the others'; off by default (run time)"),
        "ste": Field(False, doc="Bayesian source-term estimation on the analytic plume (section "
                                "ste) for the whole mission, the fits as the others'; off by "
                                "default (run time)"),
        "seeds": Field(10, ge=1, doc="baseline seeds per start (the first Monte-Carlo seeds): "
                                     "bounds the run time"),
    },
    "infotaxis": PROBLEM1_INFOTAXIS,  # the field's baseline (docs/sensors-and-baselines.md)
    "ste": PROBLEM1_STE,  # Bayesian STE on the analytic plume (docs/sensors-and-baselines.md)
    "targets": {  # relative for D and C0, absolute (m, s) for x0, y0, t0
        "Dxx": Field(0.02, gt=0.0, doc="relative error target (2 %)"),
        "Dyy": Field(0.02, gt=0.0, doc="relative error target (2 %)"),
        "Dxy": Field(0.10, gt=0.0, doc="relative error target (10 %: Dxy is small, -0.01)"),
        "C0": Field(0.02, gt=0.0, doc="relative error target (2 %)"),
        "x0": Field(0.5, gt=0.0, unit="m", doc="absolute error target"),
        "y0": Field(0.5, gt=0.0, unit="m", doc="absolute error target"),
        "t0": Field(2.0, gt=0.0, unit="s", doc="absolute error target (the thesis missed by "
                                                "5.7 s from (20, 20))"),
    },
    "output": {
        "figures": Field(True, doc="trajectories, estimates with CRLB bands, true vs estimated "
                                   "plume, log det"),
        "logs": Field(True, doc="the first seed's mission logs as .npz"),
        "animation": Field(False, doc="one GIF per start of the greedy mission (first seed; "
                                      "optsample.plotting.animation)"),
    },
}


def _check_diffusion(cfg: dict) -> None:
    """det D > 0 for the truth and the prior (D positive definite)."""
    for which in ("truth", "prior"):
        th = cfg["plume"][which]
        det = th["Dxx"] * th["Dyy"] - th["Dxy"] ** 2
        if not det > 0:
            raise ConfigError(f"plume.{which}: det D = Dxx*Dyy - Dxy^2 must be > 0, got {det:g} "
                              f"(Dxx={th['Dxx']}, Dyy={th['Dyy']}, Dxy={th['Dxy']})")


def _check_region(cfg: dict) -> None:
    r = cfg["region"]
    if not (r["x_max"] > r["x_min"] and r["y_max"] > r["y_min"]):
        raise ConfigError(f"region must have x_max > x_min and y_max > y_min, got {r}")


def _check_t0_range(cfg: dict) -> None:
    lo, hi = t0_window(cfg)
    if not hi > lo:
        raise ConfigError(f"fit.global_start.t0_max must be > fit.global_start.t0_min, got "
                          f"{lo}..{hi}")


def _check_starts_inside(cfg: dict) -> None:
    """The whole formation inside the region at every start."""
    r = cfg["region"]
    form = _formation(cfg)
    region = _region(cfg)
    for i, s in enumerate(cfg["starts"]):
        pos = form.positions(np.array(s, dtype=float), float(cfg["mission"]["heading"]))
        if not region.contains(pos).all():
            raise ConfigError(f"starts[{i}] = {list(s)} puts the formation outside the region "
                              f"[{r['x_min']}, {r['x_max']}] x [{r['y_min']}, {r['y_max']}]")


def _check_dropouts(cfg: dict) -> None:
    """``mission.dropouts``: a list of ``[agent, t_s]``; every drop must leave each remaining agent
    a directed path from a leader (:func:`optsample.mission.check_dropouts`)."""
    from optsample.mission import check_dropouts
    from optsample.robots import CommunicationGraph

    n = _formation(cfg).n_agents
    graph = getattr(CommunicationGraph, cfg["formation"]["graph"])(n)
    check_dropouts(cfg["mission"].get("dropouts") or [], graph, name="mission.dropouts")


def _check_ste(cfg: dict) -> None:
    """``ste.amounts``: a log-spaced grid ``[lowest, highest, count]`` with 0 < lowest <= highest."""
    rate_grid(cfg["ste"]["amounts"], "ste.amounts")


#: Cross-field rules, run after the schema's own checks.
CHECKS = (_check_diffusion, _check_region, _check_t0_range, _check_starts_inside, _check_dropouts,
          sensing.check_sensor(sensing.realistic_problem1), _check_ste)


def quick(cfg: dict) -> dict:
    """The --quick form: the first start only, 500 steps, one seed, one baseline seed."""
    out = copy.deepcopy(cfg)
    out["starts"] = [list(cfg["starts"][0])]
    out["mission"]["steps"] = min(int(cfg["mission"]["steps"]), 500)
    out["monte_carlo"]["seeds"] = 1
    out["baselines"]["seeds"] = 1
    return out
