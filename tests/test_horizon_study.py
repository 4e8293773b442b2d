"""Tests of the greedy_vs_horizon study (optsample.experiments.greedy_vs_horizon, issue 6).

A small configuration: the start (20, 20), 135 steps of 5 s (the shared sweep hands over to the
planners at step ~117), greedy against horizon-5. Each test names its oracle.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from optsample import study as study_mod
from optsample.errors import ConfigError
from optsample.experiments import greedy_vs_horizon as gvh

STUDY = Path(__file__).resolve().parents[1] / "studies" / "greedy_vs_horizon.yaml"
SMALL = ["starts=[[20.0, 20.0]]", "seeds=1", "mission.steps=135", "horizons=[5]"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("gvh")
    st = study_mod.load_study(str(STUDY), SMALL)
    res = study_mod.run_study(st, out, workers=1)
    return res, out


def test_results_agree_with_runs_and_logs(results):
    """Oracle: a second computation. The per-strategy summaries are recomputed from the per-run
    records (medians of the final relative errors) and the per-run records from the .npz logs
    (final estimate against the truth; planner modes)."""
    res, out = results
    assert res["strategies"] == ["greedy", "horizon-5"]
    truth = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
    for s in res["strategies"]:
        runs = [r for r in res["runs"] if r["strategy"] == s]
        assert len(runs) == 1
        row = res["by_strategy"][s]
        for p in gvh.PARAMS:
            assert row["final_rel_error"][p]["median"] == pytest.approx(
                float(np.median([r["final_rel_error"][p] for r in runs])))
        log = np.load(out / f"log_{s}_start0_seed0.npz")
        theta = log["theta_hat"][-1]
        rel = np.abs(theta - truth) / np.abs(truth)
        np.testing.assert_allclose([runs[0]["final_rel_error"][p] for p in gvh.PARAMS], rel)
        modes = list(log["modes"])
        own = "greedy" if s == "greedy" else "horizon"
        assert modes.count(own) == runs[0]["own_mode_steps"] > 0
        assert modes.count("sweep") + runs[0]["planner_steps"] == len(modes)
        assert row["plan_time_s"]["n_steps"] == runs[0]["planner_steps"]
    for name in res["figures"]:
        assert (out / name).stat().st_size > 0
    json.dumps(res)  # plain JSON


def test_formation_stays_in_region(results):
    """Oracle: Region.contains on every logged sensor position and reference of both strategies
    (the region is [0, 160]^2 in the study)."""
    from optsample.world.region import Region

    _, out = results
    region = Region.rectangle(160.0, 160.0)
    for s in ("greedy", "horizon-5"):
        log = np.load(out / f"log_{s}_start0_seed0.npz")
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
    gvh.validate(q)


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
