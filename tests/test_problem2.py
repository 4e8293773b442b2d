"""optsample.experiments.problem2: configuration checks, the run's numbers, figures.

The room is a stand-in (an analytic field in a walled grid, patched in for
``problem2.room_truth``) so that these tests do not depend on the CFD field; the bundled studies
with the computed rooms are exercised in tests/test_problem2_studies.py.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from optsample import config as config_mod
from optsample.config import defaults_of, validate_config
from optsample.errors import ConfigError
from optsample.experiments import problem2
from optsample.planning.astar import astar
from optsample.planning.seek import FreeSpace
from optsample.study import RunContext, to_jsonable
from optsample.world.region import Region, segment_polygon


@dataclass(frozen=True)
class StandInRoom:
    """Plume about ``source`` growing in time; wind blowing away from the source."""

    source: tuple[float, float] = (4.0, 40.0)
    width: float = 10.0

    def concentration(self, xy, t):
        xy = np.atleast_2d(xy)
        d2 = np.sum((xy - np.asarray(self.source)) ** 2, axis=1)
        return (1.0 - math.exp(-t / 100.0)) * np.exp(-d2 / (2 * self.width**2))

    def wind(self, xy, t):
        d = np.atleast_2d(xy) - np.asarray(self.source)
        return 0.3 * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)

    def maximum(self):
        return np.asarray(self.source)


@pytest.fixture(scope="module")
def truth():
    walls = [segment_polygon((20, 0), (20, 30), 1.0), segment_polygon((40, 50), (40, 20), 1.0)]
    grid = Region.rectangle(60.0, 50.0, walls).rasterise(1.0)
    field = StandInRoom()
    return problem2.RoomTruth(field, grid, field.maximum(), "stand-in")


def _cfg(**over) -> dict:
    cfg = config_mod.resolve(defaults_of(problem2.SCHEMA), {
        "starts": [[50.0, 10.0], [10.0, 10.0]],
        "strategies": ["estimation-diffusion", "switching-continuous", "anemotaxis", "chemotaxis"],
        "mission": {"steps": 200, "t_start": 50.0},
        "measurement": {"noise_std": 0.01},
        "models": {"diffusion": {"prior": {"x0": 30.0, "y0": 25.0, "C0": 1.0e5, "Dxx": 0.5,
                                           "Dyy": 0.5}},
                   "continuous": {"j_min": 1.0e6, "prior": {"x0": 30.0, "y0": 25.0}}},
    })
    for k, v in over.items():
        node = cfg
        keys = k.split(".")
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = v
    return cfg


def test_quick_study_runs_and_reports_consistent_numbers(truth, tmp_path, monkeypatch):
    """Oracle: properties of the definitions in the module docstring, recomputed from the saved
    .npz logs (a second computation): success <=> final distance <= R; time to source = first
    time within R; path length = summed centre steps up to then; A* length from astar; the
    switching strategy whose fits never pass the noise-only residual test (switch.model_error
    0: the continuous model does not describe the stand-in's plume to the noise) is pure
    anemotaxis (0 switches, no seeking); no sensor sample in a wall and no centre step in the
    no-fly zone; the results are JSON-serialisable and a figure is written per start."""
    monkeypatch.setattr(problem2, "room_truth", lambda room: truth)
    cfg = problem2.quick(_cfg(**{"switch.model_error": 0.0}))
    validate_config(problem2.SCHEMA, cfg, problem2.CHECKS)
    assert len(cfg["starts"]) == 1 and cfg["mission"]["steps"] == 120
    res = problem2.run(cfg, RunContext(out=tmp_path, workers=1, quick=True))
    json.dumps(to_jsonable(res), allow_nan=False)
    assert res["figures"] == ["paths_start0_seed0.png", "logdet_start0_seed0.png"]
    assert all((tmp_path / f).exists() for f in res["figures"])
    R = cfg["success"]["radius_m"]
    no_fly = truth.walls.inflate(cfg["no_fly"]["margin_m"])
    for run in res["runs"]:
        log = np.load(tmp_path / f"log_{run['strategy']}_start0_seed0.npz")
        c, t = log["reference"], log["t"]
        d = np.hypot(*(c - truth.maximum).T)
        assert run["success"] == bool(d[-1] <= R)
        assert run["final_distance_m"] == pytest.approx(d[-1])
        inside = np.flatnonzero(d <= R)
        k = inside[0] if len(inside) else len(c) - 1
        assert run["path_length_m"] == pytest.approx(np.hypot(*np.diff(c[:k + 1], axis=0).T).sum())
        if len(inside):
            assert run["time_to_source_s"] == pytest.approx(t[k] - t[0])
        else:
            assert run["time_to_source_s"] is None and run["path_ratio"] is None
        assert run["sensor_samples_in_walls"] == 0 and run["centre_steps_in_no_fly"] == 0
        assert no_fly.is_free(c).all()
        assert run["n_fits"] == (12 if run["strategy"] != "anemotaxis" and "taxis" not in
                                 run["strategy"] else 0)
    s = no_fly.world_to_cell(np.array(cfg["starts"][0]))[0]
    goal = FreeSpace(no_fly).project(truth.maximum, np.array(cfg["starts"][0]))
    opt = astar(no_fly.blocked, tuple(s), tuple(no_fly.world_to_cell(goal)[0]), spacing=1.0).cost
    assert res["runs"][0]["astar_optimal_m"] == pytest.approx(opt)
    sw = next(r for r in res["runs"] if r["strategy"] == "switching-continuous")
    assert sw["n_switches"] == 0 and "seek" not in sw["mode_counts"]
    text = problem2.summary(res)
    assert "anemotaxis" in text and "chemotaxis" in text


def test_anemotaxis_reaches_the_source_of_a_radial_wind(truth, monkeypatch):
    """Oracle: property. Where the wind blows radially away from the source, upwind leads to it:
    from a start with a straight free line to the source, anemotaxis ends within R of it, with a
    path ratio near 1 (at most 1.1 over the A* length to the projected source)."""
    cfg = _cfg(**{"mission.steps": 150})
    r = problem2.run_one({"cfg": cfg, "strategy": "anemotaxis", "start": [12.0, 40.0],
                          "start_index": 0, "seed": 0, "out": None, "truth": truth})
    assert r["success"] and r["path_ratio"] <= 1.1


@pytest.mark.parametrize("key,value,match", [
    ("starts", [[19.6, 10.0]], "inside a wall"),
    ("starts", [[2.0, 10.0]], "no-fly"),
    ("starts", [[10.0]], r"starts\[0\]"),
    ("strategies", ["greedy-diffusion"], "strategies entry"),
    ("strategies", ["switching-plume"], "strategies entry"),
    ("models.diffusion.prior.Dxx", -1.0, "prior"),
    ("models.advection.wind", "gusty", "models.advection.wind"),
    ("seek.tau", 0.1, "seek.speed"),
    ("success.radius_m", 0.0, "success.radius_m"),
    ("mission.steps", 0, "mission.steps"),
])
def test_bad_configuration_is_one_line_config_error(truth, monkeypatch, key, value, match):
    """Oracle: property (docs/design.md). Each bad value is a ConfigError naming the field; a start
    in a wall or the no-fly zone is caught before any mission runs."""
    monkeypatch.setattr(problem2, "room_truth", lambda room: truth)
    cfg = _cfg(**{key: value})
    with pytest.raises(ConfigError, match=match) as info:
        validate_config(problem2.SCHEMA, cfg, problem2.CHECKS)
        for i, s in enumerate(cfg["starts"]):
            problem2.run_one({"cfg": cfg, "strategy": "anemotaxis", "start": s, "start_index": i,
                              "seed": 0, "out": None, "truth": truth})
    assert "\n" not in str(info.value)


def test_unknown_key_suggests_the_closest():
    """Oracle: property of optsample.config.resolve with this schema."""
    with pytest.raises(ConfigError, match="margin_m"):
        config_mod.resolve(defaults_of(problem2.SCHEMA), {"no_fly": {"margin": 3.0}})


def test_quick_does_not_touch_its_input():
    """Oracle: property. quick returns a new dict; the original keeps its values."""
    cfg = _cfg()
    before = copy.deepcopy(cfg)
    problem2.quick(cfg)
    assert cfg == before
