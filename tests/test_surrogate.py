"""The Chapter 8 surrogate: pi groups, Gaussian RBF fits, the CasADi model, the similarity transform."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import RBFInterpolator

import optsample
from optsample.errors import ConfigError
from optsample.models.rbf import GaussianGrid, fit_gridded, fit_lstsq
from optsample.models.surrogate import (
    DIMENSIONS,
    PI_GROUPS,
    REPEATING,
    SurrogateCoefficients,
    group_dimension,
    load_coefficients,
    pi_groups,
    surrogate_model,
    to_local,
)

# ------------------------------------------------------------------------------ pi groups


@pytest.mark.parametrize("name", sorted(PI_GROUPS))
def test_pi_group_is_dimensionless(name):
    """Oracle: units as exponent vectors of (m, s, kg) (Sec. 8.1, step 6): each group's exponents
    sum to zero."""
    np.testing.assert_array_equal(group_dimension(PI_GROUPS[name]), [0, 0, 0])


def test_buckingham_count_and_repeating_variables():
    """Oracle: the Buckingham pi theorem (8.2). The dimension matrix of the 8 variables has rank
    3, so 5 groups; the repeating variables d, q0, nu alone have rank 3 (they can make any
    dimension), and each group but Pi1 leaves out C, each of x, y, V, D appears in exactly one."""
    mat = np.array([DIMENSIONS[v] for v in DIMENSIONS])
    assert np.linalg.matrix_rank(mat) == 3
    assert len(DIMENSIONS) - 3 == len(PI_GROUPS) == 5
    assert np.linalg.matrix_rank(np.array([DIMENSIONS[v] for v in REPEATING])) == 3
    for var in ("C", "x", "y", "V", "D"):
        assert sum(var in g for g in PI_GROUPS.values()) == 1


def test_pi_groups_unchanged_by_a_change_of_units():
    """Oracle: a second method for dimensionlessness. Express the same physical values in other
    units (lengths x 3.28, times / 60, masses x 1000): every group keeps its value."""
    vals = {"C": 0.3, "x": 12.0, "y": -4.0, "d": 16.0, "q0": 128.0, "D": 0.5, "V": 0.5, "nu": 0.5}
    a, b, c = 3.28, 1 / 60, 1000.0  # new units per old: m, s, kg
    other = {k: v * a ** DIMENSIONS[k][0] * b ** DIMENSIONS[k][1] * c ** DIMENSIONS[k][2]
             for k, v in vals.items()}
    g1, g2 = pi_groups(**vals), pi_groups(**other)
    for name in PI_GROUPS:
        assert g2[name] == pytest.approx(g1[name], rel=1e-12)
    assert g1["Pi4"] == pytest.approx(16.0)  # V d / nu, (8.6)


# ------------------------------------------------------------------------------ RBF fits

def _brute_design(grid: GaussianGrid, lam: np.ndarray) -> np.ndarray:
    """(8.10) written out: the distance from every point to every centre, in spacing units."""
    u = (lam - np.array(grid.lo)) / grid.spacing
    kap = (grid.centres() - np.array(grid.lo)) / grid.spacing
    r2 = ((u[:, None, :] - kap[None]) ** 2).sum(-1)
    return np.exp(-r2 / grid.sigma**2)


@pytest.mark.parametrize("normalised", [False, True])
def test_rbf_fit_equals_direct_least_squares(normalised):
    """Oracle: a second method. fit_lstsq (normal equations (8.12), no ridge) against
    numpy.linalg.lstsq on the design matrix built from the definition (8.10) (for normalised bases
    each row divided by its sum), 4-D, scattered data."""
    rng = np.random.default_rng(0)
    grid = GaussianGrid((0.0, -1.0, 1.0, 0.0), (2.0, 1.0, 3.0, 1.0), (4, 3, 3, 2), 0.8, normalised)
    lam = rng.uniform(np.array(grid.lo) - 0.2, np.array(grid.hi) + 0.2, (400, 4))
    y = np.sin(lam[:, 0]) * np.cos(lam[:, 1]) + 0.1 * lam[:, 2] * lam[:, 3]
    phi = _brute_design(grid, lam)
    if normalised:
        phi = phi / phi.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(grid.design_matrix(lam), phi, rtol=1e-12, atol=1e-15)
    fit = fit_lstsq(grid, lam, y)
    ref = np.linalg.lstsq(phi, y, rcond=None)[0]
    assert fit.condition < 1e8  # well posed, so the two solutions must agree
    np.testing.assert_allclose(fit.theta, ref, rtol=1e-6, atol=1e-8 * np.abs(ref).max())


def test_gridded_fit_equals_scattered_fit():
    """Oracle: a second method. The Kronecker-assembled normal equations of fit_gridded give the
    coefficients fit_lstsq gives on the same points written out one by one (with weights)."""
    rng = np.random.default_rng(1)
    grid = GaussianGrid((0.0, 0.0, 0.0, 0.0), (3.0, 2.0, 1.0, 1.0), (5, 4, 3, 2), 0.9)
    xs, ys = np.linspace(-0.2, 3.1, 14), np.linspace(0.0, 2.0, 9)
    params = rng.uniform(0, 1, (7, 2))
    fields = [np.outer(np.exp(-xs), 1 + ys**2) * (1 + p[0]) + p[1] for p in params]
    weights = rng.uniform(0.5, 2.0, len(params))
    fg = fit_gridded(grid, [xs, ys], fields, params, ridge=1e-10, weights=weights)
    mx, my = np.meshgrid(xs, ys, indexing="ij")
    lam = np.vstack([np.column_stack([mx.ravel(), my.ravel(), np.full(mx.size, p[0]),
                                      np.full(mx.size, p[1])]) for p in params])
    y = np.concatenate([f.ravel() for f in fields])
    w = np.repeat(weights, mx.size)
    fs = fit_lstsq(grid, lam, y, ridge=1e-10, weights=w)
    np.testing.assert_allclose(fg.theta, fs.theta, rtol=1e-7, atol=1e-9 * np.abs(fs.theta).max())
    assert fg.n_data == fs.n_data == y.size


def test_rbf_interpolation_equals_scipy_rbfinterpolator():
    """Oracle: scipy.interpolate.RBFInterpolator (gaussian kernel exp(-(eps r)^2), no polynomial,
    no smoothing). With the data on the centres (Phi square) the least-squares fit interpolates,
    and the two interpolants agree everywhere; eps = 1 / (sigma h) for a common spacing h."""
    grid = GaussianGrid((0.0, 0.0), (2.0, 1.5), (5, 4), 1.2)  # spacing 0.5 both ways
    pts = grid.centres()
    y = np.cos(2 * pts[:, 0]) + pts[:, 1] ** 2
    fit = fit_lstsq(grid, pts, y)
    h = grid.spacing[0]
    ref = RBFInterpolator(pts, y, kernel="gaussian", epsilon=1 / (grid.sigma * h), degree=-1)
    test = np.random.default_rng(2).uniform(-0.3, 2.3, (50, 2))
    np.testing.assert_allclose(grid.design_matrix(test) @ fit.theta, ref(test), rtol=1e-6,
                               atol=1e-8)


# ------------------------------------------------------------------------ the CasADi model

def _random_coefficients(seed: int = 3, normalised: bool = True) -> SurrogateCoefficients:
    """Random coefficients on a small grid: the model must reproduce its own sum, whatever it is."""
    rng = np.random.default_rng(seed)
    grid = GaussianGrid((-1.0, -3.0, math.log(5.0), math.log(0.5)),
                        (6.0, 3.0, math.log(40.0), math.log(2.0)), (8, 7, 3, 2), 1.0, normalised)
    return SurrogateCoefficients(grid=grid, theta=rng.normal(0, 0.1, grid.size), tau=25.0,
                                 reynolds_range=(5.0, 40.0), schmidt_range=(0.5, 2.0))


OPTS = {"inlet_width": 12.0, "inlet_speed": 0.7, "viscosity": 0.5, "diffusivity": 0.4}
THETA = np.array([3.0, 70.0, 0.4, 120.0])  # X0, Y0 m, direction rad, q0


def _direct_sum(grid: GaussianGrid, lam: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``f(lambda)`` by the plain sum (8.9)-(8.10) over all centres: ``(N,)``. Written from the
    definition (a distance to every centre), not from the factorisation the model uses."""
    u = (lam - np.array(grid.lo)) / grid.spacing
    kappa = (grid.centres() - np.array(grid.lo)) / grid.spacing
    phi = np.exp(-((u[:, None, :] - kappa[None, :, :]) ** 2).sum(axis=-1) / grid.sigma**2)
    if grid.normalised:
        phi = phi / phi.sum(axis=1, keepdims=True)
    return phi @ theta


def _points(n=40, seed=4):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 60, n), rng.uniform(40, 110, n), rng.uniform(0, 900, n)])


@pytest.mark.parametrize("normalised", [False, True])
def test_casadi_surrogate_equals_numpy_sum(normalised):
    """Oracle: a second method. The model's CasADi value (flow groups summed out first, then a
    matrix product) equals q0 / (d nu) times the plain 4-D sum (8.9)-(8.10) over every centre at
    the pi groups of the similarity transform (8.15) computed in numpy."""
    co = _random_coefficients(normalised=normalised)
    model = surrogate_model(co, **OPTS)
    q = _points()
    x, y = to_local(q[:, 0], q[:, 1], THETA[0], THETA[1], THETA[2])
    d, v, nu, k = (OPTS[n] for n in ("inlet_width", "inlet_speed", "viscosity", "diffusivity"))
    lam = np.column_stack([x / d, y / d, np.full(len(q), math.log(v * d / nu)),
                           np.full(len(q), math.log(nu / k))])
    ref = THETA[3] / (d * nu) * _direct_sum(co.grid, lam, co.theta)
    np.testing.assert_allclose(model.value(q, THETA), ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


def test_surrogate_jacobian_equals_central_differences():
    """Oracle: central differences of the value (step 1e-6 relative), against the exact AD
    Jacobian, on every parameter."""
    model = surrogate_model(_random_coefficients(), **OPTS)
    q = _points(15)
    jac = model.jacobian(q, THETA)
    fd = np.empty_like(jac)
    for i in range(4):
        h = 1e-6 * max(1.0, abs(THETA[i]))
        tp, tm = THETA.copy(), THETA.copy()
        tp[i] += h
        tm[i] -= h
        fd[:, i] = (model.value(q, tp) - model.value(q, tm)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7 * np.abs(jac).max())


@pytest.mark.parametrize("angle", [0.7, -2.1, math.pi])
def test_similarity_transform_rotation_invariance(angle):
    """Oracle: a property of (8.13)-(8.15). Rotating (and shifting) the sample points, the inlet
    position and its direction by one rigid motion leaves every value unchanged; a point on the
    jet axis at distance r maps to local (r, 0)."""
    model = surrogate_model(_random_coefficients(), **OPTS)
    q = _points()
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    shift = np.array([17.0, -5.0])
    q2 = q.copy()
    q2[:, :2] = q[:, :2] @ rot.T + shift
    th2 = THETA.copy()
    th2[:2] = rot @ THETA[:2] + shift
    th2[2] = THETA[2] + angle
    np.testing.assert_allclose(model.value(q2, th2), model.value(q, THETA), rtol=1e-10, atol=1e-13)
    x, y = to_local(THETA[0] + 9 * math.cos(THETA[2]), THETA[1] + 9 * math.sin(THETA[2]),
                    THETA[0], THETA[1], THETA[2])
    assert (x, y) == (pytest.approx(9.0), pytest.approx(0.0, abs=1e-12))


def test_registered_model_reads_the_bundled_coefficients():
    """Oracle: the registry contract and the file's own record. plume_model('surrogate') is
    built from optsample/data/surrogate_jet.json; the inlet-axis value near the inlet is about the
    release concentration (q0 = c_in V d^2 with c_in = 1), and it decays downstream."""
    model = optsample.plume_model("surrogate")
    assert model.param_names == ("x0", "y0", "direction", "q0")
    co = load_coefficients()
    assert co.theta.size == co.grid.size and co.tau > 0
    d, v = 16.0, 0.5
    theta = np.array([0.0, 80.0, 0.0, 1.0 * v * d**2])
    axis = np.column_stack([d * np.array([0.5, 3.0, 8.0]), np.full(3, 80.0), np.zeros(3)])
    c = model.value(axis, theta)
    assert 0.8 < c[0] < 1.1 and c[0] > c[1] > c[2] > 0


@pytest.mark.parametrize("opts,expected", [
    ({"inlet_speed": 5.0}, "Reynolds"),
    ({"diffusivity": 0.01}, "Schmidt"),
    ({"inlet_width": -1.0}, "inlet_width must be > 0, got -1.0"),
    ({"coefficients": "nope.json"}, "coefficients must name a file"),
])
def test_bad_options_are_config_errors(opts, expected):
    """Oracle: the error contract (one ConfigError naming the field or group and the range)."""
    with pytest.raises(ConfigError, match=expected):
        optsample.plume_model("surrogate", **opts)


# ------------------------------------------------------------------ training (slow, in CI)

@pytest.mark.slow
def test_small_training_set_held_out_error_and_similarity(tmp_path):
    """Oracles: (1) the dimensional analysis (8.8): two canonical jets with different V and d but
    the same V d / nu and nu / D, computed by the world's flow and transport solvers, give the same
    Pi1 field in units of d (to round-off); (2) held-out runs: a fit on a small set (3 speeds x 2
    diffusivities, coarse 10 d x 10 d box, 2 cells per d) predicts a run it never saw
    (V d / nu = 12.8, nu / D = 1, inside the set's range) with a relative L2 error of Pi1 over the
    region x/d in [0, 6], |y/d| <= 3 below 8 % (measured 4.9 %), and better than the mean of the
    training fields (measured 9.7 %). Two speeds are too few: the mean of two neighbouring fields
    is then within 3 % of the held-out run, which no longer tests the fit."""
    from optsample.surrogate_training import fit_surrogate, region_samples, training_runs
    from optsample.world.jet import jet_config, jet_field

    box = {"cells_per_d": 2, "box_length": 10.0, "box_half_width": 5.0}
    region = ((0.0, 6.0), (-3.0, 3.0))
    runs = training_runs([0.3, 0.5, 0.8], [16.0], [0.35, 0.7], 0.5, cache_dir=tmp_path, **box)
    held = jet_field(jet_config(0.4, 16.0, 0.5, 0.5, **box), cache_dir=tmp_path)
    # the twin of the training run V = 0.5, d = 16, D = 0.35 (runs[2]): V d / nu = 16, nu / D = 10/7
    twin = jet_field(jet_config(0.8, 10.0, 0.35, 0.5, **box), cache_dir=tmp_path)
    assert runs[2].config["speed"] == 0.5 and runs[2].config["diffusivity"] == 0.35
    a, b = region_samples(twin, region)[2], region_samples(runs[2], region)[2]
    assert np.abs(a - b).max() <= 1e-10 * np.abs(a).max()

    tr = fit_surrogate(runs, [held], n_re=3, n_sc=2, region=region,
                       centres_xy=((-1.0, 7.0, 9), (-4.0, 4.0, 9)))
    err = tr.held_out_errors["V=0.4,d=16,D=0.5"]
    assert max(tr.train_errors.values()) < 0.02
    c_train = [region_samples(r, region)[2] * r.config["speed"] * 16.0 / 0.5 for r in runs]
    c_held = region_samples(held, region)[2] * 0.4 * 16.0 / 0.5
    baseline = np.linalg.norm(np.mean(c_train, axis=0) - c_held) / np.linalg.norm(c_held)
    assert err < 0.08 and err < baseline
    # the model built from these coefficients gives the same held-out prediction as the fit
    model = surrogate_model(tr.coefficients, inlet_width=16.0, inlet_speed=0.4, viscosity=0.5,
                            diffusivity=0.5)
    x, y, pi1 = region_samples(held, region)
    mx, my = np.meshgrid(16.0 * x, 16.0 * y, indexing="ij")
    q = np.column_stack([mx.ravel(), my.ravel(), np.zeros(mx.size)])
    c_model = model.value(q, [0.0, 0.0, 0.0, 1.0 * 0.4 * 16.0**2])
    rel = np.linalg.norm(c_model - c_held.ravel()) / np.linalg.norm(c_held)
    assert rel == pytest.approx(err, rel=1e-6)


def test_comparison_figure_reports_the_error_and_checks_shapes():
    """Oracle: the figure's own contract. Three panels; the difference panel's title carries the
    relative L2 error computed here by hand (10 % for a field scaled by 1.1); mismatched shapes
    are a ConfigError."""
    import matplotlib

    matplotlib.use("Agg")
    from optsample import plotting
    from optsample.plotting.surrogate import plot_surrogate_vs_computed

    x, y = np.linspace(0, 10, 21), np.linspace(-5, 5, 11)
    c = np.exp(-np.add.outer(y**2, 0.1 * x))
    axes = plot_surrogate_vs_computed(x, y, c, 1.1 * c)
    assert len(axes) == 3 and "10.0 %" in axes[2].get_title()
    plotting.close(axes[0].figure)
    with pytest.raises(ConfigError, match="must both be"):
        plot_surrogate_vs_computed(x, y, c, c[:, :-1])
