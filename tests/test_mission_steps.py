"""Each step of the mission loop (optsample.mission) and the recorder (optsample.recorder) alone.

Each test names its oracle in its docstring.
"""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import SolverError
from optsample.estimation import Estimate, fisher_information, logdet_spd, parameter_scale, scale_fim
from optsample.mission import (
    Belief,
    FitPolicy,
    PlanContext,
    PlanDecision,
    fit_due,
    fit_once,
    fit_step,
    move_centre,
    move_fleet,
    plan_step,
    take_sample,
)
from optsample.models import plume_model
from optsample.recorder import FIT_STATUSES, FitRecord, MissionRecorder
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])
MODEL = plume_model("advection-diffusion-2d")
FIELD = ImpulsePlumeField(*TRUTH, velocity=(0.1, -0.05))
FORM = Formation.square(6.0)
CTRL = FormationController(FORM, CommunicationGraph.ring(4), gamma=1.0, alpha=1.0, k=0.5, d=0.5,
                           v_max=2.0, omega_max=3.0)
XY = FORM.positions(np.array([80.0, 80.0]), 0.0)


def _estimate(theta, success=True, cov_scale=1e-6, message="ok", cost=1.0):
    theta = np.asarray(theta, dtype=float)
    var = cov_scale * theta**2
    cov = np.diag(var)
    return Estimate(theta=theta, covariance=cov, covariance_residual=cov, success=success,
                    message=message, n_iter=3, cost=cost, method="stub", n_samples=10, n_dropped=0,
                    param_names=MODEL.param_names, fim=np.diag(1.0 / var))


class Scripted:
    """An estimator that answers from a list: an Estimate, or an exception to raise."""

    wind = np.zeros(2)

    def __init__(self, *answers):
        self.answers = list(answers)
        self.starts = []

    def fit(self, q, y, theta0):
        self.starts.append(np.asarray(theta0, dtype=float).copy())
        a = self.answers.pop(0)
        if isinstance(a, Exception):
            raise a
        return a


def _belief(n_steps=3, theta=PRIOR, detected=True):
    b = Belief.prior(MODEL, np.asarray(theta, float), np.zeros(2), detected=detected)
    rng = np.random.default_rng(0)
    for k in range(n_steps):
        b.add(take_sample(FIELD, XY, 200.0 + k, 0.1, rng), MODEL, 0.1, measured_wind=False,
              detect_level=np.inf)
    return b


def test_take_sample_is_truth_plus_noise_at_the_sensors():
    """Oracle: the field itself (second implementation) and the rng: with the same seed the
    noise is exactly rng.normal(0, sigma, n); q holds the positions and the time; the wind is
    the field's."""
    s = take_sample(FIELD, XY, 250.0, 0.3, np.random.default_rng(5))
    noise = np.random.default_rng(5).normal(0.0, 0.3, 4)
    np.testing.assert_allclose(s.y, FIELD.concentration(XY, 250.0) + noise, rtol=1e-12)
    np.testing.assert_array_equal(s.q, np.column_stack([XY, np.full(4, 250.0)]))
    np.testing.assert_allclose(s.wind, np.tile([0.1, -0.05], (4, 1)))


def test_belief_adds_samples_information_and_measured_wind():
    """Oracle: additivity of the FIM (6.2) over independent samples, computed in one call of
    fisher_information on all rows; the measured wind is the agents' mean; detection is a
    sample above the level."""
    b = Belief.prior(MODEL, PRIOR, np.zeros(2), detected=False)
    rng = np.random.default_rng(1)
    s1, s2 = (take_sample(FIELD, XY, t, 0.1, rng) for t in (300.0, 301.0))
    b.add(s1, MODEL, 0.1, measured_wind=True, detect_level=np.inf)
    assert not b.detected
    b.add(s2, MODEL, 0.1, measured_wind=True, detect_level=0.0)
    assert b.detected and b.q.shape == (8, 3) and b.y.shape == (8,)
    np.testing.assert_allclose(b.wind, [0.1, -0.05])
    F = fisher_information(MODEL, b.q, PRIOR, noise_std=0.1, wind=[0.1, -0.05])
    np.testing.assert_allclose(b.F, F, rtol=1e-10, atol=1e-300)


def test_belief_accept_reevaluates_the_fim_at_the_new_estimate():
    """Oracle: fisher_information of every sample at the accepted theta (6.2)."""
    b = _belief()
    b.accept(_estimate(TRUTH), MODEL, 0.1)
    np.testing.assert_array_equal(b.theta_hat, TRUTH)
    np.testing.assert_allclose(b.F, fisher_information(MODEL, b.q, TRUTH, noise_std=0.1),
                               rtol=1e-12)
    expected = logdet_spd(scale_fim(b.F, parameter_scale(MODEL, TRUTH)))[0]
    assert b.logdet() == expected


@pytest.mark.parametrize("step, n, detected, due", [(9, 3, True, True), (8, 3, True, False),
                                                     (9, 3, False, False), (9, 1, True, False)])
def test_fit_due_follows_the_schedule(step, n, detected, due):
    """Oracle: (6.1)'s schedule: after every p-th sample, once seen and with min_samples."""
    b = _belief(n_steps=n, detected=detected)
    assert fit_due(FitPolicy(every=10, min_samples=8), b, step) is due


def test_fit_once_keeps_the_lower_cost_admissible_start():
    """Oracle: specification of fit_once: warm start first, the global start while untrusted;
    the admissible result of lower cost wins and is trusted when its CRLB std is small."""
    gs = {"x_range": (0, 160), "y_range": (0, 160), "t0_range": (0, 60), "n_xy": 3, "n_t0": 2,
          "refine": 0}
    warm = _estimate(TRUTH * 1.01, cost=5.0)
    glob = _estimate(TRUTH, cost=2.0)
    b = _belief()
    rec, e = fit_once(MODEL, Scripted(warm, glob), FitPolicy(global_start=gs), b, step=9,
                      t=209.0, noise_std=0.1, measured_wind=False)
    assert e is glob and rec.start == "global" and rec.status == "accepted" and rec.trusted
    assert rec.cost == 2.0 and "warm: ok; global: ok" == rec.message


def test_fit_once_statuses_of_failures():
    """Oracle: the definitions of FIT_STATUSES: no convergence -> failed; converged but an
    infinite covariance -> rejected; SolverError -> error; the belief's estimate is untouched."""
    b = _belief()
    pol = FitPolicy()
    kw = dict(step=9, t=209.0, noise_std=0.1, measured_wind=False)
    failed, _ = fit_once(MODEL, Scripted(_estimate(TRUTH, success=False, message="stall")), pol,
                         b, **kw)
    rejected, _ = fit_once(MODEL, Scripted(_estimate(TRUTH, cov_scale=np.inf)), pol, b, **kw)
    error, _ = fit_once(MODEL, Scripted(SolverError("singular")), pol, b, **kw)
    assert [failed.status, rejected.status, error.status] == ["failed", "rejected", "error"]
    assert set(FIT_STATUSES) >= {failed.status, rejected.status, error.status}
    assert "stall" in failed.message and "not identifiable" in rejected.message
    assert "SolverError: singular" in error.message
    assert np.isnan(failed.theta).all() and not error.accepted
    np.testing.assert_array_equal(b.theta_hat, PRIOR)


def test_fit_once_with_measured_wind_fits_a_copy_carrying_it():
    """Oracle: specification: the caller's estimator is not modified; the copy has the wind."""
    seen = []

    class Spy(Scripted):
        def fit(self, q, y, theta0):
            seen.append(self.wind.copy())
            return super().fit(q, y, theta0)

    spy = Spy(_estimate(TRUTH))
    b = _belief()
    b.wind = np.array([0.3, 0.2])
    fit_once(MODEL, spy, FitPolicy(), b, step=9, t=209.0, noise_std=0.1, measured_wind=True)
    np.testing.assert_array_equal(seen[0], [0.3, 0.2])
    np.testing.assert_array_equal(spy.wind, [0.0, 0.0])


def test_fit_step_updates_the_belief_and_records_the_time():
    """Oracle: specification: an accepted fit replaces theta_hat and is recorded with its wall
    time; a failed one keeps theta_hat and loses trust; no fit when not due."""
    b = _belief()
    rec = MissionRecorder(4)
    kw = dict(t=209.0, noise_std=0.1, measured_wind=False)
    est = Scripted(_estimate(TRUTH), _estimate(TRUTH, success=False))
    assert fit_step(MODEL, est, FitPolicy(every=10), b, rec, step=8, **kw) == 0.0
    sec = fit_step(MODEL, est, FitPolicy(every=10), b, rec, step=9, **kw)
    assert sec > 0 and rec._fits[-1].wall_time_s == sec
    np.testing.assert_array_equal(b.theta_hat, TRUTH)
    assert b.trusted
    fit_step(MODEL, est, FitPolicy(every=10), b, rec, step=19, **kw)
    np.testing.assert_array_equal(b.theta_hat, TRUTH)
    assert not b.trusted and [f.status for f in rec._fits] == ["accepted", "failed"]


def _ctx():
    fleet = CTRL.initial_state(np.array([80.0, 80.0]))
    return PlanContext(t=0.0, step=0, centre=np.array([80.0, 80.0]), heading=0.0, fleet=fleet,
                       sensor_xy=XY, q=np.zeros((0, 3)), y=np.zeros(0), theta_hat=PRIOR,
                       estimate=None, fim=np.zeros((7, 7)), wind_at_agents=np.zeros((4, 2)),
                       concentration_at_agents=np.zeros(4))


def test_plan_step_checks_the_velocity():
    """Oracle: specification: a finite (2,) velocity passes; a NaN one is a planner bug."""
    class P:
        name = "p"

        def __init__(self, v):
            self.v = v

        def plan(self, ctx):
            return PlanDecision(np.asarray(self.v, float), mode="m", info={"n_iter": 4})

    dec, v, sec = plan_step(P([1.0, 2.0]), _ctx())
    np.testing.assert_array_equal(v, [1.0, 2.0])
    assert dec.mode == "m" and sec >= 0
    with pytest.raises(RuntimeError, match="returned velocity"):
        plan_step(P([np.nan, 0.0]), _ctx())


def test_move_centre_projects_into_the_region():
    """Oracle: geometry: inside -> unchanged; across the bottom wall -> slides along x; into the
    corner -> stays."""
    region = Region.rectangle(160.0, 160.0)
    chi = np.array([20.0, 3.5])
    c, pr = move_centre(CTRL, region, chi, chi + [1.0, 1.0], 0.0)
    np.testing.assert_array_equal(c, [21.0, 4.5])
    assert not pr
    c, pr = move_centre(CTRL, region, chi, chi + [1.0, -1.0], 0.0)
    np.testing.assert_array_equal(c, [21.0, 3.5])
    assert pr
    corner = np.array([3.5, 3.5])
    c, pr = move_centre(CTRL, region, corner, corner - 1.0, 0.0)
    np.testing.assert_array_equal(c, corner)
    assert pr
    c, pr = move_centre(CTRL, None, chi, chi - 50.0, 0.0)
    assert not pr and c[1] == chi[1] - 50.0


def test_move_fleet_follows_a_resting_reference():
    """Oracle: (4.8)/(5.7): with the reference at rest at the formation's own centre the fleet
    stays in formation (error at machine precision) and nothing saturates."""
    fleet = CTRL.initial_state(np.array([80.0, 80.0]))
    new, info, sat = move_fleet(CTRL, fleet, np.array([80.0, 80.0]), np.zeros(2), 0.0, 1.0, 5)
    assert new.t == pytest.approx(1.0) and not sat.any()
    np.testing.assert_allclose(CTRL.sensor_positions(new), XY, atol=1e-9)
    assert info.tracking_error.max() < 1e-9


def test_recorder_builds_the_log_and_counts_statuses():
    """Oracle: bookkeeping: two steps recorded give arrays of the documented shapes, the planner
    statuses per step, and status_counts counting them."""
    rec = MissionRecorder(2)
    agents = np.arange(2)
    z = np.zeros((2, 3))
    for k, info in enumerate([{"solver_status": "Solve_Succeeded", "n_iter": 7},
                              {"fallback": True, "solver_status": "Infeasible_Problem_Detected",
                               "fallback_reason": "Infeasible_Problem_Detected"}]):
        rec.state(float(k), z, z, np.zeros((2, 2)), [0.0, 0.0], agents)
        rec.step(agents=agents, wind=np.zeros((2, 2)), theta_hat=PRIOR, logdet_fim=0.0,
                 trusted=False, fit_time_s=0.0,
                 decision=PlanDecision(np.zeros(2), mode="horizon" if k == 0 else "greedy", info=info),
                 plan_time_s=0.0, velocity=np.zeros(2), velocity_applied=np.zeros(2),
                 projected=False, v=np.zeros(2), omega=np.zeros(2), saturated=np.zeros(2, bool),
                 tracking_error=np.zeros(2))
    rec.fit(FitRecord(step=1, t=1.0, n_samples=4, theta=PRIOR, covariance=np.eye(7),
                      success=False, accepted=False, trusted=False, message="x", start="",
                      n_iter=0, cost=np.nan, wall_time_s=0.0, status="failed"))
    rec.state(2.0, z, z, np.zeros((2, 2)), [0.0, 0.0], agents)
    log = rec.finish(param_names=MODEL.param_names, planner="p", heading=0.0, q=np.zeros((4, 3)),
                     y=np.zeros(4), theta0=PRIOR, wall_time_s=0.0, final_estimate=None)
    assert log.poses.shape == (3, 2, 3) and log.velocity.shape == (2, 2)
    np.testing.assert_array_equal(log.sample_step, [0, 0, 1, 1])
    np.testing.assert_array_equal(log.sample_agent, [0, 1, 0, 1])
    assert log.plan_status == ("Solve_Succeeded", "Infeasible_Problem_Detected")
    np.testing.assert_array_equal(log.plan_iterations, [7, -1])
    np.testing.assert_array_equal(log.plan_fallback, [False, True])
    assert log.plan_fallback_reason == ("", "Infeasible_Problem_Detected")
    assert log.status_counts() == {
        "n_plan_fallbacks": 1,
        "plan_status_counts": {"Infeasible_Problem_Detected": 1, "Solve_Succeeded": 1},
        "plan_fallback_reasons": {"Infeasible_Problem_Detected": 1},
        "fit_status_counts": {"failed": 1}}
    arrays = log.as_arrays()
    assert arrays["plan_status"].shape == (2,) and arrays["fit_status"].tolist() == ["failed"]
