"""Problem 2's honest protocol: the Wilson interval, the switch's trust rule on the fit's own
numbers, the bundled studies' protocol keys, and that no truth reaches the strategies."""

from __future__ import annotations

import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _reachable import reachable

from optsample.config import defaults_of, validate_config
from optsample.estimation.trust import TrustRule
from optsample.experiments import problem2
from optsample.models import plume_model
from optsample.study import load_study

ROOMS = ("problem2_room1", "problem2_room2", "problem2_room3")
# the checkout's study files (the package may be installed elsewhere, without this layout)
STUDIES = Path(__file__).resolve().parents[1] / "studies"


# ----------------------------------------------------------------------------------------------
# Wilson score interval
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("k, n, lo, hi", [
    (8, 10, 0.490, 0.943),   # textbook value (e.g. Wikipedia "Binomial proportion confidence interval")
    (0, 10, 0.000, 0.278),   # Agresti & Coull 1998: k = 0 gives [0, z^2 / (n + z^2)] = [0, 0.2775]
    (10, 10, 0.722, 1.000),  # the mirror of k = 0
])
def test_wilson_interval_textbook_values(k, n, lo, hi):
    """Oracle: published values of the 95 % Wilson score interval, to 3 decimals."""
    a, b = problem2.wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=5e-4) and b == pytest.approx(hi, abs=5e-4)


def test_wilson_interval_properties():
    """Oracle: properties. The interval contains k/n, lies in [0, 1], is symmetric under
    k -> n - k, narrows as n grows at a fixed proportion, and bad counts raise."""
    for n in (1, 5, 80):
        for k in range(n + 1):
            a, b = problem2.wilson_interval(k, n)
            assert 0.0 <= a <= k / n <= b <= 1.0
            a2, b2 = problem2.wilson_interval(n - k, n)
            assert a == pytest.approx(1 - b2) and b == pytest.approx(1 - a2)
    w10 = np.diff(problem2.wilson_interval(5, 10))[0]
    w80 = np.diff(problem2.wilson_interval(40, 80))[0]
    assert w80 < w10
    with pytest.raises(ValueError):
        problem2.wilson_interval(11, 10)


# ----------------------------------------------------------------------------------------------
# the switch
# ----------------------------------------------------------------------------------------------
def _seeker(length=None):
    from optsample.world.region import Region

    grid = Region.rectangle(40.0, 40.0, []).rasterise(2.0)
    model = plume_model("diffusion-2d")
    rule = TrustRule("localised", length=length, alpha=1e-3)
    return problem2.TrustSeeker(grid, model.param_names, speed=1.0, Ts=1.0, tau=4.0,
                                advance_radius=0.5, j_min=0.0, rule=rule, model=model,
                                formation_size=8.0), model


def _ctx(estimate):
    return SimpleNamespace(estimate=estimate, logdet_fim=1e9)


def test_trust_seeker_switches_on_crlb_and_chi_square():
    """Oracle: the chi-square quantile (chi2(0.999, 100 dof) = 149.45, tables) and the CRLB
    bound. A fit with std(x0, y0) = 2 m < 8 m (the formation's size) and 2 cost = 140 < 149.45 is
    trusted; 2 cost = 160 is not (residuals larger than the stated noise: model mismatch); a
    std of 9 m is not; no fit yet is not; log det FIM (the old J) plays no part."""
    seeker, model = _seeker()
    p = model.n_params
    theta = np.array([0.5, 0.5, 0.0, 1e4, 20.0, 20.0, 0.0])
    cov = np.diag(np.full(p, 1e-6))
    ix, iy = model.param_names.index("x0"), model.param_names.index("y0")
    cov[ix, ix] = cov[iy, iy] = 4.0

    def est(cost, c=cov):
        return SimpleNamespace(theta=theta, covariance=c, cost=cost, n_samples=100 + p)

    assert not seeker.trusted(_ctx(None))
    assert seeker.trusted(_ctx(est(70.0)))
    assert not seeker.trusted(_ctx(est(80.0)))  # switches back on the next fit
    wide = cov.copy()
    wide[ix, ix] = 81.0
    assert not seeker.trusted(_ctx(est(70.0, wide)))
    seeker2, _ = _seeker(length=10.0)  # an explicit length overrides the formation's size
    assert seeker2.trusted(_ctx(est(70.0, wide)))


def test_switching_planner_uses_the_rule_and_thesis_option_is_explicit():
    """Oracle: construction. With the default switch.rule a switching strategy is a TrustSeeker
    (no J_min); estimation-only a plain seeker with no threshold; 'thesis-calibrated' gives the
    old J_min seeker with the model's j_min."""
    cfg = load_study("problem2_room1", quick=True).config
    from optsample.world.rooms import room_geometry

    region, _ = room_geometry(cfg["room"])
    no_fly = region.rasterise(2.0).inflate(8.0)
    model = plume_model("diffusion-2d", normalisation="thesis")
    rng = np.random.default_rng(0)
    sw = problem2._planner(cfg, "switching-diffusion", no_fly, model, rng)
    assert isinstance(sw, problem2.TrustSeeker)
    assert sw.formation_size == pytest.approx(8.0 * math.sqrt(2))
    es = problem2._planner(cfg, "estimation-diffusion", no_fly, model, rng)
    assert not isinstance(es, problem2.TrustSeeker) and es.j_min is None
    cfg["switch"]["rule"] = "thesis-calibrated"
    cfg["models"]["diffusion"]["j_min"] = 63.0
    old = problem2._planner(cfg, "switching-diffusion", no_fly, model, rng)
    assert not isinstance(old, problem2.TrustSeeker) and old.j_min == 63.0


# ----------------------------------------------------------------------------------------------
# the studies' protocol
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ROOMS)
def test_bundled_studies_follow_the_protocol(name):
    """Oracle: the protocol's requirements, read from the files. No j_min anywhere in the study
    file (the old values were calibrated on the true source); the switch is the data rule with
    the same setting in every room (its model error the schema's default, written out); >= 8
    starts and >= 10 seeds; the surrogate is a local model with estimation-only and switching
    strategies; the quick form has 1 start and 1 seed."""
    text = (STUDIES / f"{name}.yaml").read_text()
    assert not re.search(r"j_min", text, re.IGNORECASE)
    cfg = load_study(name).config
    # the model error of the residual test: calibrated on room 1 (docs/problem2.md), the schema's
    # default, written out in every study
    kappa = defaults_of(problem2.SCHEMA)["switch"]["model_error"]
    assert re.search(r"^\s*model_error:", text, re.MULTILINE)
    assert cfg["switch"] == {"rule": "localised", "length_m": None, "alpha": 0.001,
                             "model_error": kappa}
    assert len(cfg["starts"]) >= 8 and cfg["seeds"] >= 10
    assert cfg["models"]["surrogate"]["name"] == "surrogate"
    assert {"estimation-surrogate", "switching-surrogate"} <= set(cfg["strategies"])
    for s in cfg["strategies"]:
        if s.startswith("switching-"):
            assert "estimation-" + s.partition("-")[2] in cfg["strategies"]
    q = load_study(name, quick=True).config
    assert len(q["starts"]) == 1 and q["seeds"] == 1 and q["mission"]["steps"] <= 120


# ----------------------------------------------------------------------------------------------
# no truth reaches the strategies
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ROOMS)
def test_no_truth_reaches_the_strategies(name, monkeypatch):
    """Oracle: inspection. Every strategy of the study is built exactly as run_one builds it
    (problem2._planner, captured), with the room's truth replaced by a field that raises on any
    access but sampling. Walking each planner's attributes recursively finds no truth field, no
    room section of the study, no concentration of an inlet, and no point within one flow cell of
    the contaminated inlet's centre (where the field's maximum lies)."""
    cfg = load_study(name, quick=True).config
    from optsample.world.rooms import room_geometry

    region, grid = room_geometry(cfg["room"])

    class Untouchable:
        """The truth: sampling is allowed (the mission's measurements); nothing else."""

        def concentration(self, xy, t):
            return np.zeros(len(np.atleast_2d(xy)))

        def wind(self, xy, t):
            return np.zeros((len(np.atleast_2d(xy)), 2))

        def __getattr__(self, item):
            raise AssertionError(f"the truth field's {item!r} was touched")

    truth_field = Untouchable()
    truth = problem2.RoomTruth(truth_field, grid, [math.nan, math.nan], "untouchable", region=region)
    inlet = next(i for i in cfg["room"]["inlets"] if i["concentration"] > 0)
    source = 0.5 * (np.asarray(inlet["p0"], float) + np.asarray(inlet["p1"], float))
    built = []
    real = problem2._planner

    def capture(*args, **kw):
        p = real(*args, **kw)
        built.append(p)
        return p

    monkeypatch.setattr(problem2, "_planner", capture)
    monkeypatch.setattr(problem2, "field_maximum", lambda truth, cfg: source)
    cfg["mission"]["steps"] = 2
    for s in cfg["strategies"]:
        problem2.run_one({"cfg": cfg, "strategy": s, "start": cfg["starts"][0], "start_index": 0,
                          "seed": 0, "out": None, "truth": truth})
    assert len(built) == len(cfg["strategies"])
    spacing = float(cfg["room"]["spacing"])
    for planner in built:
        assert _leaks(planner, (truth_field, truth, cfg["room"]), source, spacing) == []


def _leaks(planner, forbidden, source, spacing) -> list[str]:
    """Paths of the planner's reachable values that are a forbidden object, a RoomTruth, or a
    point within ``spacing`` of ``source``."""
    out = []
    for path, v in reachable(planner):
        if any(v is f for f in forbidden) or isinstance(v, problem2.RoomTruth):
            out.append(path)
            continue
        a = None
        if isinstance(v, np.ndarray) and v.dtype.kind == "f" and v.shape == (2,):
            a = v
        elif isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, float) for x in v):
            a = np.asarray(v, float)
        if a is not None and np.hypot(*(a - source)) < spacing:
            out.append(path)
    return out


def test_the_leak_check_can_fail():
    """Oracle: mutation. The inspection of the test above finds a source position or a truth
    object planted deep in a planner (in its anemotaxis planner's attributes, in a dict and a
    list), and nothing in the clean planner."""
    seeker, _ = _seeker()
    source = np.array([3.0, 7.0])
    truth = object()
    assert _leaks(seeker, (truth,), source, 2.0) == []
    seeker.anemotaxis.hint = {"where": [1, source + 0.5]}
    assert _leaks(seeker, (truth,), source, 2.0) == ["planner.anemotaxis.hint['where'][1]"]
    del seeker.anemotaxis.hint
    seeker.rule_cache = (truth,)
    assert _leaks(seeker, (truth,), source, 2.0) == ["planner.rule_cache[0]"]


@pytest.mark.parametrize("key, value", [("rule", "j-min"), ("length_m", -1.0), ("alpha", 1.5),
                                        ("model_error", -0.1), ("model_error", math.nan),
                                        ("model_error", "large")])
def test_bad_switch_is_one_line_config_error(key, value):
    """Oracle: property (the house rule on bad input). A bad switch setting is a one-line
    ConfigError naming the field."""
    from optsample.errors import ConfigError

    cfg = load_study("problem2_room1", quick=True).config
    cfg["switch"][key] = value
    with pytest.raises(ConfigError, match=f"switch.{key}") as info:
        validate_config(problem2.SCHEMA, cfg, problem2.CHECKS)
    assert "\n" not in str(info.value)
