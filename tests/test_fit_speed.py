"""The fits' cheaper evaluations give the same numbers bit for bit: the cost-only kernel of the
trial points against the fused kernel's cost, the written-out terms against the former
construction, whole fits with and without the cost-only trials, and the global start's search
with repeated grid points evaluated once."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.estimation import Estimator, Prior, nls
from optsample.estimation import start as start_mod
from optsample.fastpath import legacy_paths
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


def _context(est, q, y, s):
    data = (np.ascontiguousarray(q.T), y.reshape(1, -1), np.full((1, y.size), 10.0))
    return est._context(s, data)


@pytest.mark.parametrize("n", [7, 32, 333, 1500])
def test_cost_only_kernel_equals_the_fused_kernels_cost_bit_for_bit(n):
    """Oracle: the fused kernel (cost, J^T J, J^T r, signal in one call); its first entry and the
    cost-only kernel's output are compared with ==, at random points near and far from the
    truth (plumes that miss the samples included), with padding (n not a multiple of the block)."""
    est = Estimator(MODEL, noise_std=0.1)
    if not est.compiled:
        pytest.skip("no C compiler: trials keep the fused call")
    q, y = _samples(n, seed=n)
    rng = np.random.default_rng(n + 1)
    s = np.abs(TRUTH)
    ctx = _context(est, q, y, s)
    assert ctx.has_cost
    for k in range(40):
        theta = TRUTH * rng.uniform(0.5, 1.5, 7)
        theta[4:6] = rng.uniform(0.0, 160.0, 2) if k % 4 == 0 else theta[4:6]
        theta[2] = rng.uniform(-0.02, 0.02)
        z = theta / s
        fused = ctx.evaluate(z)[0]
        assert ctx.cost(z) == fused, (k, ctx.cost(z), fused)


def test_cost_only_kernel_of_the_3d_model_equals_the_fused_kernels_cost():
    """Oracle: the fused kernel, as above, for a model whose terms are a map of the one-sample
    function (too large to write out) while its cost alone is written out: both add the samples
    in order, so the costs are equal (==)."""
    model = plume_model("advection-diffusion-3d")
    est = Estimator(model, noise_std=0.1)
    if not est.compiled:
        pytest.skip("no C compiler")
    one_terms, one_cost = nls._one_sample(model)
    assert one_terms.n_instructions() * nls._BLOCK > nls.UNROLL_MAX_INSTRUCTIONS
    assert one_cost.n_instructions() * nls._BLOCK <= nls.UNROLL_MAX_INSTRUCTIONS
    truth = np.array([0.07, 0.07, 0.05, -0.01, 0.005, 0.0, 5.0e6, 80.0, 80.0, 5.0, 30.0])
    rng = np.random.default_rng(4)
    n = 300
    q = np.column_stack([rng.uniform(50, 110, (n, 2)), rng.uniform(0, 10, n),
                         np.sort(rng.uniform(0, 700, n))])
    y = model.value(q, truth) + rng.normal(0.0, 0.1, n)
    s = np.abs(truth) + 1.0
    ctx = _context(est, q, y, s)
    assert ctx.has_cost
    for _ in range(20):
        z = truth * rng.uniform(0.7, 1.3, truth.size) / s
        assert ctx.cost(z) == ctx.evaluate(z)[0]


def test_written_out_terms_equal_the_former_mapped_terms():
    """Oracle: the former construction of the terms (vec(g g^T) with every product formed,
    CasADi's map of the one-sample function, compiled): every entry equal, on random blocks and
    points. Also checks that the new block is written out (below UNROLL_MAX_INSTRUCTIONS)."""
    new, compiled, block = nls._sample_terms(MODEL, None)
    old, compiled_old, block_old = nls._sample_terms(MODEL, None, former=True)
    if not (compiled and compiled_old):
        pytest.skip("no C compiler")
    assert block == block_old
    one_new = nls._one_sample(MODEL)[0]
    one_old = nls._one_sample(MODEL, former=True)[0]
    assert one_new.n_instructions() * block <= nls.UNROLL_MAX_INSTRUCTIONS
    assert one_old.n_instructions() * block > nls.UNROLL_MAX_INSTRUCTIONS  # the former: a map
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, y = _samples(block, seed=int(rng.integers(1000)))
        d = np.vstack([q.T, y, rng.uniform(0.0, 20.0, block)])
        s = np.abs(TRUTH) * rng.uniform(0.5, 2.0, 7)
        z = TRUTH / s * rng.uniform(0.8, 1.2, 7)
        wind = rng.normal(size=2) * 0.1
        a, b = np.array(new(d, z, s, wind)), np.array(old(d, z, s, wind))
        assert np.array_equal(a, b)


def _fits(monkeypatch, cheap: bool, legacy: bool = False):
    """Fits that take many iterations and reject trials: Gauss-Newton and Levenberg-Marquardt
    from 20 % and 60 % off, with and without a prior, and a start off the plume."""
    monkeypatch.setattr(nls, "_CHEAP_TRIALS", cheap)
    q, y = _samples(600, seed=5, noise=0.5)
    prior = Prior.from_std(PRIOR, np.abs(PRIOR) * 0.5)
    out = []
    with legacy_paths(legacy):
        for method in ("gauss-newton", "levenberg-marquardt"):
            for pr in (None, prior):
                est = Estimator(MODEL, noise_std=0.5, method=method, prior=pr)
                for start in (1.2 * TRUTH, 0.4 * TRUTH + 0.6 * PRIOR, PRIOR):
                    out.append(est.fit(q, y, start))
    return out


def test_fits_with_cost_only_trials_equal_fits_with_fused_trials(monkeypatch):
    """Oracle: the same fits with a fused evaluation at every trial (the cost-only path off), and
    with the former terms and fused trials (optsample.fastpath.legacy_paths): estimates, costs,
    covariances, iteration counts and messages identical. The cost-only path is exercised: its
    calls are counted and there are some."""
    calls = [0]
    cost = nls._EvalContext.cost

    def counting(self, z):
        calls[0] += 1
        return cost(self, z)

    monkeypatch.setattr(nls._EvalContext, "cost", counting)
    fast = _fits(monkeypatch, cheap=True)
    if not Estimator(MODEL, noise_std=0.5).compiled:
        pytest.skip("no C compiler: trials keep the fused call")
    assert calls[0] > 0
    n_cheap = calls[0]
    fused = _fits(monkeypatch, cheap=False)
    former = _fits(monkeypatch, cheap=True, legacy=True)
    assert calls[0] == n_cheap  # neither of those used the cost-only kernel
    assert sum(e.n_iter for e in fast) > 100
    for a, b, c in zip(fast, fused, former):
        for other in (b, c):
            assert np.array_equal(a.theta, other.theta)
            assert a.cost == other.cost
            assert np.array_equal(a.covariance, other.covariance)
            assert np.array_equal(a.fim, other.fim)
            assert (a.n_iter, a.message, a.success) == (other.n_iter, other.message, other.success)


def test_global_start_grid_with_repeated_points_equals_each_point_alone():
    """Oracle: each grid point's sums computed alone (a fresh block-sum cache, one column): a
    grid whose columns repeat (as a refined grid clipped at the search box does) gives the same
    sums at every column, bit for bit."""
    fn = start_mod._grid_block(MODEL)
    if fn is None:
        pytest.skip("no C compiler")
    q, y = _samples(300, seed=9)
    w = np.full(y.size, 100.0)
    wind = np.zeros(2)
    rng = np.random.default_rng(2)
    base = np.repeat(PRIOR[:, None], 6, axis=1)
    base[4:6] = rng.uniform(40, 120, (2, 6))
    base[6] = rng.uniform(0, 60, 6)
    base[3] = 1.0
    thetas = base[:, [0, 1, 1, 2, 3, 0, 4, 5, 5, 5]]
    start_mod._SUMS.clear()
    gy, gg = start_mod._grid_sums_compiled(fn, MODEL, q, y, w, wind, thetas)
    for k in range(thetas.shape[1]):
        start_mod._SUMS.clear()
        a, b = start_mod._grid_sums_compiled(fn, MODEL, q, y, w, wind, thetas[:, [k]])
        assert a[0] == gy[k] and b[0] == gg[k]
    start_mod._SUMS.clear()
