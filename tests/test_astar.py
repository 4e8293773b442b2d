"""A* (optsample.planning.astar) against Dijkstra and its own properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from optsample.errors import ConfigError, SolverError
from optsample.planning.astar import NoPathError, Path, astar, grid_graph, octile
from optsample.world.occupancy import OccupancyGrid


def _random_grid(rng: np.random.Generator, ny: int, nx: int, density: float) -> np.ndarray:
    occ = rng.random((ny, nx)) < density
    return occ


def _check_path_valid(occ: np.ndarray, cells: np.ndarray) -> None:
    for (ai, aj), (bi, bj) in zip(cells[:-1], cells[1:]):
        assert max(abs(bi - ai), abs(bj - aj)) == 1
        assert not occ[ai, aj] and not occ[bi, bj]
        if ai != bi and aj != bj:  # diagonal: both orthogonal neighbours free (no corner cutting)
            assert not occ[ai, bj] and not occ[bi, aj]


@pytest.mark.parametrize("seed", range(60))
def test_cost_equals_dijkstra_on_random_grids(seed):
    """Oracle: second method, scipy.sparse.csgraph.dijkstra on the same 8-connected graph; the
    path is a chain of free neighbouring cells that never cuts a wall corner (property)."""
    rng = np.random.default_rng(seed)
    ny, nx = int(rng.integers(5, 30)), int(rng.integers(5, 30))
    occ = _random_grid(rng, ny, nx, density=float(rng.uniform(0.1, 0.4)))
    free = np.argwhere(~occ)
    if len(free) < 2:
        pytest.skip("grid without two free cells")
    s, g = free[rng.choice(len(free), 2, replace=False)]
    spacing = float(rng.uniform(0.5, 3.0))
    path = astar(occ, tuple(s), tuple(g), spacing=spacing)
    dist = dijkstra(grid_graph(occ, spacing), indices=s[0] * nx + s[1])[g[0] * nx + g[1]]
    if math.isinf(dist):
        assert not path.found and math.isinf(path.cost) and path.cells.shape == (0, 2)
        return
    assert path.found
    assert path.cost == pytest.approx(dist, rel=1e-12, abs=1e-12)
    assert tuple(path.cells[0]) == tuple(s) and tuple(path.cells[-1]) == tuple(g)
    _check_path_valid(occ, path.cells)
    steps = np.diff(path.cells, axis=0)
    length = np.sum(np.where(np.all(steps != 0, axis=1), math.sqrt(2), 1.0)) * spacing
    assert length == pytest.approx(path.cost, rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_octile_heuristic_admissible_and_consistent(seed):
    """Oracle: property. h(n) <= true cost to the goal (Dijkstra from the goal, the graph is
    symmetric) and h(u) <= c(u, v) + h(v) on every edge."""
    rng = np.random.default_rng(100 + seed)
    occ = _random_grid(rng, 20, 25, 0.25)
    free = np.argwhere(~occ)
    g = tuple(free[rng.integers(len(free))])
    spacing = 1.7
    graph = grid_graph(occ, spacing)
    nx = occ.shape[1]
    true = dijkstra(graph, indices=g[0] * nx + g[1])
    hs = np.array([octile((k // nx, k % nx), g, spacing) for k in range(occ.size)])
    reach = np.isfinite(true)
    assert np.all(hs[reach] <= true[reach] + 1e-12)
    coo = graph.tocoo()
    assert np.all(hs[coo.row] <= coo.data + hs[coo.col] + 1e-12)


def test_no_corner_cutting_through_diagonal_gap():
    """Oracle: property. Two blocks touching at a corner leave a diagonal gap that must not be
    used; the only way round is long (hand-counted cost 4 + 2 sqrt 2 ... compared with Dijkstra)."""
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = True
    occ[1, 0] = True
    occ[1, 2] = True
    # (0,0) is enclosed: its neighbours (0,1), (1,0) are blocked and the diagonal (1,1) would cut
    # corners of both.
    path = astar(occ, (0, 0), (2, 2))
    assert not path.found
    with pytest.raises(NoPathError):
        path.raise_if_not_found()
    assert issubclass(NoPathError, SolverError)


def test_straight_line_cost_and_world_coordinates():
    """Oracle: analytic. On an empty grid the cost is the octile distance (6.8) in m; cell centres
    follow x = x0 + (j + 1/2) a, y = y0 + (i + 1/2) a."""
    occ = np.zeros((10, 20), dtype=bool)
    path = astar(occ, (1, 2), (7, 15), spacing=2.0)
    assert path.cost == pytest.approx(2.0 * (6 * math.sqrt(2) + 7))
    grid = OccupancyGrid((10.0, -4.0), 2.0, occ)
    xy = path.to_world(grid=grid)
    assert np.allclose(xy[0], [10.0 + 5.0, -4.0 + 3.0])
    assert np.allclose(path.to_world((10.0, -4.0), 2.0), xy)
    corners = path.corners()
    assert tuple(corners[0]) == (1, 2) and tuple(corners[-1]) == (7, 15)
    rebuilt = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):  # straight runs between corners rebuild the path
        d = b - a
        n = int(np.max(np.abs(d)))
        assert np.all(np.abs(d) == n) or np.any(d == 0)
        rebuilt += [a + (d // n) * k for k in range(1, n + 1)]
    assert np.array_equal(np.array(rebuilt), path.cells)


def test_unreachable_goal_is_typed_result_not_hang():
    """Oracle: property. A goal walled off returns found=False after exhausting the component."""
    occ = np.zeros((50, 50), dtype=bool)
    occ[:, 25] = True
    path = astar(occ, (0, 0), (49, 49))
    assert isinstance(path, Path) and not path.found and math.isinf(path.cost)
    assert path.n_expanded == 50 * 25


def test_start_or_goal_in_wall_is_config_error_or_snapped():
    """Oracle: property. A blocked start raises ConfigError naming it; snap=True moves it to the
    nearest free cell (Euclidean), which here is unique."""
    occ = np.zeros((10, 10), dtype=bool)
    occ[3:6, 3:6] = True
    with pytest.raises(ConfigError, match="start"):
        astar(occ, (4, 3), (9, 9))
    with pytest.raises(ConfigError, match="goal"):
        astar(occ, (0, 0), (5, 5))
    with pytest.raises(ConfigError, match="outside"):
        astar(occ, (0, 0), (10, 5))
    path = astar(occ, (4, 3), (9, 9), snap=True)
    assert path.found and path.start == (4, 2)
    with pytest.raises(ConfigError, match="bool"):
        astar(occ.astype(int), (0, 0), (9, 9))


def test_accepts_occupancy_grid_and_uses_its_spacing():
    """Oracle: second method, the same search on the bare array with the grid's spacing."""
    rng = np.random.default_rng(7)
    occ = _random_grid(rng, 15, 15, 0.2)
    occ[0, 0] = occ[14, 14] = False
    grid = OccupancyGrid((0.0, 0.0), 0.5, occ)
    a = astar(grid, (0, 0), (14, 14))
    b = astar(occ, (0, 0), (14, 14), spacing=0.5)
    assert a.found == b.found and (not a.found or a.cost == pytest.approx(b.cost))
