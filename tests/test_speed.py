"""The fast numerical paths of a mission against the former ones they replaced (the former code is
kept behind ``compiled=False`` / :func:`optsample.fastpath.legacy_paths` as the oracle)."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.estimation import Estimate, Estimator, fisher_information, global_start
from optsample.estimation import start as start_mod
from optsample.fastpath import fast, legacy_paths
from optsample.mission import FitPolicy, PlanDecision, mission
from optsample.models import plume_model
from optsample.planning.greedy import GreedyDOptimal
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])  # Table 7.1
MODEL = plume_model("advection-diffusion-2d", normalisation="thesis")
FORM = Formation.square(6.0)
CTRL = FormationController(FORM, CommunicationGraph.ring(4), gamma=1.0, alpha=1.0, k=0.5, d=0.5,
                           v_max=2.0, omega_max=3.0)
REGION = Region.rectangle(160.0, 160.0)
GRID = {"x_range": (0.0, 160.0), "y_range": (0.0, 160.0), "t0_range": (0.0, 60.0), "n_xy": 11,
        "n_t0": 4, "refine": 3}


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


def test_fast_paths_are_the_default_and_legacy_paths_nest():
    """Property of the switch: fast by default, legacy inside the block, restored after it."""
    assert fast()
    with legacy_paths():
        assert not fast()
        with legacy_paths(False):
            assert fast()
        assert not fast()
    assert fast()


def test_compiled_global_start_returns_the_former_start(data):
    """Second method: the former evaluation (basis matrix on CasADi's virtual machine, sums in
    numpy) on the same data and grid picks the same grid point; the closed-form C0 agrees to
    1e-12 relative (the sums differ only in their order)."""
    q, y = data
    start_mod._SUMS.clear()
    new = global_start(MODEL, q, y, theta_ref=PRIOR, noise_std=0.1, compiled=True, **GRID)
    old = global_start(MODEL, q, y, theta_ref=PRIOR, noise_std=0.1, compiled=False, **GRID)
    np.testing.assert_array_equal(new[[0, 1, 2, 4, 5, 6]], old[[0, 1, 2, 4, 5, 6]])
    assert abs(new[3] - old[3]) <= 1e-12 * abs(old[3])


def test_grid_costs_compiled_match_former(data):
    """Second method: the compiled grid sums against the basis-matrix sums, every grid point,
    to 1e-12 of the largest cost (some points predict nothing at the samples: cost = 0.5 sum w y^2)."""
    q, y = data
    w = np.full(y.size, 1 / 0.01)
    rng = np.random.default_rng(0)
    thetas = np.repeat(PRIOR[:, None], 50, axis=1)
    thetas[4:6] = rng.uniform(40, 120, (2, 50))
    thetas[6] = rng.uniform(0, 60, 50)
    thetas[3] = 1.0
    start_mod._SUMS.clear()
    a_new, c_new = start_mod._grid_costs(MODEL, q, y, w, np.zeros(2), thetas, 3, compiled=True)
    a_old, c_old = start_mod._grid_costs(MODEL, q, y, w, np.zeros(2), thetas, 3, compiled=False)
    np.testing.assert_allclose(c_new, c_old, rtol=0, atol=1e-12 * np.abs(c_old).max())
    np.testing.assert_allclose(a_new, a_old, rtol=1e-10, atol=0)


def test_reused_block_sums_give_the_same_start_as_a_fresh_search(data):
    """Property: a search on grown samples that reuses the block sums of a search on a prefix of
    them returns exactly (bit for bit) what a search with no stored sums returns; different
    samples in a stored block are not reused (a changed sample changes the answer like a fresh
    search)."""
    q, y = data
    start_mod._SUMS.clear()
    global_start(MODEL, q[:200], y[:200], theta_ref=PRIOR, noise_std=0.1, **GRID)
    grown = global_start(MODEL, q, y, theta_ref=PRIOR, noise_std=0.1, **GRID)
    start_mod._SUMS.clear()
    fresh = global_start(MODEL, q, y, theta_ref=PRIOR, noise_std=0.1, **GRID)
    np.testing.assert_array_equal(grown, fresh)
    y2 = y.copy()
    y2[5] += 50.0  # a changed sample inside the first stored block
    changed = global_start(MODEL, q, y2, theta_ref=PRIOR, noise_std=0.1, **GRID)
    start_mod._SUMS.clear()
    changed_fresh = global_start(MODEL, q, y2, theta_ref=PRIOR, noise_std=0.1, **GRID)
    np.testing.assert_array_equal(changed, changed_fresh)


@pytest.mark.parametrize("n", [1, 4, 33, 300])
def test_compiled_fisher_information_matches_the_jacobian_product(n):
    """Second method: ``J^T W J`` from the model's Jacobian (former path), with per-sample noise
    and a wind, to 1e-13 of the matrix's scale (entries scaled by sqrt(F_ii F_jj))."""
    rng = np.random.default_rng(n)
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n), rng.uniform(40, 900, n)])
    sig = rng.uniform(0.05, 0.5, n)
    wind = np.array([0.3, -0.2])
    a = fisher_information(MODEL, q, TRUTH, noise_std=sig, wind=wind, compiled=True)
    b = fisher_information(MODEL, q, TRUTH, noise_std=sig, wind=wind, compiled=False)
    d = np.sqrt(np.diag(b))
    assert np.max(np.abs(a - b) / np.outer(d, d)) < 1e-13


def test_greedy_buffer_evaluation_equals_function_call():
    """Second method: the planner's CasADi Function called directly on the same inputs."""
    g = GreedyDOptimal(MODEL, FORM, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0)
    rng = np.random.default_rng(2)
    q = np.column_stack([rng.uniform(60, 100, 40), rng.uniform(60, 100, 40), rng.uniform(50, 400, 40)])
    F = fisher_information(MODEL, q, TRUTH, noise_std=0.1)
    from optsample.estimation import parameter_scale

    s = parameter_scale(MODEL, TRUTH)
    for chi in ([70.0, 75.0], [90.0, 60.0]):
        J, grad = g.objective(np.array(chi), 0.3, TRUTH, F, 400.0, np.array([0.1, 0.0]))
        J2, g2 = g.function(np.array(chi), 0.3, TRUTH, F, s, 400.0, np.array([0.1, 0.0]))
        assert J == float(J2)
        np.testing.assert_array_equal(grad, np.asarray(g2).reshape(2))


class TrustingStub:
    """Estimator stub whose every fit succeeds with a tight covariance (so the fit is trusted)."""

    def __init__(self):
        self.steps = []

    def fit(self, q, y, theta0):
        self.steps.append(len(y) // 4 - 1)  # the step after whose sample the fit ran (4 agents)
        cov = np.eye(7) * 1e-8 * TRUTH**2
        return Estimate(theta=TRUTH.copy(), covariance=cov, covariance_residual=cov, success=True,
                        message="ok", n_iter=1, cost=1.0, method="stub", n_samples=len(y),
                        n_dropped=0, param_names=MODEL.param_names, fim=np.linalg.inv(cov))


class Hold:
    name = "hold"

    def plan(self, ctx):
        return PlanDecision(np.zeros(2), mode="hold")


def test_every_trusted_schedule():
    """Property (the schedule's definition): before trust a fit every ``every`` samples; once
    trusted, every ``every_trusted`` samples counted from the start, and after the last sample;
    with every_trusted None, every ``every`` throughout."""
    def steps(policy, n_steps):
        stub = TrustingStub()
        mission(field=ImpulsePlumeField(*TRUTH), model=MODEL, planner=Hold(), controller=CTRL,
                start=(80.0, 80.0), theta0=PRIOR, noise_std=0.1, Ts=1.0, n_steps=n_steps,
                rng=np.random.default_rng(0), estimator=stub, fit=policy, region=REGION,
                t_start=200.0, substeps=5)
        return stub.steps

    assert steps(FitPolicy(every=10, every_trusted=25), 112) == [9, 24, 49, 74, 99, 111]
    assert steps(FitPolicy(every=10), 112) == list(range(9, 112, 10))
    with pytest.raises(ConfigError, match="every_trusted"):
        FitPolicy(every_trusted=0)


def test_short_mission_fast_equals_legacy():
    """Second method: the same mission (real estimator, a global start, fits, the compiled
    controller; the formation crosses the plume) on the former paths: the same fit schedule and
    winners, and final estimates that agree to 1e-8 of their Cramér-Rao std."""
    policy = FitPolicy(every=10, global_start={**GRID, "n_xy": 9, "n_t0": 3, "refine": 2},
                       detect_sigma=5.0, global_every=2)

    def run():
        return mission(field=ImpulsePlumeField(*TRUTH), model=MODEL, planner=Drift(),
                       controller=CTRL, start=(68.0, 74.0), theta0=PRIOR, noise_std=0.1, Ts=1.0,
                       n_steps=80, rng=np.random.default_rng(5),
                       estimator=Estimator(MODEL, noise_std=0.1), fit=policy, region=REGION,
                       t_start=200.0, substeps=5)

    new = run()
    with legacy_paths():
        old = run()
    assert [f.start for f in new.fits] == [f.start for f in old.fits]
    assert [f.step for f in new.fits] == [f.step for f in old.fits]
    assert "global" in [f.start for f in new.fits]
    assert new.fits[-1].success and old.fits[-1].success
    sd = np.sqrt(np.diag(old.fits[-1].covariance))
    assert np.all(np.abs(new.final_theta - old.final_theta) <= 1e-8 * sd)
    np.testing.assert_allclose(new.poses, old.poses, rtol=0, atol=1e-9)


class Drift:
    name = "drift"

    def plan(self, ctx):
        return PlanDecision(np.array([0.3, 0.1]), mode="drift")


# ---- the per-step paths of the mission loop (Belief, log det, region test) -----------------------
def _steps(n_steps, seed=7):
    """Four-agent samples of a mission's steps near the plume: (q (4, 3), y (4,)) per step."""
    rng = np.random.default_rng(seed)
    field = ImpulsePlumeField(*TRUTH)
    out = []
    for k in range(n_steps):
        xy = np.array([70.0, 75.0]) + rng.uniform(-3, 3, (4, 2))
        t = 200.0 + k
        y = field.concentration(xy, t) + rng.normal(0.0, 0.1, 4)
        out.append((np.column_stack([xy, np.full(4, t)]), y))
    return out


def test_belief_fast_path_equals_former_code_bit_for_bit():
    """Second method: the former Belief.add (vstack, concatenate, fisher_information per step
    on its compiled path) against the buffers and fim_increment: the same samples and the same
    FIM, bit for bit, over 40 steps (the buffers grow twice); an earlier view of q keeps its
    rows and is read-only."""
    from optsample.mission import Belief, Sample

    fast_b = Belief.prior(MODEL, PRIOR, np.zeros(2), detected=False)
    old_q, old_y, old_F = np.zeros((0, 3)), np.zeros(0), np.zeros((7, 7))
    early = None
    for k, (q, y) in enumerate(_steps(40)):
        fast_b.add(Sample(q=q, y=y, wind=np.zeros((4, 2))), MODEL, 0.1, measured_wind=False,
                   detect_level=0.5)
        old_q, old_y = np.vstack([old_q, q]), np.concatenate([old_y, y])
        old_F = old_F + fisher_information(MODEL, q, PRIOR, noise_std=0.1, wind=np.zeros(2))
        if k == 3:
            early = fast_b.q
    np.testing.assert_array_equal(fast_b.q, old_q)
    np.testing.assert_array_equal(fast_b.y, old_y)
    np.testing.assert_array_equal(fast_b.F, old_F)
    np.testing.assert_array_equal(early, old_q[:16])
    assert not early.flags.writeable and fast_b.detected


def test_belief_legacy_path_equals_fast_path():
    """Second method: the same steps with the former code (legacy_paths) give the same samples,
    a FIM equal to 1e-12 of its scale (the former FIM is the Jacobian product in numpy) and the
    same log det to 1e-9 (at the truth, where 48 samples near the source identify every
    parameter)."""
    from optsample.mission import Belief, Sample

    def fill():
        b = Belief.prior(MODEL, TRUTH, np.zeros(2), detected=False)
        for q, y in _steps(12):
            b.add(Sample(q=q, y=y, wind=np.zeros((4, 2))), MODEL, 0.1, measured_wind=False,
                  detect_level=0.5)
        return b, b.logdet()

    new, ld_new = fill()
    with legacy_paths():
        old, ld_old = fill()
    np.testing.assert_array_equal(new.q, old.q)
    scale = np.abs(old.F).max()
    np.testing.assert_allclose(new.F, old.F, rtol=0, atol=1e-12 * scale)
    assert np.isfinite(ld_old) and ld_new == pytest.approx(ld_old, rel=1e-9, abs=1e-9)


def test_logdet_scaled_equals_logdet_spd_of_scale_fim():
    """Second method: logdet_spd(scale_fim(F, s)) on symmetric matrices: positive definite,
    rank-deficient, indefinite, with a zero or negative diagonal, with inf and NaN; the same
    value bit for bit (or both -inf)."""
    from optsample.estimation import logdet_spd, parameter_scale, scale_fim
    from optsample.estimation.fisher import logdet_scaled

    rng = np.random.default_rng(11)
    s = parameter_scale(MODEL, TRUTH)
    cases = []
    for rank in (7, 5, 1):
        J = rng.normal(size=(rank, 7)) / s[None, :]
        cases.append(J.T @ J)
    A = rng.normal(size=(7, 7))
    cases.append((A + A.T) / (s[:, None] * s[None, :]))  # indefinite
    F = cases[0].copy()
    F[2, 2] = 0.0
    cases.append(F)
    F = cases[0].copy()
    F[1, 4] = F[4, 1] = np.inf
    cases.append(F)
    F = cases[0].copy()
    F[0, 0] = np.nan
    cases.append(F)
    cases.append(np.zeros((7, 7)))
    for F in cases:
        F = 0.5 * (F + F.T)
        expected = logdet_spd(scale_fim(F, s))[0]
        got = logdet_scaled(F, s)
        assert got == expected or (np.isneginf(got) and np.isneginf(expected))


@pytest.mark.parametrize("n", [1, 4, 33])
def test_fim_increment_equals_fisher_information(n):
    """Second method: fisher_information on the same samples (its compiled path): bit for bit."""
    from optsample.estimation.fisher import fim_increment, noise_weights

    rng = np.random.default_rng(n)
    q = np.column_stack([rng.uniform(60, 100, (n, 2)), rng.uniform(100, 900, n)])
    wind = np.array([0.2, -0.1])
    got = fim_increment(MODEL, q, TRUTH, np.sqrt(noise_weights(0.1, n)), wind)
    np.testing.assert_array_equal(got, fisher_information(MODEL, q, TRUTH, noise_std=0.1, wind=wind))
    with legacy_paths():
        assert fim_increment(MODEL, q, TRUTH, np.sqrt(noise_weights(0.1, n)), wind) is None


def test_rectangle_region_test_equals_ray_casting():
    """Second method: the even-odd ray casting of the rectangle's polygon (_inside_polygon) on
    points inside, outside, exactly on every edge and corner and 1e-12 m either side: the same
    booleans.
    A region with a wall, or a polygon that is not an axis-aligned rectangle, keeps the ray
    casting."""
    from optsample.world.region import _inside_polygon, rectangle_polygon, segment_polygon

    reg = Region.rectangle(160.0, 120.0, origin=(-10.0, 5.0))
    rng = np.random.default_rng(2)
    edges_x = np.array([-10.0, 150.0, -10.0 - 1e-12, 150.0 + 1e-12, 70.0])
    edges_y = np.array([5.0, 125.0, 5.0 - 1e-12, 125.0 - 1e-12, 60.0])
    grid = np.array(np.meshgrid(edges_x, edges_y)).reshape(2, -1).T
    pts = np.vstack([rng.uniform(-30, 170, (500, 2)), grid])  # (contains rejects non-finite)
    assert reg._box is not None
    with legacy_paths():
        ray = reg.contains(pts)
    np.testing.assert_array_equal(reg.contains(pts), ray)
    np.testing.assert_array_equal(ray, _inside_polygon(pts, rectangle_polygon(-10, 5, 150, 125)))
    assert ray.any() and not ray.all()
    walled = Region.rectangle(160.0, 160.0, walls=[segment_polygon((40, 40), (40, 120), 2.0)])
    assert walled._box is None
    assert Region(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 20.0]]))._box is None


def _block_inputs(rng, n, q_dim=3):
    d = np.vstack([rng.uniform(0, 160, (2, n)), rng.uniform(0, 1000, (1, n)),
                   rng.normal(size=(1, n)), rng.uniform(0.0, 20.0, (1, n))])
    d[:, -3:] = np.vstack([d[:3, :3], np.zeros((2, 3))])  # padding-like rows: weight 0
    return d


def test_unrolled_kernels_equal_a_map_of_the_one_sample_function():
    """Oracle: second method, bit for bit. The compiled block kernels written out sample by
    sample (with the subexpressions of the parameters computed once) against CasADi's map of
    the one-sample function, summed in sample order: the global start's grid block and the
    fits' least-squares terms (cost, J^T J, J^T r, signal), on random samples and points."""
    import casadi as ca

    from optsample.estimation import nls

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
    # the fits' terms: the compiled block against the map of nls's one-sample function
    fn, compiled, block = nls._sample_terms(MODEL, None)
    one_t, _, _ = nls._sample_terms(MODEL, False)
    if not compiled:
        pytest.skip("no C compiler: the map itself is used")
    mapped_t = one_t.map("mt", "serial", block, [1, 2, 3], [0])
    for _ in range(3):
        d = _block_inputs(rng, block)
        s = np.abs(TRUTH) * rng.uniform(0.5, 2.0, 7)
        z = TRUTH / s * rng.uniform(0.9, 1.1, 7)
        wind = rng.normal(size=2) * 0.1
        assert np.array_equal(np.array(mapped_t(d, z, s, wind)), np.array(fn(d, z, s, wind)))
