"""The static_vs_moving study: static D-optimal networks against the moving formations."""

from __future__ import annotations

import numpy as np
import pytest

from optsample import ConfigError
from optsample.experiments import static_vs_moving as svm
from optsample.study import RunContext, load_study


def _tiny(tmp_path):
    study = load_study("static_vs_moving", ["mission.steps=24", "mission.Ts=25.0", "static.grid=7",
                                            "static.ed_samples=2", "seeds=1", "horizons=[5]",
                                            "starts=[[70.0, 70.0]]"], quick=True)
    return study.config, RunContext(out=tmp_path, workers=1)


@pytest.mark.slow
def test_study_runs_and_static_networks_are_rank_deficient(tmp_path):
    """Oracles: (1) structure: every strategy has as many samples as the formation has agents
    times the steps; (2) identifiability: a fixed sensor's time series of (3.7) depends on the
    parameters only through the amount, t0 and r^T D^-1 r, so 4 fixed sensors give a FIM of rank
    at most 2 + 4 = 6 < 7 (log det -inf), whatever the design; (3) the approximate designs pass
    the Kiefer-Wolfowitz check (gap < 1e-6)."""
    cfg, ctx = _tiny(tmp_path)
    res = svm.run(cfg, ctx)
    assert res["strategies"] == ["greedy", "horizon-5", "static-prior", "static-ed", "static-truth"]
    for s, row in res["by_strategy"].items():
        assert row["n_samples"] == 4 * 24, s
    for name in svm.STATIC:
        row = res["by_strategy"][name]
        assert row["fim_rank_at_truth"] <= 6
        assert res["networks"][name]["equivalence_relative_gap"] < 1e-6
        assert len(res["networks"][name]["positions"]) == 4
        assert np.isfinite(row["final_logdet_fim_ridge_at_truth"]["median"])
    assert (tmp_path / "log_greedy_start0_seed0.npz").exists()
    text = svm.summary(res)
    assert "static-truth" in text and "log det" in text


def test_bad_static_section():
    """Property: bad input is a one-line ConfigError naming the field."""
    with pytest.raises(ConfigError, match="static.grid"):
        load_study("static_vs_moving", ["static.grid=1"])
    with pytest.raises(ConfigError, match="static.networks"):
        load_study("static_vs_moving", ["static.networks=[moving]"])
    with pytest.raises(ConfigError, match="static.margin"):
        load_study("static_vs_moving", ["static.margin=100"])
