"""The surrogate on the room's wall: the boundary parametrisation, its Jacobian, the search along
the wall and the trust rule's delta-method CRLB."""

from __future__ import annotations

import functools
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optsample.errors import ConfigError
from optsample.estimation.trust import TrustRule
from optsample.experiments import problem2
from optsample.models import plume_model
from optsample.models.surrogate import Boundary, boundary_point, wall_jet_profiles
from optsample.world.region import Region

ROOM = ((0.0, 0.0), (200.0, 0.0), (200.0, 120.0), (0.0, 120.0))


@functools.cache
def _casadi_wall():
    sym = ca.SX.sym("s")
    return ca.Function("b", [sym], list(boundary_point(Boundary.of(ROOM), sym)))


def _model():
    return plume_model("surrogate", inlet_width=16.0, inlet_speed=0.5, viscosity=0.5,
                       diffusivity=0.5, boundary=ROOM)


@settings(max_examples=200, deadline=None)
@given(st.floats(-5000.0, 5000.0, allow_nan=False))
def test_inlet_never_leaves_the_wall(s):
    """Oracle: a property of the parametrisation. For any real s (any estimate a solver can
    return) the inlet B(s) lies on the rectangle's outline (on one of its four edges, inside the
    closed room), and the normal is the unit inward normal of that edge; numpy and CasADi agree."""
    wall = Boundary.of(ROOM)
    (p,), (n,) = boundary_point(wall, np.array([s]))
    x, y = p
    assert -1e-9 <= x <= 200 + 1e-9 and -1e-9 <= y <= 120 + 1e-9
    on = [abs(y) < 1e-7, abs(x - 200) < 1e-7, abs(y - 120) < 1e-7, abs(x) < 1e-7]
    assert any(on)
    inward = {0: (0, 1), 1: (-1, 0), 2: (0, -1), 3: (1, 0)}
    assert any(np.allclose(n, inward[k]) for k in range(4) if on[k])
    np.testing.assert_allclose([float(v) for v in _casadi_wall()(s)], [x, y, *n], atol=1e-9)


def test_clockwise_outline_is_reversed_and_bad_outline_is_config_error():
    """Oracle: the shoelace area's sign. A clockwise list walks the same counter-clockwise
    polygon; fewer than 3 corners or a repeated corner is a one-line ConfigError."""
    cw = Boundary.of(ROOM[::-1])
    assert cw.perimeter == pytest.approx(640.0)
    np.testing.assert_allclose(cw.normals[:, 0] * cw.tangents[:, 1]
                               - cw.normals[:, 1] * cw.tangents[:, 0], -1.0)  # n = t turned +90
    with pytest.raises(ConfigError, match="at least 3"):
        Boundary.of([(0, 0), (1, 0)])
    with pytest.raises(ConfigError, match="repeats a corner"):
        Boundary.of([(0, 0), (1, 0), (1, 0), (0, 1)])


@pytest.mark.parametrize("s", [30.0, 255.0, 410.0, 600.0])  # one point on each edge, off corners
def test_wall_model_jacobian_against_central_differences(s):
    """Oracle: central differences of model.value (step 1e-4 of each parameter's scale). The
    CasADi Jacobian of (s, q0, background) agrees to 1e-6 relative, away from the corners where
    the normal jumps."""
    model = _model()
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(4, 196, 40), rng.uniform(4, 116, 40), np.zeros(40)])
    theta = np.array([s, 80.0, 0.2])
    jac = model.jacobian(q, theta)
    for i, h in enumerate((1e-3, 1e-3, 1e-5)):
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        fd = (model.value(q, tp) - model.value(q, tm)) / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())


def test_wall_model_is_the_free_surrogate_at_the_wall_point():
    """Oracle: a second form of the same model. The wall model at s equals the free surrogate
    (x0, y0, direction, q0) at the point B(s) with the inward normal's angle, plus the background;
    the numpy evaluator wall_jet_profiles equals model.value at unit rate."""
    wall_m = _model()
    free_m = plume_model("surrogate", inlet_width=16.0, inlet_speed=0.5, viscosity=0.5,
                         diffusivity=0.5)
    rng = np.random.default_rng(1)
    xy = np.column_stack([rng.uniform(0, 200, 30), rng.uniform(0, 120, 30)])
    q = np.column_stack([xy, np.zeros(30)])
    for s in (40.0, 250.0, 500.0):
        (p,), (n,) = boundary_point(Boundary.of(ROOM), np.array([s]))
        free = free_m.value(q, [p[0], p[1], np.arctan2(n[1], n[0]), 90.0])
        np.testing.assert_allclose(wall_m.value(q, [s, 90.0, 0.3]), free + 0.3, rtol=1e-10)
    G = wall_jet_profiles(wall_m, xy, [40.0, 250.0])
    np.testing.assert_allclose(G[1], wall_m.value(q, [250.0, 1.0, 0.0]), rtol=1e-10, atol=1e-15)


def test_search_along_the_wall_finds_the_inlet_of_its_own_model():
    """Oracle: the generating parameters. Samples of the wall model itself (noise 1e-3) near a
    true inlet at s = 150 m: the search and the fit started from it recover s within 1 m and q0,
    background within 5 %, from a warm start on the opposite wall."""
    from optsample.estimation import Estimator

    model = _model()
    truth = np.array([150.0, 80.0, 0.1])
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(100, 196, 200), rng.uniform(4, 116, 200), np.zeros(200)])
    y = model.value(q, truth) + rng.normal(0, 1e-3, 200)
    est = problem2.WallSearchEstimator(
        Estimator(model, noise_std=1e-3, bounds={"q0": (0, np.inf), "background": (0, np.inf)}),
        model, 4.0)
    e = est.fit(q, y, np.array([450.0, 10.0, 0.0]))
    assert e.success
    assert abs(e.theta[0] - 150.0) < 1.0
    np.testing.assert_allclose(e.theta[1:], truth[1:], rtol=0.05)


def test_linear_least_squares_with_signs_against_a_direct_solve():
    """Oracle: scipy.optimize.lsq_linear with bounds (0, inf) on the same problems, including
    ones where the free solution has a negative q0 or background."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(5)
    G = rng.uniform(0, 1, (6, 50))
    for y in (G[0] * 2 + 0.3 + rng.normal(0, 0.01, 50), 0.5 - G[1] * 0.4, G[2] * 3 - 0.5):
        q0, b, rss = problem2.WallSearchEstimator.linear(G, y)
        for k in range(len(G)):
            ref = lsq_linear(np.column_stack([G[k], np.ones(50)]), y, bounds=(0, np.inf))
            assert rss[k] == pytest.approx(2 * ref.cost, rel=1e-8, abs=1e-12)
            np.testing.assert_allclose([q0[k], b[k]], ref.x, atol=1e-6)


def test_trust_rule_sees_the_wall_point_and_its_delta_method_std():
    """Oracle: the delta method by hand and the chi-square quantile chi2(0.999, 100) = 149.45.
    On the bottom edge (tangent +x) a std of s of 2 m is a std of x0 of 2 m and of y0 of 0 m,
    trusted below the 8 m formation size; std 9 m is not; the residual test counts
    n - 3 degrees of freedom (the model's 3 parameters)."""
    model = _model()
    sm = problem2.SourceMap(model)
    assert sm.names == ("x0", "y0", "q0", "background")
    np.testing.assert_allclose(sm.position([50.0, 1.0, 0.0]), [50.0, 0.0])
    grid = Region.rectangle(200.0, 120.0, []).rasterise(2.0).inflate(8.0)
    seeker = problem2.TrustSeeker(grid, sm.names, speed=1.0, Ts=1.0, tau=4.0, advance_radius=0.5,
                                  j_min=0.0, source_map=sm, rule=TrustRule("localised", alpha=1e-3),
                                  model=model, formation_size=8.0)
    theta = np.array([50.0, 80.0, 0.1])

    def est(std_s, cost):
        return SimpleNamespace(theta=theta, covariance=np.diag([std_s**2, 1.0, 1e-4]), cost=cost,
                               n_samples=103)

    ctx = lambda e: SimpleNamespace(estimate=e, logdet_fim=0.0)  # noqa: E731
    th, cov = sm.transform(theta, np.diag([4.0, 1.0, 1e-4]))
    np.testing.assert_allclose(th, [50.0, 0.0, 80.0, 0.1])
    np.testing.assert_allclose(np.diag(cov), [4.0, 0.0, 1.0, 1e-4])
    assert seeker.trusted(ctx(est(2.0, 70.0)))
    assert not seeker.trusted(ctx(est(2.0, 80.0)))  # 2 cost 160 > 149.45 at 100 dof
    assert not seeker.trusted(ctx(est(9.0, 70.0)))
    target = seeker.target_of(theta, np.array([100.0, 60.0]))
    # the wall point (50, 0) moved into the free space of the 8 m no-fly margin, straight up
    assert abs(target[0] - 50.0) <= 2.0 and 8.0 <= target[1] <= 12.0
