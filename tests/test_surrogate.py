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


def test_rbf_fit_equals_direct_least_squares():
    """Oracle: a second method. fit_lstsq (normal equations (8.12), no ridge) against
    numpy.linalg.lstsq on the design matrix built from the definition (8.10), 4-D, scattered data."""
    rng = np.random.default_rng(0)
    grid = GaussianGrid((0.0, -1.0, 1.0, 0.0), (2.0, 1.0, 3.0, 1.0), (4, 3, 3, 2), 0.8)
    lam = rng.uniform(np.array(grid.lo) - 0.2, np.array(grid.hi) + 0.2, (400, 4))
    y = np.sin(lam[:, 0]) * np.cos(lam[:, 1]) + 0.1 * lam[:, 2] * lam[:, 3]
    phi = _brute_design(grid, lam)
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

def _random_coefficients(seed: int = 3) -> SurrogateCoefficients:
    """Random coefficients on a small grid: the model must reproduce its own sum, whatever it is."""
    rng = np.random.default_rng(seed)
    grid = GaussianGrid((-1.0, -3.0, math.log(5.0), math.log(0.5)),
                        (6.0, 3.0, math.log(40.0), math.log(2.0)), (8, 7, 3, 2), 1.0)
    return SurrogateCoefficients(grid=grid, theta=rng.normal(0, 0.1, grid.size), tau=25.0,
                                 reynolds_range=(5.0, 40.0), schmidt_range=(0.5, 2.0))


OPTS = {"inlet_width": 12.0, "inlet_speed": 0.7, "viscosity": 0.5, "diffusivity": 0.4}
THETA = np.array([3.0, 70.0, 0.4, 120.0])  # X0, Y0 m, direction rad, q0


def _points(n=40, seed=4):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 60, n), rng.uniform(40, 110, n), rng.uniform(0, 900, n)])


def test_casadi_surrogate_equals_numpy_sum():
    """Oracle: a second method. The model's CasADi value (flow groups summed out first, then a
    matrix product) equals q0 / (d nu) times the plain 4-D sum (8.9)-(8.10) over every centre at
    the pi groups of the similarity transform (8.15) computed in numpy."""
    co = _random_coefficients()
    model = surrogate_model(co, **OPTS)
    q = _points()
    x, y = to_local(q[:, 0], q[:, 1], THETA[0], THETA[1], THETA[2])
    d, v, nu, k = (OPTS[n] for n in ("inlet_width", "inlet_speed", "viscosity", "diffusivity"))
    lam = np.column_stack([x / d, y / d, np.full(len(q), math.log(v * d / nu)),
                           np.full(len(q), math.log(nu / k))])
    ref = THETA[3] / (d * nu) * co.grid.direct_sum(lam, co.theta)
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
    assert model.param_names == ("X0", "Y0", "direction", "q0")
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
    ({"inlet_width": -1.0}, "inlet_width must be a number > 0"),
    ({"coefficients": "nope.json"}, "coefficients must name a file"),
])
def test_bad_options_are_config_errors(opts, expected):
    """Oracle: the error contract (one ConfigError naming the field or group and the range)."""
    with pytest.raises(ConfigError, match=expected):
        optsample.plume_model("surrogate", **opts)
