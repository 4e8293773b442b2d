"""Failures that surface: which errors a mission catches, the data-dependent errors of the fit, the
command line's exit statuses, and the one rule for Ipopt's "Solved_To_Acceptable_Level".

Each test names its oracle in its docstring.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from optsample import cli
from optsample.errors import ConfigError, DataError, SolverError
from optsample.estimation import Estimator
from optsample.mission import FitPolicy, mission
from optsample.models import plume_model
from optsample.models.base import build_model
from optsample.planning.base import Hold
from optsample.planning.horizon import HorizonPlanner
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.solver_status import IPOPT_ACCEPTABLE, converged
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])
MODEL = plume_model("advection-diffusion-2d")
FIELD = ImpulsePlumeField(*TRUTH)
CTRL = FormationController(Formation.square(6.0), CommunicationGraph.ring(4), gamma=1.0, alpha=1.0,
                           k=0.5, d=0.5, v_max=2.0, omega_max=3.0)
REGION = Region.rectangle(160.0, 160.0)
#: Ipopt options that make it stop at the acceptable level after one iteration: the tolerance
#: cannot be met, every acceptable tolerance is met at once.
LAX = {"tol": 1e-30, "acceptable_tol": 1e30, "acceptable_iter": 1, "acceptable_dual_inf_tol": 1e30,
       "acceptable_constr_viol_tol": 1e30, "acceptable_compl_inf_tol": 1e30,
       "acceptable_obj_change_tol": 1e30}


def _samples(n=200, seed=0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(60, 100, (n, 2))
    t = rng.uniform(200, 400, n)
    return np.column_stack([xy, t]), FIELD.concentration(xy, t) + rng.normal(0, 0.1, n)


def test_t0_bounds_the_data_rule_out_are_a_data_error():
    """Oracle: specification (errors.py): t0 bounds that start after the first sample that sees the
    plume are a condition of the data: DataError, a SolverError and not a ConfigError."""
    q, y = _samples()
    est = Estimator(MODEL, noise_std=0.1, bounds={"t0": (250.0, 300.0)})
    with pytest.raises(DataError, match="leave no release time") as info:
        est.fit(q, y, TRUTH * np.array([1, 1, 1, 1, 1, 1, 9]))
    assert isinstance(info.value, SolverError) and not isinstance(info.value, ConfigError)


def test_mission_logs_a_data_error_as_a_failed_fit_and_carries_on():
    """Oracle: specification (a solver failure inside a mission keeps the previous estimate and
    is logged): with t0 bounds the data contradict, every fit raises DataError; the mission runs
    to its end with the prior, and each fit has status "error" with the reason in its message."""
    est = Estimator(MODEL, noise_std=0.1, bounds={"t0": (250.0, 300.0)})
    log = mission(field=FIELD, model=MODEL, planner=Hold(), controller=CTRL, start=(80.0, 80.0),
                  theta0=PRIOR * np.array([1, 1, 1, 1, 1, 1, 7.5]), noise_std=0.1, Ts=1.0,
                  n_steps=20, rng=np.random.default_rng(0), estimator=est,
                  fit=FitPolicy(every=10), region=REGION, t_start=200.0, substeps=2)
    assert [f.status for f in log.fits] == ["error", "error"]
    assert all("DataError" in f.message and "no release time" in f.message for f in log.fits)
    np.testing.assert_array_equal(log.final_theta, PRIOR * np.array([1, 1, 1, 1, 1, 1, 7.5]))
    assert log.status_counts()["fit_status_counts"] == {"error": 2}
    assert log.n_steps == 20


def test_measured_wind_needs_an_estimator_with_wind():
    """Oracle: specification (chosen behaviour): wind="measured" with an estimator that has no
    ``wind`` attribute is a ConfigError before the first step (it used to swap in a default fit)."""
    class NoWind:
        def fit(self, q, y, theta0):  # pragma: no cover - never reached
            raise AssertionError

    with pytest.raises(ConfigError, match="wind='measured' needs an estimator with a 'wind'"):
        mission(field=FIELD, model=MODEL, planner=Hold(), controller=CTRL, start=(80.0, 80.0),
                theta0=PRIOR, noise_std=0.1, Ts=1.0, n_steps=5, rng=np.random.default_rng(0),
                estimator=NoWind(), wind="measured", region=REGION)


@pytest.mark.parametrize("exc, status", [(ConfigError("x must be > 0, got -1"), 2),
                                         (DataError("fit needs at least 7 finite samples"), 1),
                                         (SolverError("no convergence"), 1)])
def test_cli_exit_status(monkeypatch, capsys, exc, status):
    """Oracle: specification (errors.py): bad input exits 2, a failure at run time (a solver's or
    the data's) exits 1, each with one line on stderr."""
    def boom(args):
        raise exc

    monkeypatch.setattr(cli, "_dispatch", boom)
    assert cli.main(["demo"]) == status
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(exc) in err


def test_acceptable_level_is_not_convergence():
    """Oracle: the stated rule (optsample.solver_status): CasADi flags Ipopt's acceptable stop as
    success, the rule does not; sqpmethod's Solve_Succeeded with success False has converged."""
    assert not converged({"return_status": IPOPT_ACCEPTABLE, "success": True})
    assert converged({"return_status": "Solve_Succeeded", "success": True})
    assert converged({"return_status": "Solve_Succeeded", "success": False})
    assert not converged({"return_status": "Maximum_Iterations_Exceeded", "success": False})


def test_estimator_reports_acceptable_level_as_a_failed_fit():
    """Oracle: the stated rule, end to end: an Ipopt fit told to stop at the acceptable level after
    one iteration returns success False with the status in the message (the same fit with the
    default options converges: the failure is the status, not the data)."""
    q, y = _samples()
    start = TRUTH * 1.05
    lax = Estimator(MODEL, noise_std=0.1, method="ipopt", ipopt_options=LAX).fit(q, y, start)
    assert not lax.success and lax.message == IPOPT_ACCEPTABLE
    ok = Estimator(MODEL, noise_std=0.1, method="ipopt").fit(q, y, start)
    assert ok.success and ok.message == "Solve_Succeeded"


def test_horizon_plan_at_acceptable_level_is_used_only_as_a_feasible_improvement():
    """Oracle: the stated rule, end to end: a horizon solve stopped at the acceptable level counts
    as unconverged, so its plan is used only when feasible and better than its start, and the
    status says so; a one-parameter bump model keeps the NLP small."""
    def body(q, theta, wind):
        return theta[0] * ca.exp(-((q[0] - 50) ** 2 + (q[1] - 40) ** 2) / (2 * 12.0 ** 2))

    bump = build_model(name="bump", param_names=("A",), q_names=("x", "y", "t"),
                       wind_names=("Vx", "Vy"), expression=body, equation="test bump",
                       typical_scale=(1.0,))
    hp = HorizonPlanner(bump, Formation.from_offsets([[0.0, 0.0]]), horizon=4, Ts=5.0,
                        noise_std=0.5, v_max=1.0, omega_max=0.3, effort_weight=0.0,
                        solver_options={"ipopt": {"ipopt." + k: v for k, v in LAX.items()}})
    hp.reset()
    sol = hp.solve(np.array([30.0, 30.0, 0.7]), 0.0, np.array([2.0]), np.zeros((1, 1)))
    assert sol.status.startswith(IPOPT_ACCEPTABLE)
    assert sol.success == sol.status.endswith("(accepted: feasible improvement)")
    assert sol.success and sol.objective > sol.info["objective_start"]
