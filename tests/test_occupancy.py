"""Tests of optsample.world.occupancy.OccupancyGrid against dense brute-force oracles.

What ``inflate(margin_m)`` promises (its docstring): a free cell becomes blocked when
``D_app < margin_m``, where ``D_app`` is the centre-to-centre distance to the nearest blocked cell
minus half a cell, cells off the grid counting as blocked. The true distance ``D_true`` from the
cell's centre to the nearest blocked cell's square (or the grid's edge) satisfies, per blocked cell
at integer offset (di, dj):

* di == 0 or dj == 0 (axis-aligned): D_app == D_true (exact);
* both non-zero: 0 < D_app - D_true <= (sqrt(2) - 1) / 2 * spacing ~ 0.207 spacing (triangle
  inequality, equality along the diagonal).

So inflate never blocks a cell whose true distance is >= margin (no over-inflation) and may leave
free a cell whose true distance is as small as margin - 0.207 spacing (under-inflation). The bound
is attained by the diagonal neighbour of a single blocked cell (tested below).
"""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.world.occupancy import OccupancyGrid

DIAG_GAP = (np.sqrt(2.0) - 1.0) / 2.0  # worst-case under-inflation in cells


def _random_grid(rng, ny=23, nx=31, p=0.06, spacing=0.25, origin=(-1.3, 0.7)):
    return OccupancyGrid(np.array(origin), spacing, rng.random((ny, nx)) < p)


def _brute_distances(grid):
    """Dense brute force over every (cell, blocked cell) pair, in m.

    Returns (D_true, D_app): the exact Euclidean distance from each cell centre to the nearest
    blocked square or the grid's edge, and the docstring's centre-to-centre minus half a cell.
    """
    ny, nx = grid.shape
    s = grid.spacing
    I, J = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    edge = np.minimum.reduce([J + 0.5, nx - J - 0.5, I + 0.5, ny - I - 0.5]).astype(float)
    d_true, d_app = edge.copy(), edge.copy()
    bi, bj = np.nonzero(grid.blocked)
    if len(bi):
        di = np.abs(I[..., None] - bi[None, None, :]).astype(float)
        dj = np.abs(J[..., None] - bj[None, None, :]).astype(float)
        true_b = np.hypot(np.maximum(di - 0.5, 0.0), np.maximum(dj - 0.5, 0.0))
        app_b = np.hypot(di, dj) - 0.5
        d_true = np.minimum(d_true, true_b.min(axis=2))
        d_app = np.minimum(d_app, app_b.min(axis=2))
    return d_true * s, d_app * s


# ------------------------------------------------------------------ coordinates


def test_world_cell_round_trip():
    """Property: cell_to_world then world_to_cell is the identity on integer cells (on and off
    the grid); world_to_cell then cell_to_world moves a point by at most spacing/2 per axis, to
    the centre given by the module docstring's formula x = x0 + (j + 0.5) a."""
    rng = np.random.default_rng(0)
    grid = _random_grid(rng, spacing=0.3, origin=(-2.17, 5.03))
    cells = rng.integers(-40, 60, size=(2000, 2))
    np.testing.assert_array_equal(grid.world_to_cell(grid.cell_to_world(cells)), cells)
    pts = rng.uniform(-20, 20, size=(2000, 2))
    c = grid.world_to_cell(pts)
    centres = grid.cell_to_world(c)
    assert np.all(np.abs(centres - pts) <= grid.spacing / 2 + 1e-12)
    np.testing.assert_allclose(centres[:, 0], -2.17 + (c[:, 1] + 0.5) * 0.3, atol=1e-12)
    np.testing.assert_allclose(centres[:, 1], 5.03 + (c[:, 0] + 0.5) * 0.3, atol=1e-12)
    xc, yc = grid.cell_centres()
    np.testing.assert_allclose(grid.cell_to_world([[0, 0]])[0], [xc[0], yc[0]])
    x0, x1, y0, y1 = grid.extent
    assert (x1 - x0, y1 - y0) == pytest.approx((31 * 0.3, 23 * 0.3))


def test_is_free_matches_cell_lookup():
    """Oracle: is_free is blocked[i, j] looked up at floor((y - y0)/a), floor((x - x0)/a), and
    False off the grid (docstring)."""
    rng = np.random.default_rng(1)
    grid = _random_grid(rng, p=0.3)
    x0, x1, y0, y1 = grid.extent
    pts = np.column_stack([rng.uniform(x0 - 1, x1 + 1, 3000), rng.uniform(y0 - 1, y1 + 1, 3000)])
    j = np.floor((pts[:, 0] - x0) / grid.spacing).astype(int)
    i = np.floor((pts[:, 1] - y0) / grid.spacing).astype(int)
    on = (i >= 0) & (i < grid.shape[0]) & (j >= 0) & (j < grid.shape[1])
    expected = np.zeros(len(pts), dtype=bool)
    expected[on] = ~grid.blocked[i[on], j[on]]
    assert (~on).sum() > 100 and expected.sum() > 100
    np.testing.assert_array_equal(grid.is_free(pts), expected)


# ------------------------------------------------------------------ inflate


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_inflate_matches_docstring_rule(seed):
    """Oracle: brute force of the docstring's rule -- blocked iff already blocked or
    (centre-to-centre distance to the nearest blocked or off-grid cell) - a/2 < margin."""
    rng = np.random.default_rng(seed)
    grid = _random_grid(rng)
    _, d_app = _brute_distances(grid)
    for margin in rng.uniform(0.0, 6 * grid.spacing, size=5):
        inflated = grid.inflate(margin)
        expected = grid.blocked | (d_app < margin)
        clear = np.abs(d_app - margin) > 1e-9  # no exact ties
        np.testing.assert_array_equal(inflated.blocked[clear], expected[clear])
        np.testing.assert_array_equal(inflated.origin, grid.origin)
        assert inflated.spacing == grid.spacing


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_inflate_against_true_euclidean_distance_bounds(seed):
    """Oracle: dense brute-force exact distance D_true from every cell centre to the nearest
    blocked square / grid edge. No over-inflation: a newly blocked cell has D_true < margin.
    Under-inflation bound: a cell left free has D_true >= margin - (sqrt(2)-1)/2 a."""
    rng = np.random.default_rng(10 + seed)
    grid = _random_grid(rng, p=0.04)
    d_true, _ = _brute_distances(grid)
    worst = 0.0
    for margin in rng.uniform(0.1, 5 * grid.spacing, size=8):
        inflated = grid.inflate(margin)
        new = inflated.blocked & ~grid.blocked
        assert np.all(d_true[new] < margin + 1e-12)
        free = inflated.free
        assert np.all(d_true[free] >= margin - DIAG_GAP * grid.spacing - 1e-12)
        if free.any():
            worst = max(worst, float(np.max(margin - d_true[free])))
    assert worst <= DIAG_GAP * grid.spacing + 1e-12


def test_inflate_exact_for_axis_aligned_walls():
    """Oracle: with only full-row / full-column walls (and the grid edge) the nearest blocked
    cell is always axis-aligned, where the docstring says the rule is exact: the inflated grid is
    exactly {D_true < margin} by brute force, also for margins 1e-7 m either side of each
    distance level."""
    rng = np.random.default_rng(5)
    blocked = np.zeros((20, 27), dtype=bool)
    blocked[7, :] = True
    blocked[:, 11] = True
    blocked[:, 20] = True
    grid = OccupancyGrid((0.5, -0.25), 0.2, blocked)
    d_true, d_app = _brute_distances(grid)
    np.testing.assert_allclose(d_app[~blocked], d_true[~blocked], atol=1e-12)
    levels = np.unique(np.round(d_true[~blocked], 12))[:6]
    # random margins, and margins a hair either side of each distance level (sharpest test)
    margins = np.concatenate([rng.uniform(0.0, 1.5, size=6), levels - 1e-7, levels + 1e-7])
    for margin in margins:
        clear = np.abs(d_true - margin) > 1e-9
        expected = (d_true < margin) | blocked
        np.testing.assert_array_equal(grid.inflate(margin).blocked[clear], expected[clear])


def test_inflate_worst_case_diagonal_under_inflation_is_attained():
    """Oracle: analytic diagonal geometry. One blocked cell; its diagonal neighbour's centre is
    a/sqrt(2) from the blocked square's corner but the rule uses a*sqrt(2) - a/2, so with
    margin just below a*sqrt(2) - a/2 the neighbour stays free at true distance a/sqrt(2):
    the under-inflation is (sqrt(2)-1)/2 a ~ 0.2071 a, equal to the bound (tight)."""
    a = 0.5
    blocked = np.zeros((11, 11), dtype=bool)
    blocked[5, 5] = True
    grid = OccupancyGrid((0.0, 0.0), a, blocked)
    margin = (np.sqrt(2.0) - 0.5) * a - 1e-9
    inflated = grid.inflate(margin)
    for di, dj in [(1, 1), (1, -1), (-1, 1), (-1, -1)]:
        assert not inflated.blocked[5 + di, 5 + dj]
    for di, dj in [(1, 0), (-1, 0), (0, 1), (0, -1)]:
        assert inflated.blocked[5 + di, 5 + dj]
    d_true, _ = _brute_distances(grid)
    assert d_true[6, 6] == pytest.approx(a / np.sqrt(2.0), abs=1e-12)
    gap = margin - d_true[6, 6]
    assert gap == pytest.approx(DIAG_GAP * a, abs=1e-8)
    # and just above the threshold the diagonal neighbour is blocked
    assert grid.inflate(margin + 2e-9).blocked[6, 6]


def test_inflate_monotone_and_zero_identity():
    """Properties: inflate(0) changes nothing; blocked cells stay blocked; a larger margin
    blocks a superset; the original grid is not modified."""
    rng = np.random.default_rng(7)
    grid = _random_grid(rng)
    before = grid.blocked.copy()
    np.testing.assert_array_equal(grid.inflate(0.0).blocked, before)
    prev = before
    for margin in np.sort(rng.uniform(0, 2.0, size=6)):
        cur = grid.inflate(margin).blocked
        assert np.all(cur >= prev)
        prev = cur
    np.testing.assert_array_equal(grid.blocked, before)


# ------------------------------------------------------------------ nearest free / projection


def _brute_nearest_free_dist2(grid, cells):
    fi, fj = np.nonzero(grid.free)
    d2 = (cells[:, 0:1] - fi[None, :]) ** 2 + (cells[:, 1:2] - fj[None, :]) ** 2
    return d2.min(axis=1)


def test_nearest_free_cell_is_nearest_by_brute_force():
    """Oracle: brute-force minimum squared Euclidean cell distance over all free cells, from
    the cell clamped to the grid (docstring); the returned cell must be free and attain it."""
    rng = np.random.default_rng(8)
    grid = _random_grid(rng, p=0.5)
    ny, nx = grid.shape
    cells = np.column_stack([rng.integers(-5, ny + 5, 500), rng.integers(-5, nx + 5, 500)])
    out = grid.nearest_free_cell(cells)
    assert grid.in_grid(out).all()
    assert grid.free[out[:, 0], out[:, 1]].all()
    clamped = np.column_stack([np.clip(cells[:, 0], 0, ny - 1), np.clip(cells[:, 1], 0, nx - 1)])
    d2 = ((out - clamped) ** 2).sum(axis=1)
    np.testing.assert_array_equal(d2, _brute_nearest_free_dist2(grid, clamped))


def test_project_to_free_returns_free_points_and_fixes_free_points():
    """Properties: every projected point is free (is_free); free points are returned
    bit-for-bit unchanged; a moved point lands on the centre of a free cell that is nearest
    (brute force, in cells) to the point's own clamped cell."""
    rng = np.random.default_rng(9)
    grid = _random_grid(rng, p=0.45)
    x0, x1, y0, y1 = grid.extent
    pts = np.column_stack([rng.uniform(x0 - 2, x1 + 2, 2000), rng.uniform(y0 - 2, y1 + 2, 2000)])
    proj = grid.project_to_free(pts)
    assert grid.is_free(proj).all()
    ok = grid.is_free(pts)
    assert ok.sum() > 100 and (~ok).sum() > 100
    np.testing.assert_array_equal(proj[ok], pts[ok])
    moved = proj[~ok]
    c_new = grid.world_to_cell(moved)
    np.testing.assert_allclose(grid.cell_to_world(c_new), moved, atol=1e-12)
    ny, nx = grid.shape
    c_old = grid.world_to_cell(pts[~ok])
    c_old = np.column_stack([np.clip(c_old[:, 0], 0, ny - 1), np.clip(c_old[:, 1], 0, nx - 1)])
    d2 = ((c_new - c_old) ** 2).sum(axis=1)
    np.testing.assert_array_equal(d2, _brute_nearest_free_dist2(grid, c_old))
    # idempotent: projecting again changes nothing
    np.testing.assert_array_equal(grid.project_to_free(proj), proj)


# ------------------------------------------------------------------ bad input


def _g():
    return OccupancyGrid((0.0, 0.0), 1.0, np.zeros((3, 4), dtype=bool))


@pytest.mark.parametrize(
    "make",
    [
        lambda: OccupancyGrid((0.0, 0.0, 0.0), 1.0, np.zeros((3, 3), bool)),
        lambda: OccupancyGrid((0.0, 0.0), 0.0, np.zeros((3, 3), bool)),
        lambda: OccupancyGrid((0.0, 0.0), -1.0, np.zeros((3, 3), bool)),
        lambda: OccupancyGrid((0.0, 0.0), float("nan"), np.zeros((3, 3), bool)),
        lambda: OccupancyGrid((0.0, 0.0), float("inf"), np.zeros((3, 3), bool)),
        lambda: OccupancyGrid((0.0, 0.0), 1.0, np.zeros(3, bool)),
        lambda: OccupancyGrid((0.0, 0.0), 1.0, np.zeros((0, 3), bool)),
        lambda: _g().world_to_cell(np.zeros((4, 3))),
        lambda: _g().is_free(np.zeros(3)),
        lambda: _g().cell_to_world(np.zeros((2, 3), int)),
        lambda: _g().project_to_free(np.zeros((1, 1, 2))),
        lambda: _g().inflate(-0.1),
        lambda: _g().inflate(float("nan")),
        lambda: _g().inflate(float("inf")),
        lambda: OccupancyGrid((0, 0), 1.0, np.ones((2, 2), bool)).nearest_free_cell([[0, 0]]),
        lambda: OccupancyGrid((0, 0), 1.0, np.ones((2, 2), bool)).project_to_free([[0.5, 0.5]]),
    ],
)
def test_bad_input_raises_config_error(make):
    """Oracle: house rule -- bad user input raises ConfigError (a ValueError), one-line message."""
    with pytest.raises(ConfigError) as info:
        make()
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert msg and "\n" not in msg


def test_non_finite_point_raises_config_error():
    """Oracle: house rule -- a NaN coordinate is bad user input and should raise ConfigError."""
    with pytest.raises(ConfigError):
        _g().project_to_free(np.array([[np.nan, 1.0]]))
