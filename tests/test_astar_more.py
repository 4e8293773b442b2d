"""More checks of optsample.planning.astar: the strategy and its tests.

Complements tests/test_astar.py: structured grids (rooms with wall openings, mazes) beside the
random ones, the heuristic's admissibility and consistency on many grids, a geometric test that no
straight piece of a path crosses or touches the inside of a blocked cell, and the no-hang and
snap options.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

from optsample.errors import ConfigError
from optsample.planning.astar import astar, astar_world, grid_graph, octile
from optsample.world.occupancy import OccupancyGrid


def _room_grid(rng: np.random.Generator) -> np.ndarray:
    """A walled room: outer frame, a few interior wall lines with random openings, speckle."""
    ny, nx = int(rng.integers(12, 40)), int(rng.integers(12, 40))
    occ = np.zeros((ny, nx), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    for _ in range(int(rng.integers(1, 4))):
        if rng.random() < 0.5:
            j = int(rng.integers(2, nx - 2))
            occ[:, j] = True
            a = int(rng.integers(1, ny - 2))
            occ[a:a + int(rng.integers(1, 3)), j] = False
        else:
            i = int(rng.integers(2, ny - 2))
            occ[i, :] = True
            a = int(rng.integers(1, nx - 2))
            occ[i, a:a + int(rng.integers(1, 3))] = False
    occ |= rng.random((ny, nx)) < 0.05
    return occ


def _maze_grid(rng: np.random.Generator) -> np.ndarray:
    """A perfect maze by randomised depth-first carving (cells at odd indices)."""
    h, w = int(rng.integers(4, 12)), int(rng.integers(4, 12))
    occ = np.ones((2 * h + 1, 2 * w + 1), dtype=bool)
    seen = np.zeros((h, w), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    occ[1, 1] = False
    while stack:
        i, j = stack[-1]
        nbrs = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= i + di < h and 0 <= j + dj < w and not seen[i + di, j + dj]]
        if not nbrs:
            stack.pop()
            continue
        a, b = nbrs[int(rng.integers(len(nbrs)))]
        seen[a, b] = True
        occ[2 * a + 1, 2 * b + 1] = False
        occ[i + a + 1, j + b + 1] = False  # the wall between (i, j) and (a, b)
        stack.append((a, b))
    return occ


def _grid(kind: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + seed)
    if kind == "room":
        return _room_grid(rng)
    if kind == "maze":
        return _maze_grid(rng)
    ny, nx = int(rng.integers(5, 45)), int(rng.integers(5, 45))
    return rng.random((ny, nx)) < float(rng.uniform(0.05, 0.45))


def _segment_touches_blocked(occ: np.ndarray, a: np.ndarray, b: np.ndarray, n: int = 64) -> bool:
    """Does the straight segment between the centres of cells a and b touch a blocked cell (its
    interior, an edge or a corner)?  Points are sampled along it; a point on a cell edge or at a
    lattice corner belongs to every cell it touches, so a diagonal step past a blocked corner
    (a cut corner) counts as touching it."""
    p, q = a + 0.5, b + 0.5  # centres in cell units
    for s in np.linspace(0.0, 1.0, n + 1):
        x = p + s * (q - p)
        # a point on a cell edge belongs to both cells: check every cell it touches
        lo = np.floor(x - 1e-9).astype(int)
        hi = np.floor(x + 1e-9).astype(int)
        for i in {lo[0], hi[0]}:
            for j in {lo[1], hi[1]}:
                if 0 <= i < occ.shape[0] and 0 <= j < occ.shape[1] and occ[i, j]:
                    return True
    return False


CASES = [(kind, seed) for kind in ("random", "room", "maze") for seed in range(20)]


@pytest.mark.parametrize("kind,seed", CASES)
def test_cost_equals_dijkstra_and_path_is_geometrically_free(kind, seed):
    """Oracle: second method (scipy.sparse.csgraph.dijkstra on the same 8-connected graph) for the
    cost, on 60 grids of three families; property for the path: every straight piece between
    consecutive cell centres avoids every blocked cell (no crossing, no corner cut), and the
    path's length re-summed from its steps equals the returned cost."""
    occ = _grid(kind, seed)
    rng = np.random.default_rng(seed)
    free = np.argwhere(~occ)
    if len(free) < 2:
        pytest.skip("grid without two free cells")
    s, g = free[rng.choice(len(free), 2, replace=False)]
    spacing = float(rng.uniform(0.25, 4.0))
    nx = occ.shape[1]
    path = astar(occ, tuple(s), tuple(g), spacing=spacing)
    dist = dijkstra(grid_graph(occ, spacing), indices=s[0] * nx + s[1])[g[0] * nx + g[1]]
    if math.isinf(dist):
        assert not path.found and math.isinf(path.cost)
        return
    assert path.found
    assert path.cells.dtype.kind == "i" and path.cells.shape[1] == 2
    assert path.cost == pytest.approx(dist, rel=1e-12)
    steps = np.diff(path.cells, axis=0)
    assert np.all(np.max(np.abs(steps), axis=1) == 1)
    length = spacing * np.sum(np.where(np.all(steps != 0, axis=1), math.sqrt(2.0), 1.0))
    assert length == pytest.approx(path.cost, rel=1e-12)
    for a, b in zip(path.cells[:-1], path.cells[1:]):
        assert not _segment_touches_blocked(occ, a, b), (a, b)


@pytest.mark.parametrize("kind,seed", [(k, s) for k in ("random", "room", "maze") for s in range(17)])
def test_octile_admissible_and_consistent_on_many_grids(kind, seed):
    """Oracle: property on 51 grids. Admissible: h(n) <= d(n, goal) with d from Dijkstra run from
    the goal (the graph is symmetric). Consistent: h(u) <= c(u, v) + h(v) on every edge, and
    h(goal) = 0. Both in m with the grid's spacing applied once (docs/thesis-notes.md on (6.8))."""
    occ = _grid(kind, seed)
    free = np.argwhere(~occ)
    if len(free) < 1:
        pytest.skip("grid without a free cell")
    rng = np.random.default_rng(7 + seed)
    g = tuple(int(v) for v in free[rng.integers(len(free))])
    spacing = float(rng.uniform(0.3, 3.0))
    graph = grid_graph(occ, spacing)
    nx = occ.shape[1]
    true = dijkstra(graph, indices=g[0] * nx + g[1])
    hs = np.array([octile((k // nx, k % nx), g, spacing) for k in range(occ.size)])
    reach = np.isfinite(true)
    assert hs[g[0] * nx + g[1]] == 0.0
    assert np.all(hs[reach] <= true[reach] * (1 + 1e-12) + 1e-12)
    coo = graph.tocoo()
    assert np.all(hs[coo.row] <= coo.data + hs[coo.col] + 1e-12)


def test_octile_is_exact_on_an_empty_grid():
    """Oracle: analytic. With no obstacles the octile distance (6.8) is the shortest 8-connected
    path, so A*'s cost equals it for every goal."""
    occ = np.zeros((9, 13), dtype=bool)
    for gi in range(9):
        for gj in range(13):
            p = astar(occ, (4, 6), (gi, gj), spacing=0.7)
            assert p.cost == pytest.approx(octile((4, 6), (gi, gj), 0.7), rel=1e-12)


def test_unreachable_goal_in_large_grid_ends_after_its_component():
    """Oracle: property. A goal sealed inside a ring stops the search once the start's component is
    exhausted: exactly its number of cells is expanded (scipy.ndimage.label counts them)."""
    occ = np.zeros((120, 150), dtype=bool)
    occ[50:70, 60] = occ[50:70, 80] = occ[50, 60:81] = occ[70, 60:81] = True
    path = astar(occ, (0, 0), (60, 70))
    assert not path.found and math.isinf(path.cost) and path.cells.shape == (0, 2)
    labels, _ = ndimage.label(~occ, structure=np.ones((3, 3)))
    assert path.n_expanded == int(np.count_nonzero(labels == labels[0, 0]))


def test_start_equals_goal():
    """Oracle: analytic. The path from a cell to itself is that cell, cost 0."""
    occ = np.zeros((4, 4), dtype=bool)
    p = astar(occ, (2, 1), (2, 1))
    assert p.found and p.cost == 0.0 and p.cells.tolist() == [[2, 1]]


def test_goal_in_wall_snaps_to_nearest_free_cell_only_when_asked():
    """Oracle: property. Without snap a goal in a wall is a ConfigError naming 'goal'; with snap
    the goal moves to the nearest free cell (Euclidean distance transform, unique here) and the
    path ends there; a float start is rejected unless it is integral."""
    occ = np.zeros((12, 12), dtype=bool)
    occ[:, 6:9] = True
    occ[0, 6:9] = False
    with pytest.raises(ConfigError, match="goal"):
        astar(occ, (5, 0), (5, 8))
    p = astar(occ, (5, 0), (5, 8), snap=True)
    assert p.goal == (5, 9) and tuple(p.cells[-1]) == (5, 9) and p.found
    with pytest.raises(ConfigError, match="start"):
        astar(occ, (5.5, 0.0), (5, 9))
    assert astar(occ, (5.0, 0.0), (5, 9)).found


def test_astar_world_snaps_points_and_matches_cell_search():
    """Oracle: second method. astar_world between world points equals astar between their cells
    (x -> column, y -> row, OccupancyGrid convention), and a point in a wall is snapped."""
    occ = np.zeros((10, 20), dtype=bool)
    occ[2:8, 10] = True
    grid = OccupancyGrid((-5.0, 3.0), 0.5, occ)
    p = astar_world(grid, (-4.9, 3.1), (4.9, 7.9))
    q = astar(occ, (0, 0), (9, 19), spacing=0.5)
    assert p.cost == pytest.approx(q.cost) and np.array_equal(p.cells, q.cells)
    wall_xy = grid.cell_to_world(np.array([[5, 10]]))[0]
    r = astar_world(grid, (-4.9, 3.1), wall_xy)
    assert r.found and not occ[r.goal]
    with pytest.raises(ConfigError):
        astar_world(grid, (-4.9, 3.1), wall_xy, snap=False)
