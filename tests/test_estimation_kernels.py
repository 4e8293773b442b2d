"""The compiled kernels give the numbers of a second method: the written-out blocks those of
CasADi's map of the one-sample function (bit for bit), the global start's search with repeated
grid points evaluated once or with stored block sums those of a fresh search (bit for bit), and
the kernels' sums those formed in numpy from the model's own values and Jacobian."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from optsample.estimation import fisher_information, global_start, kernels
from optsample.estimation import start as start_mod
from optsample.estimation.fisher import fim_increment, noise_weights
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])  # Table 7.1
MODEL = plume_model("advection-diffusion-2d", normalisation="thesis")


def _samples(n, seed, noise=0.1):
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(50, 110, n), rng.uniform(50, 110, n),
                         np.sort(rng.uniform(0, 700, n))])  # some samples before the release
    y = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, noise, n)
    return q, y


def test_global_start_grid_with_repeated_points_equals_each_point_alone():
    """Oracle: each grid point's sums computed alone (a fresh block-sum cache, one column): a
    grid whose columns repeat (as a refined grid clipped at the search box does) gives the same
    sums at every column, bit for bit."""
    q, y = _samples(300, seed=9)
    w = np.full(y.size, 100.0)
    wind = np.zeros(2)
    rng = np.random.default_rng(2)
    base = np.repeat(PRIOR[:, None], 6, axis=1)
    base[4:6] = rng.uniform(40, 120, (2, 6))
    base[6] = rng.uniform(0, 60, 6)
    base[3] = 1.0
    thetas = base[:, [0, 1, 1, 2, 3, 0, 4, 5, 5, 5]]
    start_mod._block_sums.cache_clear()
    gy, gg = start_mod._grid_sums(MODEL, q, y, w, wind, thetas)
    for k in range(thetas.shape[1]):
        start_mod._block_sums.cache_clear()
        a, b = start_mod._grid_sums(MODEL, q, y, w, wind, thetas[:, [k]])
        assert a[0] == gy[k] and b[0] == gg[k]
    start_mod._block_sums.cache_clear()


SPEED_GRID = {"x_range": (0.0, 160.0), "y_range": (0.0, 160.0), "t0_range": (0.0, 60.0),
              "n_xy": 11, "n_t0": 4, "refine": 3}


@pytest.fixture(scope="module")
def data():
    """300 noisy samples over the region (2 full blocks of 128 and a partial one), times
    sorted as a mission's are."""
    rng = np.random.default_rng(3)
    n = 300
    q = np.column_stack([rng.uniform(50, 110, n), rng.uniform(50, 110, n),
                         np.sort(rng.uniform(100, 700, n))])
    y = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, 0.1, n)
    return q, y


def test_grid_costs_match_numpy_sums_of_the_basis(data):
    """Second method: the basis ``g = C(q; amount = 1)`` from the model's own function at every
    grid point and sample, the sums ``w y . g`` and ``w . g^2`` and the closed-form amount and
    cost formed in numpy. Every term of a sum is at most its largest, and 300 terms in another
    order differ by at most ~300 eps of the sum's scale, so 1e-12 of the largest cost (and 1e-10
    relative on the amount, a quotient of two such sums) bounds the difference."""
    q, y = data
    w = np.full(y.size, 1 / 0.01)
    rng = np.random.default_rng(0)
    thetas = np.repeat(PRIOR[:, None], 50, axis=1)
    thetas[4:6] = rng.uniform(40, 120, (2, 50))
    thetas[6] = rng.uniform(0, 60, 50)
    thetas[3] = 1.0
    start_mod._block_sums.cache_clear()
    amount, cost = start_mod._grid_costs(MODEL, q, y, w, np.zeros(2), thetas)
    G = np.column_stack([MODEL.value(q, thetas[:, k]) for k in range(thetas.shape[1])])
    gy, gg = (w * y) @ G, w @ G**2
    a_ref = np.where(gg > 0, np.maximum(gy / np.where(gg > 0, gg, 1.0), 0.0), 0.0)
    c_ref = 0.5 * (float(w @ y**2) - a_ref * (2 * gy - a_ref * gg))
    np.testing.assert_allclose(cost, c_ref, rtol=0, atol=1e-12 * np.abs(c_ref).max())
    np.testing.assert_allclose(amount, a_ref, rtol=1e-10, atol=0)


def test_reused_block_sums_give_the_same_start_as_a_fresh_search(data):
    """Property: a search on grown samples that reuses the block sums of a search on a prefix of
    them returns exactly (bit for bit) what a search with no stored sums returns; different
    samples in a stored block are not reused (a changed sample changes the answer like a fresh
    search)."""
    q, y = data
    start_mod._block_sums.cache_clear()
    global_start(MODEL, q[:200], y[:200], theta_ref=PRIOR, noise_std=0.1, **SPEED_GRID)
    grown = global_start(MODEL, q, y, theta_ref=PRIOR, noise_std=0.1, **SPEED_GRID)
    start_mod._block_sums.cache_clear()
    fresh = global_start(MODEL, q, y, theta_ref=PRIOR, noise_std=0.1, **SPEED_GRID)
    np.testing.assert_array_equal(grown, fresh)
    y2 = y.copy()
    y2[5] += 50.0  # a changed sample inside the first stored block
    changed = global_start(MODEL, q, y2, theta_ref=PRIOR, noise_std=0.1, **SPEED_GRID)
    start_mod._block_sums.cache_clear()
    changed_fresh = global_start(MODEL, q, y2, theta_ref=PRIOR, noise_std=0.1, **SPEED_GRID)
    np.testing.assert_array_equal(changed, changed_fresh)


@pytest.mark.parametrize("n", [1, 4, 33, 300])
def test_fisher_information_matches_the_jacobian_product(n):
    """Second method: ``J^T W J`` from the model's Jacobian in numpy, with per-sample noise and a
    wind. Both sum the same n products in another order: at most ~n eps relative to the scale
    ``sqrt(F_ii F_jj)`` of each entry (Cauchy-Schwarz), 1e-13 for n <= 300."""
    rng = np.random.default_rng(n)
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n), rng.uniform(40, 900, n)])
    sig = rng.uniform(0.05, 0.5, n)
    wind = np.array([0.3, -0.2])
    a = fisher_information(MODEL, q, TRUTH, noise_std=sig, wind=wind)
    jac = MODEL.jacobian(q, TRUTH, wind)
    b = jac.T @ (jac / sig[:, None] ** 2)
    d = np.sqrt(np.diag(b))
    assert np.max(np.abs(a - b) / np.outer(d, d)) < 1e-13


@pytest.mark.parametrize("n", [1, 4, 33])
def test_fim_increment_equals_fisher_information(n):
    """Second method: fisher_information on the same samples: bit for bit (the same kernel
    without the input checks)."""
    rng = np.random.default_rng(n)
    q = np.column_stack([rng.uniform(60, 100, (n, 2)), rng.uniform(100, 900, n)])
    wind = np.array([0.2, -0.1])
    got = fim_increment(MODEL, q, TRUTH, np.sqrt(noise_weights(0.1, n)), wind)
    np.testing.assert_array_equal(got, fisher_information(MODEL, q, TRUTH, noise_std=0.1, wind=wind))


def _block_inputs(rng, n):
    d = np.vstack([rng.uniform(0, 160, (2, n)), rng.uniform(0, 1000, (1, n)),
                   rng.normal(size=(1, n)), rng.uniform(0.0, 20.0, (1, n))])
    d[:, -3:] = np.vstack([d[:3, :3], np.zeros((2, 3))])  # padding-like rows: weight 0
    return d


def test_unrolled_kernels_equal_a_map_of_the_one_sample_function():
    """Oracle: second method, bit for bit. The compiled block kernels written out sample by
    sample (with the subexpressions of the parameters computed once) against CasADi's map of
    the one-sample function, summed in sample order: the global start's grid block and the
    fits' least-squares terms (cost, J^T J, J^T r, signal), on random samples and points."""
    rng = np.random.default_rng(7)
    qd = MODEL.q_dim
    # the global start's block: (d, theta, wind) -> [sum w g y; sum w g^2]
    d1, th1, w1 = ca.SX.sym("d", qd + 2), ca.SX.sym("theta", MODEL.n_params), ca.SX.sym("w", 2)
    g = MODEL.function(d1[:qd], th1, w1)
    one = ca.Function("one", [d1, th1, w1], [ca.vertcat(d1[qd + 1] * g * d1[qd], d1[qd + 1] * g * g)])
    B = start_mod._BLOCK
    mapped = one.map("m", "serial", B, [1, 2], [0])
    unrolled = start_mod._unrolled_block(MODEL)
    for _ in range(3):
        d = _block_inputs(rng, B)
        theta = PRIOR.copy()
        theta[4:7] = rng.uniform(0, 160), rng.uniform(0, 160), rng.uniform(0, 300)
        wind = rng.normal(size=2) * 0.1
        assert np.array_equal(np.array(mapped(d, theta, wind)), np.array(unrolled(d, theta, wind)))
    # the fits' terms: the compiled block against the map of the one-sample function
    fn, compiled, block = kernels.sample_terms(MODEL, None)
    if not compiled:
        pytest.skip("no C compiler: the map itself is used")
    mapped_t = kernels.one_sample(MODEL).map("mt", "serial", block, [1, 2, 3], [0])
    for _ in range(3):
        d = _block_inputs(rng, block)
        s = np.abs(TRUTH) * rng.uniform(0.5, 2.0, 7)
        z = TRUTH / s * rng.uniform(0.9, 1.1, 7)
        wind = rng.normal(size=2) * 0.1
        assert np.array_equal(np.array(mapped_t(d, z, s, wind)), np.array(fn(d, z, s, wind)))
