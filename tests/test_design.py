"""Static optimal designs (optsample.design): approximate D / A / E designs, the equivalence check,
rounding and exchange."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from optsample import ConfigError
from optsample.design import (
    approximate_design,
    design_value,
    equivalence_check,
    exact_design,
    exchange,
    grid_points,
    point_information,
    reachable,
    round_design,
    sensor_information,
)
from optsample.design.criteria import information
from optsample.models import plume_model

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1


def _quadratic(n=11):
    x = np.linspace(-1.0, 1.0, n)
    f = np.column_stack([np.ones_like(x), x, x**2])
    return x, f[:, :, None] * f[:, None, :]


@pytest.fixture(scope="module")
def plume_candidates():
    model = plume_model("advection-diffusion-2d")
    xy = grid_points((20.0, 140.0), (20.0, 140.0), 7)
    times = np.arange(60) * 15.0
    return model, xy, sensor_information(model, xy, times, TRUTH, noise_std=0.1)


@pytest.mark.parametrize("method", ["multiplicative", "ipopt", "auto"])
def test_quadratic_regression_d_optimal(method):
    """Oracle: closed form. Quadratic regression on [-1, 1] (f = (1, x, x^2)): the D-optimal
    design is 1/3 on each of -1, 0, 1 (Kiefer & Wolfowitz 1959; Atkinson & Donev, Optimum
    Experimental Designs, Sec. 11.2), and its equivalence gap is 0."""
    x, M = _quadratic()
    d = approximate_design(M, "D", method=method)
    assert d.success
    assert x[d.support()].tolist() == [-1.0, 0.0, 1.0]
    np.testing.assert_allclose(d.weights[[0, 5, 10]], 1 / 3, atol=1e-6)
    eq = equivalence_check(M, d.weights)
    assert eq.bound == 3 and abs(eq.gap) < 1e-6
    # log det of the optimal moment matrix [[1, 0, 2/3], [0, 2/3, 0], [2/3, 0, 2/3]] = 4/27
    assert d.value == pytest.approx(np.log(4 / 27), abs=1e-8)


@pytest.mark.parametrize("kind, weights", [("A", [0.25, 0.5, 0.25]), ("E", [0.2, 0.6, 0.2])])
def test_quadratic_regression_a_and_e_optimal(kind, weights):
    """Oracle: closed forms (Pukelsheim, Optimal Design of Experiments, Sec. 9.12): for quadratic
    regression on [-1, 1] the A-optimal design is (1/4, 1/2, 1/4) and the E-optimal one
    (1/5, 3/5, 1/5) on (-1, 0, 1), lambda_min = 1/5."""
    x, M = _quadratic()
    d = approximate_design(M, kind)
    np.testing.assert_allclose(d.weights[[0, 5, 10]], weights, atol=1e-6)
    if kind == "E":
        assert d.value == pytest.approx(0.2, abs=1e-7)


def test_equivalence_gap_on_the_plume_model(plume_candidates):
    """Oracle: the Kiefer-Wolfowitz theorem (max_i trace(F^-1 M_i) = p at the D-optimum) on the
    plume model (3.7) at Table 7.1's parameters: fixed sensors, 60 sampling times each."""
    model, xy, M = plume_candidates
    d = approximate_design(M, "D")
    eq = equivalence_check(M, d.weights)
    assert eq.bound == model.n_params
    assert eq.gap < 1e-6
    # the maximum is reached on the support (equality there)
    np.testing.assert_allclose(eq.sensitivity[d.support(1e-3)], model.n_params, atol=1e-5)
    # a uniform design is not optimal: a positive gap, and the efficiency bound below 1
    u = equivalence_check(M, np.ones(len(xy)))
    assert u.gap > 1.0 and u.efficiency_bound < 1.0


def test_ed_design_and_point_candidates():
    """Oracle: the equivalence theorem for the ED criterion (mean over parameter samples of
    trace(F_s^-1 M_si) <= p, equality on the support), on (x, y, t) point candidates."""
    model = plume_model("advection-diffusion-2d")
    rng = np.random.default_rng(1)
    thetas = np.tile(TRUTH, (3, 1))
    thetas[:, 4:6] += rng.uniform(-10, 10, (3, 2))
    xy = grid_points((50.0, 110.0), (50.0, 110.0), 7)
    q = np.column_stack([np.repeat(xy, 4, axis=0), np.tile([200.0, 400.0, 600.0, 800.0], len(xy))])
    M = point_information(model, q, thetas, noise_std=0.1)
    assert M.shape == (3, len(q), 7, 7)
    d = approximate_design(M, "D")
    assert equivalence_check(M, d.weights).gap < 1e-6
    # the ED value is the mean of the samples' log dets (second computation)
    F = information(M, d.weights)
    assert d.value == pytest.approx(np.mean([np.linalg.slogdet(Fs)[1] for Fs in F]), rel=1e-10)


def _random_candidates(rng, m=6, p=3):
    f = rng.normal(size=(m, p))
    return f[:, :, None] * f[:, None, :]


def test_a_design_against_scipy():
    """Oracle: a second method, scipy.optimize.minimize (SLSQP) of trace(F(w)^-1) on the simplex,
    on small random rank-one candidates."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        M = _random_candidates(rng)
        d = approximate_design(M, "A")

        def f(w, M=M):
            return np.trace(np.linalg.inv(np.einsum("mab,m->ab", M, w)))

        r = minimize(f, np.full(len(M), 1 / len(M)), method="SLSQP", bounds=[(0, 1)] * len(M),
                     constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1}],
                     options={"ftol": 1e-14, "maxiter": 1000})
        assert r.success
        assert d.value == pytest.approx(r.fun, rel=1e-6)
        assert d.value <= r.fun * (1 + 1e-9)


def test_e_design_against_linprog():
    """Oracle: a second method. For p = 2, lambda_min(F) = min over unit v of v^T F v; with 7200
    directions v on the half circle, max t s.t. v_k^T F(w) v_k >= t is a linear programme
    (scipy.optimize.linprog) whose value exceeds the true E-optimum by at most ~1e-7 relative."""
    rng = np.random.default_rng(5)
    for _ in range(3):
        M = _random_candidates(rng, m=5, p=2)
        d = approximate_design(M, "E")
        ang = np.linspace(0.0, np.pi, 7200, endpoint=False)
        V = np.column_stack([np.cos(ang), np.sin(ang)])
        quad = np.einsum("ka,mab,kb->km", V, M, V)  # (K, m): v_k^T M_i v_k
        m = len(M)
        c = np.zeros(m + 1)
        c[-1] = -1.0
        A_ub = np.column_stack([-quad, np.ones(len(V))])
        res = linprog(c, A_ub=A_ub, b_ub=np.zeros(len(V)),
                      A_eq=np.r_[np.ones(m), 0.0][None], b_eq=[1.0],
                      bounds=[(0, None)] * m + [(None, None)], method="highs")
        assert res.success
        assert d.value == pytest.approx(-res.fun, rel=1e-5)
        assert d.value <= -res.fun * (1 + 1e-9) + 1e-12


def test_warm_start():
    """Property: a solve started at a previous optimum stays there and needs no more Ipopt
    iterations than a cold start."""
    x, M = _quadratic(21)
    cold = approximate_design(M, "A", method="ipopt")
    warm = approximate_design(M, "A", method="ipopt", w0=cold.weights)
    assert warm.n_iter <= cold.n_iter
    np.testing.assert_allclose(warm.weights, cold.weights, atol=1e-6)


@pytest.mark.parametrize("kind", ["D", "A", "E"])
def test_exchange_never_worse_than_its_start(plume_candidates, kind):
    """Property: Fedorov exchange only accepts improving swaps, so from any start (random here)
    the result's criterion is at least as good as the start's, checked by recomputing both."""
    model, xy, M = plume_candidates
    rng = np.random.default_rng(0)
    better = 1 if kind != "A" else -1
    for _ in range(4):
        start = rng.choice(len(xy), 4, replace=False)
        r = exchange(M, start, kind, distinct=True)
        v_start = design_value(M[start].sum(axis=0)[None], kind)
        v_end = design_value(M[r.indices].sum(axis=0)[None], kind)
        # E is an eigenvalue: resolved to ~1e-13 of the largest one (recomputed sums differ there)
        tol = 1e-13 * np.linalg.eigvalsh(M[r.indices].sum(axis=0))[-1] if kind == "E" else 1e-12
        assert r.start_value == pytest.approx(v_start, abs=tol) or not np.isfinite(v_start)
        assert r.value == pytest.approx(v_end, abs=tol)
        assert better * v_end >= better * v_start - tol
        assert len(set(r.indices.tolist())) == 4


def test_exact_design_and_reachability(plume_candidates):
    """Property: the exact design is at least as good as its rounded start and within the
    approximate optimum's bound (n times the approximate design's information is the best any
    n-point design can reach in log det: log det(F_exact) <= log det(n F(w*)))."""
    model, xy, M = plume_candidates
    d = exact_design(M, 4, "D", distinct=True)
    assert d.value >= d.start_value
    assert d.value <= d.approximate.value + model.n_params * np.log(4) + 1e-9
    # restricted to the candidates within 40 m of (20, 20): every chosen one is allowed
    allowed = np.hypot(xy[:, 0] - 20.0, xy[:, 1] - 20.0) <= 40.0
    r = exact_design(M, 4, "D", distinct=True, allowed=allowed)
    assert allowed[r.indices].all()
    q = np.array([[20.0, 20.0, 0.0], [30.0, 20.0, 5.0], [60.0, 20.0, 10.0], [20.0, 40.0, 20.0]])
    assert reachable(q, (20.0, 20.0), 2.0).tolist() == [True, True, False, True]


def test_round_design():
    """Oracle: Pukelsheim & Rieder's efficient rounding by hand: weights (1/3, 1/3, 1/3) and n = 4
    give ceil((4 - 1.5) / 3) = 1 each, then one more point: counts summing to 4."""
    idx = round_design([1 / 3, 1 / 3, 1 / 3, 0.0], 4)
    counts = np.bincount(idx, minlength=4)
    assert counts.sum() == 4 and counts[3] == 0 and sorted(counts[:3].tolist()) == [1, 1, 2]
    assert round_design([0.1, 0.5, 0.4], 2, distinct=True).tolist() == [1, 2]


def test_bad_input():
    """Property: bad input is a ConfigError naming the argument."""
    x, M = _quadratic()
    with pytest.raises(ConfigError, match="criterion"):
        approximate_design(M, "Q")
    with pytest.raises(ConfigError, match="multiplicative"):
        approximate_design(M, "E", method="multiplicative")
    with pytest.raises(ConfigError, match="w0"):
        approximate_design(M, "D", w0=np.ones(3))
    with pytest.raises(ConfigError, match="singular"):
        approximate_design(M[:2], "D")
    with pytest.raises(ConfigError, match="shape"):
        approximate_design(np.ones((3, 2)), "D")
    with pytest.raises(ConfigError, match="distinct"):
        exact_design(M, 20, distinct=True)
