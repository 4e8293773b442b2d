"""Tests of the greedy_vs_horizon study (optsample.experiments.greedy_vs_horizon).

The study's --quick form: the starts (20, 20) and (120, 20), one seed, 150 steps of 5 s (the shared
sweep hands over to the planners at step ~114), greedy against horizon-5 and horizon-10; about
50 s, so the tests that use it are marked slow. Each test names its oracle.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _quick_studies import quick_study

from optsample import study as study_mod
from optsample.config import validate_config
from optsample.errors import ConfigError
from optsample.experiments import greedy_vs_horizon as gvh

STUDY = Path(__file__).resolve().parents[1] / "studies" / "greedy_vs_horizon.yaml"

#: Stated margin of the headline claim: each horizon plan's final log det FIM at the truth exceeds
#: the greedy's on the same start and noise by at least this (a determinant e^3 ~ 20x larger).
#: Measured on the quick form: +6.6 to +10.9 (seed 0); on the full study (20 seeds x 3 starts)
#: the medians differ by 3.6 (N = 5) to 4.3 (N = 20).
LOGDET_MARGIN = 3.0


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """The quick study, run once per test session (tests/_quick_studies.py)."""
    cfg, out, res = quick_study(tmp_path_factory, "greedy_vs_horizon")
    return res, out, cfg


@pytest.mark.slow
def test_results_agree_with_runs_and_logs(results):
    """Oracle: a second computation. The per-strategy summaries are recomputed from the per-run
    records (medians of the final relative errors) and the per-run records from the .npz logs
    (final estimate against the truth; planner modes)."""
    res, out, cfg = results
    assert res["strategies"] == ["greedy", "horizon-5", "horizon-10"] == gvh.strategies(cfg)
    truth = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
    for s in res["strategies"]:
        runs = [r for r in res["runs"] if r["strategy"] == s]
        assert len(runs) == len(cfg["starts"]) == 2
        row = res["by_strategy"][s]
        for p in gvh.PARAMS:
            assert row["final_rel_error"][p]["median"] == pytest.approx(
                float(np.median([r["final_rel_error"][p] for r in runs])))
        for run in runs:
            log = np.load(out / f"log_{s}_start{run['start_index']}_seed0.npz")
            theta = log["theta_hat"][-1]
            rel = np.abs(theta - truth) / np.abs(truth)
            np.testing.assert_allclose([run["final_rel_error"][p] for p in gvh.PARAMS], rel)
            modes = list(log["modes"])
            own = "greedy" if s == "greedy" else "horizon"
            assert modes.count(own) == run["own_mode_steps"] > 0
            assert modes.count("sweep") + run["planner_steps"] == len(modes)
        assert row["plan_time_s"]["n_steps"] == sum(r["planner_steps"] for r in runs)
    for name in res["figures"]:
        assert (out / name).stat().st_size > 0
    json.dumps(res)  # plain JSON


@pytest.mark.slow
def test_horizon_plans_beat_the_greedy_one(results):
    """The headline claim on the quick study, each planner from its own start (the horizon
    planner's warm start and motion primitives, not the greedy plan). Oracle: the log det of the
    FIM at the TRUE parameters of each run's samples (a measure of the design alone, comparable
    between strategies on the same start and noise stream): every horizon run beats the greedy
    run of its start by LOGDET_MARGIN, and so do the medians. Each horizon plan planned itself
    (its own mode on some steps), so a planner that always failed over to the greedy step would
    not pass as a horizon plan."""
    res, _, cfg = results
    by = {(r["strategy"], r["start_index"]): r for r in res["runs"]}
    greedy = {i: by[("greedy", i)]["final_logdet_fim_at_truth"] for i in range(len(cfg["starts"]))}
    for s in res["strategies"][1:]:
        for i, g in greedy.items():
            r = by[(s, i)]
            assert r["own_mode_steps"] > 0, (s, i)
            assert r["final_logdet_fim_at_truth"] >= g + LOGDET_MARGIN, (s, i, r, g)
        med = res["by_strategy"][s]["final_logdet_fim_at_truth"]["median"]
        assert med >= res["by_strategy"]["greedy"]["final_logdet_fim_at_truth"]["median"] + LOGDET_MARGIN


@pytest.mark.slow
def test_formation_stays_in_region(results):
    """Oracle: Region.contains on every logged sensor position and reference of every strategy
    and start (the region is [0, 160]^2 in the study)."""
    from optsample.world.region import Region

    res, out, cfg = results
    region = Region.rectangle(160.0, 160.0)
    for s in res["strategies"]:
        for i in range(len(cfg["starts"])):
            log = np.load(out / f"log_{s}_start{i}_seed0.npz")
            assert region.contains(log["sensor_xy"].reshape(-1, 2)).all()
            assert region.contains(log["reference"]).all()


@pytest.mark.parametrize("override, field", [
    ("horizons=[0]", "horizons"),
    ("horizon.solver=snopt", "horizon.solver"),
    ("measurement.noise_std=-1", "measurement.noise_std"),
    ("starts=[[1.0, 1.0]]", "starts[0]"),
    ("plume.truth.Dxx=-0.07", "plume.truth"),
    ("horizon.accel_max=0", "horizon.accel_max"),
])
def test_bad_configuration_one_line(override, field):
    """Oracle: the contract — a bad value raises ConfigError whose single line names the field."""
    with pytest.raises(ConfigError) as exc:
        study_mod.load_study(str(STUDY), [override])
    msg = str(exc.value)
    assert field in msg and "\n" not in msg


def test_quick_form_is_smaller():
    """Oracle: the definition of --quick — fewer starts, seeds and steps, horizons <= 10."""
    st = study_mod.load_study(str(STUDY))
    q = gvh.quick(st.config)
    assert len(q["starts"]) < len(st.config["starts"])
    assert q["seeds"] == 1 and q["mission"]["steps"] <= st.config["mission"]["steps"]
    assert all(h <= 10 for h in q["horizons"]) and q["horizons"]
    validate_config(gvh.SCHEMA, q, gvh.CHECKS)


def test_time_to_tolerance_definitions():
    """Oracle: hand-worked example. Errors per step (rows) for two parameters, tolerance 0.05:
    every parameter is first within it at step 2 (t = 10 s), leaves at step 3, and stays within
    from step 4 (t = 20 s); a run that ends outside never settles."""
    t = np.arange(6) * 5.0
    rel = np.array([[0.5, 0.5], [0.04, 0.2], [0.01, 0.04], [0.06, 0.01], [0.01, 0.01],
                    [0.02, 0.03]])
    assert gvh._first_time_within(rel, t, 0.05) == 10.0
    assert gvh._settling_time(rel, t, 0.05) == 20.0
    assert gvh._settling_time(rel[:4], t[:4], 0.05) is None
    assert gvh._first_time_within(rel[:2], t[:2], 0.05) is None


def test_plot_plan_draws_the_planned_states():
    """Oracle: the figure's data — the centre line plot_plan draws is the solution's states."""
    import matplotlib

    matplotlib.use("Agg")
    from optsample.estimation import fisher_information
    from optsample.models import plume_model
    from optsample.planning.horizon import HorizonPlanner
    from optsample.plotting.horizon import plot_plan
    from optsample.robots import Formation

    model = plume_model("advection-diffusion-2d")
    theta = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
    form = Formation.square(6.0)
    hp = HorizonPlanner(model, form, horizon=4, Ts=5.0, noise_std=0.1, v_max=1.0, omega_max=0.2)
    q = np.column_stack([form.positions(np.array([70.0, 75.0]), 0.0), np.full(4, 600.0)])
    sol = hp.solve([70.0, 75.0, 0.0], 600.0, theta, fisher_information(model, q, theta,
                                                                        noise_std=0.1))
    ax = plot_plan(sol)
    np.testing.assert_allclose(np.column_stack(ax.lines[0].get_data()), sol.states[:, :2])
