"""The greedy D-optimal planner (6.5)-(6.6) and the simple planners beside it."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.estimation import fisher_information, logdet_spd, parameter_scale, scale_fim
from optsample.mission import PlanContext
from optsample.models import plume_model
from optsample.planning import greedy as greedy_mod
from optsample.planning.base import ExploreThenExploit, Hold, Lawnmower, lawnmower_waypoints
from optsample.planning.greedy import GreedyDOptimal, saturate
from optsample.robots import CommunicationGraph, Formation, FormationController

MODEL = plume_model("advection-diffusion-2d")
THETA = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
SIGMA = 0.1
REGULARISATION = 1e-6


def _past(rng, n=40):
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n),
                         rng.uniform(400, 700, n)])
    return fisher_information(MODEL, q, THETA, noise_std=SIGMA)


def _J_numpy(form, chi, heading, F_past, t):
    """Second implementation of the criterion: numpy FIM (6.2) of the formation's next samples,
    scaled, plus the regularisation, log det by Cholesky."""
    q = np.column_stack([form.positions(np.asarray(chi, float), heading), np.full(form.n_agents, t)])
    F = F_past + fisher_information(MODEL, q, THETA, noise_std=SIGMA)
    s = parameter_scale(MODEL, THETA)
    return logdet_spd(scale_fim(F, s) + REGULARISATION * np.eye(7))[0]


@pytest.mark.parametrize("shape", ["square", "triangle", "line"])
@pytest.mark.parametrize("point", [0, 1, 2])
def test_gradient_matches_central_differences(shape, point):
    """Second method: the CasADi gradient of J equals central differences (h = 1e-4 m) of the
    numpy log det within 1e-6 relative (truncation ~h^2 J''' ~ 1e-8, rounding ~1e-12 / h)."""
    rng = np.random.default_rng(point)
    form = {"square": Formation.square(6.0), "triangle": Formation.triangle(8.0),
            "line": Formation.line(3, 4.0)}[shape]
    planner = GreedyDOptimal(MODEL, form, noise_std=SIGMA, epsilon=1.0, v_sat=1.0, Ts=1.0,
                             regularisation=REGULARISATION)
    F_past = _past(rng)
    chi = rng.uniform(60, 100, 2)
    heading = float(rng.uniform(-np.pi, np.pi))
    t = 720.0
    J, grad = planner.objective(chi, heading, THETA, F_past, t)
    assert J == pytest.approx(_J_numpy(form, chi, heading, F_past, t), rel=1e-10)
    h = 1e-4
    fd = np.array([(_J_numpy(form, chi + h * e, heading, F_past, t)
                    - _J_numpy(form, chi - h * e, heading, F_past, t)) / (2 * h)
                   for e in np.eye(2)])
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())


def test_saturation_rule_6_6():
    """Oracle (6.6): below v_sat the velocity is unchanged; at or above it keeps its direction and
    has norm v_sat."""
    np.testing.assert_array_equal(saturate(np.array([0.3, 0.4]), 1.0), [0.3, 0.4])
    v = saturate(np.array([3.0, 4.0]), 1.0)
    np.testing.assert_allclose(v, [0.6, 0.8])
    np.testing.assert_array_equal(saturate(np.zeros(2), 1.0), [0.0, 0.0])


def _ctx(chi, F_past, t=700.0, theta=THETA):
    form = Formation.square(6.0)
    ctrl = FormationController(form, CommunicationGraph.ring(4), gamma=1.0, alpha=1.0, k=0.5,
                               d=0.5)
    fleet = ctrl.initial_state(chi, 0.0, t)
    return PlanContext(t=t, step=0, centre=np.asarray(chi, float), heading=0.0, fleet=fleet,
                       sensor_xy=ctrl.sensor_positions(fleet), q=np.zeros((0, 3)), y=np.zeros(0),
                       theta_hat=theta, estimate=None, fim=F_past, wind_at_agents=np.zeros((4, 2)),
                       concentration_at_agents=np.zeros(4), trusted=True)


def test_plan_is_saturated_gradient_and_ascends():
    """Property: the planned velocity is epsilon * dJ/dchi saturated at v_sat (6.6), and a small
    step along it increases J (gradient ascent)."""
    rng = np.random.default_rng(5)
    F_past = _past(rng)
    form = Formation.square(6.0)
    for eps in (1e-4, 1e3):
        planner = GreedyDOptimal(MODEL, form, noise_std=SIGMA, epsilon=eps, v_sat=0.8, Ts=1.0,
                                 regularisation=REGULARISATION)
        chi = np.array([70.0, 85.0])
        d = planner.plan(_ctx(chi, F_past))
        _, g = planner.objective(chi, 0.0, THETA, F_past, 701.0)
        np.testing.assert_allclose(d.velocity, saturate(eps * g, 0.8), rtol=1e-12)
        assert np.linalg.norm(d.velocity) <= 0.8 + 1e-12
        step = 1e-3 * d.velocity / np.linalg.norm(d.velocity)
        assert _J_numpy(form, chi + step, 0.0, F_past, 701.0) > _J_numpy(form, chi, 0.0, F_past, 701.0)


def test_graph_is_built_once(monkeypatch):
    """Property (docs/design.md): the CasADi graph is built when the planner is made, never per
    step, and once for every planner of the same model, formation, noise and regularisation (a
    study makes one per mission)."""
    greedy_mod._cached_greedy_function.cache_clear()
    calls = []
    real = greedy_mod.greedy_function

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(greedy_mod, "greedy_function", counting)
    planner = GreedyDOptimal(MODEL, Formation.square(6.0), noise_std=SIGMA, epsilon=1.0,
                             v_sat=1.0, Ts=1.0)
    F_past = _past(np.random.default_rng(1))
    for k in range(5):
        planner.plan(_ctx([70.0 + k, 80.0], F_past, t=700.0 + k))
    assert len(calls) == 1
    again = GreedyDOptimal(MODEL, Formation.square(6.0), noise_std=SIGMA, epsilon=2.0,
                           v_sat=1.0, Ts=1.0)
    assert len(calls) == 1 and again.function is planner.function
    GreedyDOptimal(MODEL, Formation.square(8.0), noise_std=SIGMA, epsilon=1.0, v_sat=1.0, Ts=1.0)
    assert len(calls) == 2  # another formation: another graph
    assert planner.function.name() == "greedy_dopt"
    assert planner.function.name_in() == ["chi", "heading", "theta", "F_past", "scale", "t", "wind"]


def test_singular_past_information_stays_finite():
    """Property: with no information yet (F_past = 0, formation far from the plume) the regularisation keeps
    J and its gradient finite, so the planner never returns NaN."""
    planner = GreedyDOptimal(MODEL, Formation.square(6.0), noise_std=SIGMA, epsilon=1.0,
                             v_sat=1.0, Ts=1.0)
    d = planner.plan(_ctx([20.0, 20.0], np.zeros((7, 7)), t=100.0))
    assert np.all(np.isfinite(d.velocity))


@pytest.mark.parametrize("key", ["epsilon", "v_sat", "noise_std", "Ts", "regularisation"])
def test_bad_gains_raise(key):
    """Oracle: specification (docs/design.md): a non-positive gain raises ConfigError naming it."""
    kwargs = {"noise_std": SIGMA, "epsilon": 1.0, "v_sat": 1.0, "Ts": 1.0, "regularisation": 1e-6}
    kwargs[key] = 0.0
    with pytest.raises(ConfigError, match=key):
        GreedyDOptimal(MODEL, Formation.square(6.0), **kwargs)


@pytest.mark.parametrize("start", [(20.0, 20.0), (120.0, 20.0), (20.0, 120.0), (150.0, 150.0)])
def test_lawnmower_covers_the_rectangle(start):
    """Property: the sweep's lanes lie inside the bounds, are at most ``spacing`` apart, span the
    whole y range and each runs end to end in x (the first lane from the start's x to the farther
    end: both ends checked separately); consecutive waypoints move along one axis."""
    bounds = (10.0, 10.0, 150.0, 150.0)
    wp = lawnmower_waypoints(bounds, 30.0, start)
    assert np.all(wp[:, 0] >= 10 - 1e-9) and np.all(wp[:, 0] <= 150 + 1e-9)
    assert np.all(wp[:, 1] >= 10 - 1e-9) and np.all(wp[:, 1] <= 150 + 1e-9)
    lanes = np.unique(np.round(wp[:, 1], 9))
    assert lanes[0] == pytest.approx(10.0) and lanes[-1] == pytest.approx(150.0)
    assert np.diff(lanes).max() <= 30.0 + 1e-9
    far = 150.0 if abs(start[0] - 150.0) > abs(start[0] - 10.0) else 10.0
    for y in lanes:
        xs = wp[np.isclose(wp[:, 1], y), 0]
        lo, hi = (min(start[0], far), max(start[0], far)) if y == wp[0, 1] else (10.0, 150.0)
        assert xs.min() == pytest.approx(lo), y
        assert xs.max() == pytest.approx(hi), y
    steps = np.diff(wp, axis=0)
    assert np.all((np.abs(steps[:, 0]) < 1e-9) | (np.abs(steps[:, 1]) < 1e-9))


def test_explore_then_exploit_switches_once():
    """Property: the exploit planner takes over at the first trusted step and keeps it when trust
    is lost again."""
    sweep = Lawnmower((10.0, 10.0, 150.0, 150.0), 30.0, 1.0, 1.0)
    both = ExploreThenExploit(sweep, Hold())
    F = np.zeros((7, 7))
    ctx = _ctx([20.0, 20.0], F)
    import dataclasses

    untrusted = dataclasses.replace(ctx, trusted=False)
    assert both.plan(untrusted).mode == "sweep"
    assert both.plan(dataclasses.replace(ctx, step=4)).mode == "hold"
    assert both.switched_at == 4
    assert both.plan(dataclasses.replace(untrusted, step=5)).mode == "hold"
    both.reset()
    assert both.switched_at is None and both.plan(untrusted).mode == "sweep"
