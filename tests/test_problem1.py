"""The Problem 1 study (studies/problem1_table72.yaml): validation, the --quick run end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _quick_studies import quick_study

from optsample.cli import main
from optsample.errors import ConfigError
from optsample.experiments import problem1
from optsample.study import load_study, run_study

STUDY = str(Path(__file__).resolve().parents[1] / "studies" / "problem1_table72.yaml")


def test_study_yaml_matches_the_schema_and_table_71():
    """Oracle: the study file resolves against defaults() (strict keys), validates, and carries
    Table 7.1's true and a-priori values and Table 7.2's three starts."""
    st = load_study(STUDY)
    cfg = st.config
    assert st.kind == "problem1"
    assert cfg["plume"]["truth"] == {"Dxx": 0.07, "Dyy": 0.07, "Dxy": -0.01, "C0": 5.0e6,
                                     "x0": 80.0, "y0": 80.0, "t0": 30.0}
    assert cfg["plume"]["prior"] == {"Dxx": 0.084, "Dyy": 0.084, "Dxy": -0.012, "C0": 6.0e6,
                                     "x0": 1.0, "y0": 1.0, "t0": 36.0}
    assert cfg["starts"] == [[20.0, 20.0], [120.0, 20.0], [20.0, 120.0]]
    for key in ("measurement", "seed", "mission"):
        assert key in cfg
    assert cfg["monte_carlo"]["seeds"] >= 20


@pytest.mark.parametrize("override, match", [
    ("plume.truth.Dxy=0.08", r"plume.truth: det D"),
    ("plume.prior.Dxx=-0.07", r"plume.prior.Dxx must be > 0"),
    ("measurement.noise_std=-0.1", r"measurement.noise_std must be > 0"),
    ("starts=[[20, 20], [170, 40]]", r"starts\[1\].*outside the region"),
    ("mission.steps=0", r"mission.steps must be an integer >= 1"),
    ("mission.Ts=0", r"mission.Ts must be > 0"),
    ("fit.every=0", r"fit.every must be an integer >= 1"),
    ("plume.normalisation=physics", r"plume.normalisation must be"),
])
def test_bad_values_raise_config_error(override, match):
    """Oracle: specification: one ConfigError naming the field, the value and what was
    expected."""
    with pytest.raises(ConfigError, match=match):
        load_study(STUDY, [override])


@pytest.mark.parametrize(("override", "text"), [
    ("plume.truth.Dxy=0.08", "det D"),
    ("measurement.noise_std=-1", "measurement.noise_std must be > 0"),
    ("starts=[[500, 20]]", "outside the region"),
    ("mission.steps=0", "mission.steps must be an integer >= 1"),
    ("mission.stpes=10", "unknown key 'mission.stpes'; did you mean 'mission.steps'?"),
    ("mission.steps=many", "mission.steps must be an integer, got 'many'"),
])
def test_cli_check_exits_2_with_one_line(override, text, capsys):
    """Oracle: specification: bad input (semantic, an unknown key with the closest valid
    one suggested, a wrong type) prints one line on stderr naming it and exits with status 2."""
    assert main(["check", STUDY, "--set", override]) == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1
    assert text in err


def test_cli_check_accepts_the_study(capsys):
    """Oracle: specification: the study as shipped validates (exit 0)."""
    assert main(["check", STUDY]) == 0


def test_quick_form_is_smaller():
    """Property: --quick keeps one start, caps the steps at 500 and uses one seed."""
    cfg = load_study(STUDY).config
    q = problem1.quick(cfg)
    assert q["starts"] == [cfg["starts"][0]] and q["mission"]["steps"] == 500
    assert q["monte_carlo"]["seeds"] == 1 and cfg["monte_carlo"]["seeds"] == 20


@pytest.mark.slow  # the whole --quick study: three 500-step missions, about 30 s
def test_quick_study_end_to_end(tmp_path_factory):
    """Oracle: specification and internal consistency: the --quick run writes
    results.json with one record per strategy, start and
    seed carrying the fields the study names; every strategy took the same number of samples; the
    figures and logs exist; the logged samples reproduce the record's n_samples."""
    _, tmp_path, res = quick_study(tmp_path_factory, "problem1_table72")
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["kind"] == "problem1"
    runs = on_disk["runs"]
    assert {r["strategy"] for r in runs} == {"greedy", "static", "lawnmower"}
    for r in runs:
        for key in ("start", "seed", "estimate", "truth", "crlb_std", "final_logdet_fim",
                    "n_samples", "converged", "wall_time_s"):
            assert key in r
        assert set(r["estimate"]) == set(problem1.PARAMS) == set(r["crlb_std"])
    n = {r["n_samples"] for r in runs}
    assert n == {4 * 500}
    assert (tmp_path / "config.yaml").exists()
    assert not (tmp_path / ".shared_prefix").exists()  # the missions' shared states, removed
    assert [r["strategy"] for r in runs] == ["greedy", "static", "lawnmower"]  # the study's order
    for name in res["files"]:
        assert (tmp_path / name).stat().st_size > 0
    log = np.load(tmp_path / "log_greedy_20_20.npz")
    assert log["y"].shape == (2000,) and log["q"].shape == (2000, 3)
    assert "Table 7.2" in problem1.summary(on_disk)
    # the static formation 85 m from the source never sees the plume: its estimate is the prior
    static = next(r for r in runs if r["strategy"] == "static")
    assert static["n_fits"] == 0 and static["estimate"]["x0"] == 1.0 and not static["success"]
    _assert_quick_estimates(next(r for r in runs if r["strategy"] == "greedy"))


#: Parameters whose target of the full study the --quick form meets (see below).
QUICK_TARGETS = ("Dxx", "Dyy", "Dxy", "x0", "y0")


def _assert_quick_estimates(rec: dict) -> None:
    """The headline claim in its quick form. Oracles: the truth (Table 7.1) and the Cramér–Rao
    bound at the truth of the mission's own samples (the best any unbiased estimator can do with
    them). The quick form's 500 steps end while the lawnmower sweep is still running (the fit is
    not yet trusted, so the greedy phase has not begun); measured at seed 0 from (20, 20):
    errors +1.0 % Dxx, -0.3 % Dyy, -3.1 % Dxy, -3.2 % C0, -0.02 m x0, -0.17 m y0, +3.5 s t0.
    Stated tolerances: every parameter within 3 CRLB std of the truth, and D and the position
    within the full study's targets (2 %, 10 %, 0.5 m); C0 (2 %) and t0 (2 s) need the greedy
    phase of the full 1000 steps (the full study meets them in 60 of 60 runs), so the quick form
    holds them to the 3-std bound only (C0: 4.6 % std, t0: 11 s std here)."""
    truth, err, std = rec["truth"], rec["error"], rec["crlb_std_at_truth"]
    for p in problem1.PARAMS:
        scale = abs(truth[p]) if p in ("Dxx", "Dyy", "Dxy", "C0") else 1.0
        assert abs(err[p]) * scale <= 3.0 * std[p], (p, err[p], std[p])
    for p in QUICK_TARGETS:
        assert rec["within_target"][p], (p, err[p])


def test_same_seed_same_results(tmp_path):
    """Property: the same seed gives the same estimates (timings aside)."""
    over = ["mission.steps=120", "baselines.static=false", "baselines.lawnmower=false",
            "output.figures=false", "output.logs=false", "monte_carlo.seeds=1",
            "starts=[[70, 75]]"]
    a = run_study(load_study(STUDY, over), tmp_path / "a", workers=1)
    b = run_study(load_study(STUDY, over), tmp_path / "b", workers=1)
    assert a["runs"][0]["estimate"] == b["runs"][0]["estimate"]
    assert a["runs"][0]["final_logdet_fim"] == b["runs"][0]["final_logdet_fim"]


def test_logdet_curve_matches_fisher_information():
    """Second method: the per-step log det curve at the truth ends at log det of the scaled
    fisher_information (6.2) of all the mission's samples, and never decreases (information
    only accumulates)."""
    from optsample.estimation import fisher_information, logdet_spd, parameter_scale, scale_fim

    over = ["mission.steps=60", "starts=[[70, 75]]"]
    cfg = load_study(STUDY, over).config
    rec = problem1.run_one({"cfg": cfg, "strategy": "lawnmower", "start": [70.0, 75.0],
                            "seed": 1, "keep_log": True})
    log, curve = rec["log"], rec["logdet_truth_curve"]
    b = problem1.build(cfg, "lawnmower")
    truth = np.array([cfg["plume"]["truth"][k] for k in problem1.PARAMS])
    F = fisher_information(b["model"], log.q, truth, noise_std=b["noise_std"])
    expected = logdet_spd(scale_fim(F, parameter_scale(b["model"], truth)))[0]
    assert curve.shape == (60,)
    assert curve[-1] == pytest.approx(expected, rel=1e-9, abs=1e-8)
    finite = curve[np.isfinite(curve)]
    assert np.all(np.diff(finite) >= -1e-9)
