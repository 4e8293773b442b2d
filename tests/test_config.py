"""Study configuration and the study runner, on a toy experiment kind.

Oracles: the documented type rules and error messages of optsample.config (property: every bad
input gives one ConfigError line naming the key, the value and what was expected), and round trips
(YAML written then read gives the same data; the same seed gives the same results.json).
"""

from __future__ import annotations

import json
import sys
import types

import pytest

from optsample import config, study
from optsample.cli import main
from optsample.errors import ConfigError

DEFAULTS = {
    "seed": 0,
    "plume": {"truth": {"Dxx": 0.07, "C0": 5.0e6}, "wind": [0.0, 0.0]},
    "mission": {"steps": 10, "verbose": False, "label": "x"},
    "extra": {},
    "anything": None,
}


def _toy_module():
    mod = types.ModuleType("toy_experiment")
    mod.SCHEMA = DEFAULTS  # plain values: each one a Field of its type

    def check_steps(cfg):
        if cfg["mission"]["steps"] <= 0:
            raise ConfigError(f"mission.steps must be > 0, got {cfg['mission']['steps']}")

    def run(cfg, ctx):
        import numpy as np

        rng = np.random.default_rng(cfg["seed"])
        return {"value": float(rng.normal()), "steps": cfg["mission"]["steps"], "inf": float("inf")}

    mod.CHECKS = (check_steps,)
    mod.quick = lambda cfg: {**cfg, "mission": {**cfg["mission"], "steps": 2}}
    mod.run = run
    mod.summary = lambda results: f"value {results['value']:.3f}"
    return mod


@pytest.fixture
def toy(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "toy_experiment", _toy_module())
    monkeypatch.setitem(study.KINDS, "toy", "toy_experiment")
    path = tmp_path / "toy.yaml"
    path.write_text("kind: toy\nseed: 3\nplume:\n  truth:\n    Dxx: 0.08\n", encoding="utf-8")
    return path


def test_resolve_merges_and_coerces():
    """Oracle: the type rules in the module docstring (int accepted and stored as float for a float)."""
    cfg = config.resolve(DEFAULTS, {"plume": {"truth": {"C0": 6000000}}}, ["mission.steps=5"])
    assert cfg["plume"]["truth"] == {"Dxx": 0.07, "C0": 6.0e6}
    assert isinstance(cfg["plume"]["truth"]["C0"], float)
    assert cfg["mission"]["steps"] == 5
    assert DEFAULTS["mission"]["steps"] == 10  # defaults untouched


def test_set_value_is_yaml_so_lists_work():
    """Oracle: YAML parsing of --set values (a flow list becomes a list)."""
    cfg = config.resolve(DEFAULTS, {}, ["plume.wind=[1.5, -2]", "extra={a: 1}", "anything=[[20, 20]]"])
    assert cfg["plume"]["wind"] == [1.5, -2]
    assert cfg["extra"] == {"a": 1}
    assert cfg["anything"] == [[20, 20]]


@pytest.mark.parametrize(
    ("user", "overrides", "message"),
    [
        ({"plume": {"truth": {"Dxy": 1.0}}}, [],
         "unknown key 'plume.truth.Dxy'; did you mean 'plume.truth.Dxx'?"),
        ({"mision": {}}, [], "unknown key 'mision'; did you mean 'mission'?"),
        ({}, ["mission.steps=ten"], "mission.steps must be an integer, got 'ten'"),
        ({}, ["mission.steps=2.5"], "mission.steps must be an integer, got 2.5"),
        ({}, ["plume.truth.Dxx=true"], "plume.truth.Dxx must be a number, got True"),
        ({}, ["mission.verbose=1"], "mission.verbose must be true or false, got 1"),
        ({}, ["plume.wind=3"], "plume.wind must be a list, got 3"),
        ({"plume": 3}, [], "plume must be a mapping (keys truth, wind), got 3"),
        ({}, ["nokey"], "--set expects KEY=VALUE, got 'nokey'"),
        ({}, ["a..b=1"], "--set key must be a dotted name"),
    ],
)
def test_bad_config_is_one_line(user, overrides, message):
    """Oracle: the documented messages; each names the key, the value and what was expected."""
    with pytest.raises(ConfigError) as info:
        config.resolve(DEFAULTS, user, overrides)
    text = str(info.value)
    assert message in text
    assert "\n" not in text


def test_yaml_round_trip(tmp_path):
    """Oracle: dump then load gives the same mapping (numpy values become plain numbers)."""
    import numpy as np

    data = {"a": {"b": [1, 2.5]}, "c": np.float64(3.0), "d": np.arange(3), "e": "text"}
    path = tmp_path / "x.yaml"
    config.dump_yaml(data, path)
    assert config.load_yaml(path) == {"a": {"b": [1, 2.5]}, "c": 3.0, "d": [0, 1, 2], "e": "text"}


def test_bad_yaml_names_line(tmp_path):
    """Oracle: the parser's error position, reported as a 1-based line."""
    path = tmp_path / "bad.yaml"
    path.write_text("kind: toy\nplume: [1, 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad.yaml line \d+: not valid YAML"):
        config.load_yaml(path)


def test_run_writes_results_and_config(toy, tmp_path):
    """Oracle: same seed -> same results.json (timings aside); config.yaml holds the resolved values."""
    outs = []
    for i in range(2):
        out = tmp_path / f"out{i}"
        assert main(["run", str(toy), "--out", str(out), "--quiet", "--set", "mission.steps=4"]) == 0
        outs.append(json.loads((out / "results.json").read_text()))
        resolved = config.load_yaml(out / "config.yaml")
        assert resolved["plume"]["truth"]["Dxx"] == 0.08
        assert resolved["mission"]["steps"] == 4
    for r in outs:
        r.pop("wall_time_s")
    assert outs[0] == outs[1]
    assert outs[0]["steps"] == 4 and outs[0]["seed"] == 3 and outs[0]["kind"] == "toy"
    assert outs[0]["inf"] is None  # non-finite -> null, so the file is strict JSON


def test_seed_and_quick(toy, tmp_path):
    """Oracle: --seed replaces the file's seed; --quick applies the experiment's quick form."""
    out = tmp_path / "q"
    assert main(["run", str(toy), "--out", str(out), "--quiet", "--seed", "11", "--quick"]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["seed"] == 11 and res["steps"] == 2 and res["quick"] is True


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "mission.steps=0"], "mission.steps must be > 0, got 0"),
        (["--set", "mision.steps=3"], "did you mean 'mission'"),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(toy, tmp_path, capsys, args, message):
    """Oracle: the CLI contract (exit status 2 and a single stderr line for bad input)."""
    status = main(["run", str(toy), "--out", str(tmp_path / "o"), "--quiet", *args])
    err = capsys.readouterr().err
    assert status == 2
    assert message in err
    assert err.count("\n") == 1


def test_check_validates_only(toy, tmp_path, capsys):
    """Oracle: `check` prints ok and writes nothing."""
    assert main(["check", str(toy)]) == 0
    assert "is valid" in capsys.readouterr().out
    assert main(["check", str(toy), "--set", "mission.steps=-1"]) == 2


def test_unknown_study_and_kind(tmp_path, capsys):
    """Oracle: errors name the study or the kind and suggest the closest one."""
    assert main(["check", "no_such_study_name"]) == 2
    assert "neither a file nor a bundled study" in capsys.readouterr().err
    path = tmp_path / "k.yaml"
    path.write_text("kind: problem3\n", encoding="utf-8")
    assert main(["check", str(path)]) == 2
    assert "kind must be one of" in capsys.readouterr().err
    path.write_text("seed: 1\n", encoding="utf-8")
    assert main(["check", str(path)]) == 2
    assert "missing key 'kind'" in capsys.readouterr().err


def _square(x):
    return x * x


def test_map_runs_keeps_order_in_a_pool():
    """Oracle: the inline loop ([fn(t) for t in tasks]) gives the same list as the process pool."""
    tasks = list(range(7))
    assert study.map_runs(_square, tasks, workers=2) == [t * t for t in tasks]
    assert study.map_runs(_square, tasks, workers=1) == [t * t for t in tasks]
