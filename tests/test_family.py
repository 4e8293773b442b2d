"""Tests of the plume-family study (optsample.experiments.problem1_family)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.experiments import problem1_family as fam
from optsample.study import load_study


@pytest.fixture(scope="module")
def cfg():
    return load_study("problem1_family").config


def test_plumes_follow_the_stated_family(cfg):
    """Oracle: specification (the family section): every drawn plume lies in the stated ranges,
    its source inside the region and more than 40 m from every start, D positive definite, t0 in
    the window after the start of sampling, the wind inside the disc; draws are reproducible and
    plume i does not depend on the others."""
    f = cfg["family"]
    r = cfg["region"]
    seen = set()
    for i in range(60):
        p = fam.draw_plume(cfg, i)
        t = p["truth"]
        assert f["Dxx"][0] <= t["Dxx"] <= f["Dxx"][1] and f["Dyy"][0] <= t["Dyy"] <= f["Dyy"][1]
        assert abs(t["Dxy"]) <= f["Dxy_rel_max"] * math.sqrt(t["Dxx"] * t["Dyy"]) + 1e-15
        assert t["Dxx"] * t["Dyy"] - t["Dxy"] ** 2 > 0
        assert f["C0"][0] <= t["C0"] <= f["C0"][1]
        assert r["x_min"] <= t["x0"] <= r["x_max"] and r["y_min"] <= t["y0"] <= r["y_max"]
        assert all(math.hypot(t["x0"] - s[0], t["y0"] - s[1]) > f["source_min_distance_m"]
                   for s in cfg["starts"])
        t_start = cfg["mission"]["t_start"]
        assert t_start + f["t0_after_start"][0] <= t["t0"] <= t_start + f["t0_after_start"][1]
        assert math.hypot(*p["wind"]) <= f["wind_max"] + 1e-15
        assert p["start"] == cfg["starts"][i % len(cfg["starts"])]
        seen.add(round(t["x0"], 9))
        assert fam.draw_plume(cfg, i) == p
    assert len(seen) == 60


def test_prior_is_the_stated_offset_and_settings_do_not_depend_on_the_plume(cfg):
    """Oracle: specification: the prior's D and C0 are the truth's times 1.2, its source the corner
    and its t0 the window's middle (not the plume's own); the per-plume Problem 1 configurations
    differ only in plume.truth, plume.prior, plume.wind and the noise, so no strategy setting is
    derived from the truth."""
    a, b = fam.draw_plume(cfg, 0), fam.draw_plume(cfg, 1)
    for p in (a, b):
        for k in ("Dxx", "Dyy", "Dxy", "C0"):
            assert p["prior"][k] == pytest.approx(1.2 * p["truth"][k], rel=1e-12)
        assert (p["prior"]["x0"], p["prior"]["y0"]) == (1.0, 1.0)
        assert p["prior"]["t0"] == pytest.approx(cfg["mission"]["t_start"] + 30.0)
    ca = fam._problem1_cfg(cfg, theta_truth=a["truth"], wind=a["wind"], noise=0.1, prior=a["prior"])
    cb = fam._problem1_cfg(cfg, theta_truth=b["truth"], wind=b["wind"], noise=1.0, prior=b["prior"])
    for key in ca:
        if key in ("plume", "measurement"):
            continue
        assert ca[key] == cb[key], key
    assert {k: v for k, v in ca["plume"].items() if k not in ("truth", "prior", "wind")} == \
        {k: v for k, v in cb["plume"].items() if k not in ("truth", "prior", "wind")}


def test_bad_family_is_a_config_error():
    """Oracle: specification: a range upside down, or a distance that leaves no room for a source,
    is one ConfigError naming the key."""
    with pytest.raises(ConfigError, match="family.C0"):
        load_study("problem1_family", ["family.C0=[1.0e+7, 1.0e+6]"])
    with pytest.raises(ConfigError, match="family.source_min_distance_m"):
        load_study("problem1_family", ["family.source_min_distance_m=500.0"])


def test_unidentified_parameters_are_never_within():
    """Oracle: specification: a parameter with infinite (or zero) CRLB at the truth has an infinite
    normalised error, so a mission that never saw its plume cannot count as within."""
    e = fam.normalised_errors([1.5, 2.0, 3.0], [1.0, 2.0, 3.0], [1.0, np.inf, 0.0])
    assert e[0] == 0.5 and e[1] == np.inf and e[2] == np.inf


def test_group_stats_shares_and_medians():
    """Oracle: hand count on three constructed records: engaged 2 of 3, within 1 of 3, the median
    of the localisation times that exist, and an infinite error kept in the median as the largest
    (median of 1, 5, inf is 5)."""
    def rec(engaged, within, loc, err):
        return {"engaged": engaged, "within": within, "localised_after_s": loc,
                "normalised_error": {k: err for k in fam.PARAMS}, "final_logdet_at_truth": 1.0}
    g = fam.group_stats([rec(True, True, 100.0, 1.0), rec(True, False, 300.0, 5.0),
                         rec(False, False, None, float("inf"))])
    assert g["n_runs"] == 3
    assert g["engaged_share"] == pytest.approx(2 / 3) and g["within_share"] == pytest.approx(1 / 3)
    assert g["median_localised_after_s"] == 200.0 and g["localised_share"] == pytest.approx(2 / 3)
    assert g["median_normalised_error"]["t0"] == 5.0


def test_versus_baseline_uses_the_lawnmower_std_of_the_same_plume():
    """Oracle: hand computation on constructed records: the error over the lawnmower's CRLB std
    on the same plume and noise (2 / 4 = 0.5 and 6 / 3 = 2), an infinite baseline std counts as
    infinite, and the median over plumes of each strategy."""
    def rec(strategy, plume, err, std):
        return {"strategy": strategy, "plume": plume, "noise_std": 0.1,
                "estimate": {k: 10.0 + err for k in fam.PARAMS},
                "truth": {k: 10.0 for k in fam.PARAMS},
                "crlb_std_at_truth": {k: std for k in fam.PARAMS}}
    records = [rec("lawnmower", 0, 1.0, 4.0), rec("lawnmower", 1, 1.0, 3.0),
               rec("greedy", 0, 2.0, 1.0), rec("greedy", 1, 6.0, 1.0)]
    vs = fam.versus_baseline(records)
    assert vs["0.1"]["greedy"]["median"]["t0"] == pytest.approx((0.5 + 2.0) / 2)
    assert vs["0.1"]["lawnmower"]["median_max"] == pytest.approx((0.25 + 1 / 3) / 2)
    records[0]["crlb_std_at_truth"]["t0"] = float("inf")
    # plume 0's error now counts as infinite: the median of (inf, 2.0) is inf
    assert fam.versus_baseline(records)["0.1"]["greedy"]["median"]["t0"] == float("inf")


@pytest.mark.slow
def test_family_quick_form_engages_and_estimates_within_3_std(tmp_path):
    """Oracle: the issue's targets on a small family (3 plumes, noise 0.1, 1000 steps, greedy and
    the lawnmower baseline): the D-optimal phase engaged in every greedy mission, and every
    parameter of every greedy mission is within 3 CRLB stds at the truth (stated threshold: 3 of
    3; the full study measures the shares over 30 plumes at two noise levels)."""
    from optsample.study import load_study, run_study

    study = load_study("problem1_family", ["family.n_plumes=3", "noise_levels=[0.1]",
                                           "strategies=[greedy, lawnmower]", "figures=false"])
    res = run_study(study, tmp_path, workers=1)
    g = res["groups"]["0.1"]["greedy"]
    assert g["n_runs"] == 3
    assert g["engaged_share"] == 1.0
    assert g["within_share"] == 1.0
    assert res["groups"]["0.1"]["lawnmower"]["engaged_share"] == 0.0
