"""Invariants of the closed loop :func:`optsample.mission.mission` and its stepper
:class:`optsample.mission.MissionRun`.

Most tests use a stub estimator (fast, and it can be told to fail); one uses the real one.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from optsample.errors import ConfigError, SolverError
from optsample.estimation import Estimate, Estimator, logdet_spd, parameter_scale, scale_fim
from optsample.mission import (
    FitPolicy,
    MissionLog,
    MissionRun,
    PlanDecision,
    mission,
    region_contains,
)
from optsample.models import plume_model
from optsample.planning.base import Hold
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])
MODEL = plume_model("advection-diffusion-2d")
FIELD = ImpulsePlumeField(*TRUTH)
FORM = Formation.square(6.0)
CTRL = FormationController(FORM, CommunicationGraph.ring(4), gamma=1.0, alpha=1.0, k=0.5, d=0.5,
                           v_max=2.0, omega_max=3.0)
REGION = Region.rectangle(160.0, 160.0)


class Constant:
    """Planner with a constant velocity."""

    def __init__(self, v):
        self.v = np.asarray(v, dtype=float)
        self.name = "constant"

    def plan(self, ctx):
        return PlanDecision(self.v.copy(), mode="constant")


class StubEstimator:
    """Returns a fixed estimate; fails (success False) on the calls listed in ``fail``; raises
    SolverError on the calls listed in ``boom`` and ``bug`` (default RuntimeError, a bug) on those
    in ``bugs``."""

    def __init__(self, theta, fail=(), boom=(), bugs=(), bug=RuntimeError):
        self.theta = np.asarray(theta, dtype=float)
        self.fail, self.boom, self.bugs, self.bug = set(fail), set(boom), set(bugs), bug
        self.calls = 0

    def fit(self, q, y, theta0):
        self.calls += 1
        if self.calls in self.boom:
            raise SolverError("solver blew up")
        if self.calls in self.bugs:
            raise self.bug("a bug in the estimator")
        ok = self.calls not in self.fail
        theta = self.theta * (1 + 1e-3 * self.calls)  # each success gives a new value
        cov = np.eye(7) * 1e-6 * theta**2
        return Estimate(theta=theta, covariance=cov, covariance_residual=cov, success=ok,
                        message="ok" if ok else "no convergence", n_iter=3, cost=1.0,
                        method="stub", n_samples=len(y), n_dropped=0,
                        param_names=MODEL.param_names, fim=np.linalg.inv(cov))


def _kwargs(planner=None, *, n_steps=30, estimator=None, fit=None, start=(80.0, 80.0), rng=0,
            noise_std=0.1, region=REGION, t_start=200.0, Ts=1.0):
    return dict(field=FIELD, model=MODEL, planner=planner or Hold(), controller=CTRL,
                start=start, theta0=PRIOR, noise_std=noise_std, Ts=Ts, n_steps=n_steps,
                rng=np.random.default_rng(rng), estimator=estimator or StubEstimator(TRUTH),
                fit=fit or FitPolicy(every=10), region=region, t_start=t_start, substeps=5)


def _run(planner=None, *, n_steps=30, estimator=None, fit=None, start=(80.0, 80.0), rng=0,
         noise_std=0.1, region=REGION, t_start=200.0, Ts=1.0):
    return mission(field=FIELD, model=MODEL, planner=planner or Hold(), controller=CTRL,
                   start=start, theta0=PRIOR, noise_std=noise_std, Ts=Ts, n_steps=n_steps,
                   rng=np.random.default_rng(rng),
                   estimator=estimator or StubEstimator(TRUTH), fit=fit or FitPolicy(every=10),
                   region=region, t_start=t_start, substeps=5)


def test_log_shapes_and_sample_bookkeeping():
    """Property: every agent samples once per step at its sensor point at t_start + k Ts, so the
    log holds n_agents * n_steps samples whose (x, y, t) equal the logged sensor positions/times."""
    log = _run(n_steps=25, Ts=2.0)
    assert isinstance(log, MissionLog)
    n = CTRL.n_agents
    assert log.n_samples == n * 25
    assert log.poses.shape == (26, n, 3) and log.velocity.shape == (25, 2)
    assert log.theta_hat.shape == (25, 7) and log.logdet_fim.shape == (25,)
    np.testing.assert_allclose(log.t, 200.0 + 2.0 * np.arange(26))
    for k in (0, 7, 24):
        rows = log.sample_step == k
        np.testing.assert_array_equal(log.q[rows, :2], log.sensor_xy[k])
        np.testing.assert_array_equal(log.q[rows, 2], np.full(n, log.t[k]))
        np.testing.assert_array_equal(log.sample_agent[rows], np.arange(n))


def test_log_is_frozen():
    """Property: the log is a frozen dataclass with read-only arrays."""
    log = _run(n_steps=5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        log.planner = "x"
    with pytest.raises(ValueError):
        log.y[0] = 1.0


def test_measurement_noise_statistics():
    """Oracle: y - truth(q) is N(0, sigma^2); over 2000 samples the sample std is within 6 % of
    sigma (the std of a sample std is sigma / sqrt(2 n) = 1.6 %, so 6 % is ~4 of those)."""
    log = _run(n_steps=500, noise_std=0.3)
    resid = log.y - FIELD.concentration(log.q[:, :2], log.q[:, 2])
    assert abs(np.std(resid) / 0.3 - 1) < 0.06
    assert abs(np.mean(resid)) < 4 * 0.3 / np.sqrt(len(resid))


def test_same_seed_same_log_and_other_seed_differs():
    """Property: randomness only through the explicit rng."""
    a, b, c = _run(rng=3), _run(rng=3), _run(rng=4)
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.array_equal(a.y, c.y)


def test_fits_run_every_p_samples_and_are_logged():
    """Property of (6.1): a fit after every p-th sample (steps p-1, 2p-1, ...), each with its
    covariance; the estimate changes only at fits."""
    log = _run(n_steps=35, fit=FitPolicy(every=10))
    assert [f.step for f in log.fits] == [9, 19, 29]
    assert all(f.covariance.shape == (7, 7) for f in log.fits)
    np.testing.assert_array_equal(log.theta_hat[:9], np.tile(PRIOR, (9, 1)))
    np.testing.assert_allclose(log.theta_hat[9], log.fits[0].theta)
    np.testing.assert_array_equal(log.theta_hat[10:19], np.tile(log.theta_hat[9], (9, 1)))


def test_failed_fit_keeps_previous_estimate_and_is_logged():
    """Oracle: specification (docs/design.md), checked with a stub estimator that fails on
    chosen calls: a solver that fails (or raises SolverError) inside the loop does not end the
    mission; the previous estimate is kept and the failure is logged with its status."""
    est = StubEstimator(TRUTH, fail={2}, boom={3})
    log = _run(n_steps=45, estimator=est, fit=FitPolicy(every=10))
    ok, failed, raised, ok2 = log.fits
    assert ok.success and ok.accepted
    assert not failed.success and not failed.accepted and "no convergence" in failed.message
    assert not raised.success and "solver blew up" in raised.message
    assert [f.status for f in log.fits] == ["accepted", "failed", "error", "accepted"]
    assert log.status_counts()["fit_status_counts"] == {"accepted": 2, "error": 1, "failed": 1}
    np.testing.assert_array_equal(log.theta_hat[29], ok.theta)  # kept over both failures
    assert ok2.success and not np.allclose(log.theta_hat[-1], ok.theta)
    assert log.n_fits_failed == 2
    assert log.n_steps == 45


def test_region_projection_keeps_formation_inside():
    """Property of the projection (Sec. 6.1): a planner pushing into the corner never moves the
    reference formation outside the region; the centre slides along the wall (x keeps moving
    after y is blocked) and the sensors stay within the tracking error of inside."""
    log = _run(Constant([0.5, -1.0]), start=(20.0, 20.0), n_steps=60,
               fit=FitPolicy(every=1000))
    for k in range(log.reference.shape[0]):
        assert region_contains(REGION, FORM.positions(log.reference[k], 0.0)).all()
    assert log.projected.any()
    assert log.reference[-1, 0] > 20.0 + 0.5 * 50  # slid along the bottom wall
    assert log.reference[:, 1].min() >= 3.0 - 1e-9  # square half-size 3 m from the wall
    assert log.sensor_xy[..., 1].min() > -0.5


def test_formation_tracks_reference():
    """Oracle (4.8)/(5.7): with a constant reference velocity the sensors converge to their
    formation positions; after the transient the error is below 5 cm (the gains' steady error
    for a 1 m/s ramp under the 0.2 s hold is ~a few mm)."""
    log = _run(Constant([1.0, 0.0]), start=(20.0, 80.0), n_steps=40, fit=FitPolicy(every=1000))
    err = np.linalg.norm(log.sensor_xy[-1] - FORM.positions(log.reference[-1], 0.0), axis=1)
    assert err.max() < 0.05


def test_detection_gate_skips_fits_on_noise():
    """Property: with detect_sigma, no fit runs while every sample is below the threshold (a
    formation far from a plume that has not been released yet sees only noise)."""
    log = _run(n_steps=30, start=(20.0, 20.0), t_start=0.0,
               fit=FitPolicy(every=5, detect_sigma=5.0))
    assert log.fits == ()
    assert np.all(log.y < 5 * 0.1)


@pytest.mark.parametrize("bug", [RuntimeError, ValueError, ConfigError, ZeroDivisionError])
def test_estimator_errors_other_than_solver_failures_raise(bug):
    """Oracle: specification (failures surface): only SolverError and success=False are solver
    failures; a ConfigError (bad input) or any other exception (a bug) in the estimator ends the
    mission instead of becoming a "failed fit"."""
    with pytest.raises(bug, match="a bug in the estimator"):
        _run(n_steps=25, estimator=StubEstimator(TRUTH, bugs={2}, bug=bug), fit=FitPolicy(every=10))


@pytest.mark.parametrize("kwargs, match", [
    ({"start": (1.0, 1.0)}, "outside the region"),
    ({"Ts": 0.0}, "Ts must be > 0"),
    ({"n_steps": 0}, "n_steps must be an integer >= 1"),
    ({"noise_std": -1.0}, "noise_std must be > 0"),
])
def test_bad_arguments_raise_config_error(kwargs, match):
    """Oracle: specification (house rules): bad input raises ConfigError naming the field."""
    with pytest.raises(ConfigError, match=match):
        _run(**kwargs)


def test_real_estimator_converges_near_the_source():
    """Second method: crossing the plume from a prior near the truth, the real Estimator's
    final estimate lies within 4 CRLB std of the truth for every parameter (a chi^2 bound that
    fails with probability < 1e-3 per parameter for an efficient estimator)."""
    est = Estimator(MODEL, noise_std=0.1)
    log = mission(field=FIELD, model=MODEL, planner=Constant([0.25, 0.05]), controller=CTRL,
                  start=(65.0, 76.0),
                  theta0=TRUTH * np.array([1.05, 0.95, 1.05, 1.05, 1, 1, 1]) + [0, 0, 0, 0, 1, -1, 2],
                  noise_std=0.1, Ts=1.0, n_steps=120, rng=np.random.default_rng(7),
                  estimator=est, fit=FitPolicy(every=20), region=REGION, t_start=300.0)
    final = log.fits[-1]
    assert final.success
    sd = np.sqrt(np.diag(final.covariance))
    assert np.all(np.abs(final.theta - TRUTH) < 4 * sd)
    assert np.isfinite(log.logdet_fim[-1])
    assert log.logdet_fim[-1] > log.logdet_fim[20]  # information grows with samples


class Recorder:
    """Planner that holds still and records the contexts it sees."""

    name = "recorder"

    def __init__(self):
        self.contexts = []

    def plan(self, ctx):
        self.contexts.append(ctx)
        return PlanDecision(np.zeros(2), mode="hold")


def test_measured_wind_reaches_the_fit_and_the_planner():
    """Property: with wind="measured" the model's wind is the mean wind the agents read (a uniform
    field here, so exactly its velocity), and the estimator is used with that wind."""
    field = ImpulsePlumeField(*TRUTH, velocity=(0.1, -0.05))
    stub = StubEstimator(TRUTH)
    stub.wind = np.zeros(2)
    rec = Recorder()
    log = mission(field=field, model=MODEL, planner=rec, controller=CTRL, start=(80.0, 80.0),
                  theta0=PRIOR, noise_std=0.1, Ts=1.0, n_steps=12, rng=np.random.default_rng(0),
                  estimator=stub, fit=FitPolicy(every=5), wind="measured", region=REGION,
                  t_start=200.0)
    np.testing.assert_allclose(rec.contexts[-1].wind_model, [0.1, -0.05])
    np.testing.assert_allclose(log.wind[-1], np.tile([0.1, -0.05], (4, 1)))
    assert len(log.fits) == 2 and all(f.success for f in log.fits)
    np.testing.assert_array_equal(stub.wind, [0.0, 0.0])  # the caller's estimator is untouched


TIMINGS = ("fit_time_s", "plan_time_s", "fit_wall_time_s")


def _same_log(a: MissionLog, b: MissionLog) -> list[str]:
    """The arrays of two logs that differ (timings aside)."""
    la, lb = a.as_arrays(), b.as_arrays()
    return [k for k in la if k not in TIMINGS and not np.array_equal(
        la[k], lb[k], equal_nan=la[k].dtype.kind in "fc")]


class Reads:
    """Constant drift that keeps what the planner sees of the log det and the FIM."""

    name = "reads"

    def __init__(self):
        self.seen = []

    def plan(self, ctx):
        self.seen.append((ctx.logdet_fim, ctx.fim, ctx.theta_hat))
        return PlanDecision(np.array([0.3, 0.1]), mode="drift")


def test_planner_sees_the_logged_logdet_of_the_scaled_fim():
    """Oracle (second method): logdet_spd(scale_fim(F, parameter_scale(theta_hat))) of the FIM
    and estimate the planner saw, bit for bit, equals both ``ctx.logdet_fim`` and the log's
    ``logdet_fim`` at every step, fits accepted on the way (-inf where singular)."""
    planner = Reads()
    log = mission(**_kwargs(planner, n_steps=40))
    assert sum(f.accepted for f in log.fits) >= 3
    seen = np.array([ld for ld, _, _ in planner.seen])
    expected = np.array([logdet_spd(scale_fim(F, parameter_scale(MODEL, th)))[0]
                         for _, F, th in planner.seen])
    np.testing.assert_array_equal(seen, log.logdet_fim)
    np.testing.assert_array_equal(expected, log.logdet_fim)
    assert np.isfinite(log.logdet_fim[-1]) and np.isneginf(log.logdet_fim[0])


def test_stepping_a_run_is_the_mission():
    """Oracle (second method): mission(); a MissionRun stepped by hand (sense and act apart for
    the first steps) gives the same log, timings aside, and the state moves on one step at a
    time."""
    full = mission(**_kwargs(Constant([0.4, -0.2]), n_steps=25))
    run = MissionRun(**_kwargs(Constant([0.4, -0.2]), n_steps=25))
    for k in range(25):
        assert run.state.k == k and not run.done
        if k < 5:
            run.sense()
            assert run.state.sensed is not None and run.state.sensed.t == 200.0 + k
            run.act()
        else:
            run.step()
    assert run.done and _same_log(run.log(), full) == []


def test_a_deep_copy_of_the_state_goes_on_as_the_run_would():
    """Oracle (second method): the uninterrupted run. A snapshot (deep copy of the state and the
    planner) taken between sense() and act() and stepped in another run on the same settings
    gives the same log; the original run, stepped after the copy, is not disturbed by it."""
    import copy

    class Stateless(StubEstimator):
        def fit(self, q, y, theta0):  # a new estimate per fit, from the data alone
            self.calls = len(y) // 4
            return super().fit(q, y, theta0)

    kw = dict(n_steps=30, fit=FitPolicy(every=5), estimator=Stateless(TRUTH))
    full = mission(**_kwargs(Constant([0.3, 0.2]), **kw))
    run = MissionRun(**_kwargs(Constant([0.3, 0.2]), **kw))
    for _ in range(12):
        run.step()
    run.sense()
    state, planner = copy.deepcopy((run.state, run.planner))
    while not run.done:
        run.step()
    other = MissionRun(**_kwargs(Constant([9.0, 9.0]), rng=99, **kw))
    other.state, other.planner = state, planner
    while not other.done:
        other.step()
    assert _same_log(run.log(), full) == [] and _same_log(other.log(), full) == []
    assert len({f.theta[0] for f in full.fits}) == len(full.fits) >= 5


def test_stepper_misuse_raises():
    """Property: sense twice, act before sense, a log before the end: RuntimeError naming the
    step (these are bugs of the caller, not bad input)."""
    run = MissionRun(**_kwargs(n_steps=2))
    with pytest.raises(RuntimeError, match="act\\(\\) at step 0 before sense"):
        run.act()
    run.sense()
    with pytest.raises(RuntimeError, match="sense\\(\\) at step 0"):
        run.sense()
    with pytest.raises(RuntimeError, match="log\\(\\) after 0 of 2 steps"):
        run.log()
    run.act()
    run.step()
    assert run.done and run.log().n_steps == 2
