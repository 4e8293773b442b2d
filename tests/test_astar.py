"""A* (optsample.planning.astar) against independent searches and its own properties.

Oracles: scipy's Dijkstra (``scipy.sparse.csgraph.dijkstra``) on :func:`grid_graph`; a textbook A*
in pure Python written here (:func:`_reference`: a binary heap of ``(f, -g, node)`` with its own
neighbour rule, so it checks the graph too); analytic costs on empty grids; properties of the path
(free neighbouring cells, no corner cut, re-summed length = cost). The pinned paths and costs are
in tests/test_astar_regression.py.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

from optsample.bench.problem2_astar import bench_grid
from optsample.errors import ConfigError, SolverError
from optsample.planning.astar import NoPathError, Path, astar, astar_world, grid_graph, octile
from optsample.world.occupancy import OccupancyGrid

_SQRT2 = math.sqrt(2.0)


def _reference(occ: np.ndarray, s, g) -> tuple[float, int]:
    """Textbook A* with the octile heuristic: ``(cost in grid steps or inf, nodes taken off
    OPEN)``; ties in ``f`` broken towards larger ``g``."""
    ny, nx = occ.shape
    free = (~occ).tolist()

    def h(i, j):
        di, dj = abs(i - g[0]), abs(j - g[1])
        return _SQRT2 * min(di, dj) + abs(di - dj)

    best = {s: 0.0}
    closed = set()
    heap = [(h(*s), -0.0, s)]
    while heap:
        _, neg_g, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        if u == g:
            return -neg_g, len(closed)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                vi, vj = u[0] + di, u[1] + dj
                if (di, dj) == (0, 0) or not (0 <= vi < ny and 0 <= vj < nx) or not free[vi][vj]:
                    continue
                if di and dj and not (free[u[0]][vj] and free[vi][u[1]]):
                    continue
                gv = -neg_g + (_SQRT2 if di and dj else 1.0)
                if gv < best.get((vi, vj), math.inf):
                    best[(vi, vj)] = gv
                    heapq.heappush(heap, (gv + h(vi, vj), -gv, (vi, vj)))
    return math.inf, len(closed)


def _segment_touches_blocked(occ: np.ndarray, a: np.ndarray, b: np.ndarray, n: int = 16) -> bool:
    """Does the straight segment between the centres of cells a and b touch a blocked cell (its
    interior, an edge or a corner)? Points sampled along it; a point on a cell edge or a lattice
    corner belongs to every cell it touches, so a diagonal step past a blocked corner counts."""
    p, q = a + 0.5, b + 0.5
    for t in np.linspace(0.0, 1.0, n + 1):
        x = p + t * (q - p)
        lo, hi = np.floor(x - 1e-9).astype(int), np.floor(x + 1e-9).astype(int)
        for i in {lo[0], hi[0]}:
            for j in {lo[1], hi[1]}:
                if 0 <= i < occ.shape[0] and 0 <= j < occ.shape[1] and occ[i, j]:
                    return True
    return False


def _check_path(occ: np.ndarray, path: Path, s, g, spacing: float) -> None:
    """Property: ends at s and g, consecutive cells are 8-neighbours whose connecting segment
    touches no blocked cell (no crossing, no corner cut), and the re-summed length is the cost
    (exact up to the rounding of a sum of ~100 terms: rel 1e-12)."""
    c = path.cells
    assert c.dtype.kind == "i" and tuple(c[0]) == tuple(s) and tuple(c[-1]) == tuple(g)
    steps = np.diff(c, axis=0)
    assert np.all(np.max(np.abs(steps), axis=1) == 1)
    for a, b in zip(c[:-1], c[1:]):
        assert not _segment_touches_blocked(occ, a, b), (a, b)
    length = spacing * np.sum(np.where(np.all(steps != 0, axis=1), _SQRT2, 1.0))
    assert length == pytest.approx(path.cost, rel=1e-12)


def _check_against_oracles(occ: np.ndarray, s, g, spacing: float) -> Path:
    """``astar`` against scipy's Dijkstra and :func:`_reference`: found alike, the same cost
    (rel 1e-12: both sum the same ~100 steps in another order), a valid path; the closed set
    holds at least the nodes the reference expands (all with f <= f(goal)); an unreachable goal
    gives the start's component, as the reference counts it."""
    path = astar(occ, s, g, spacing=spacing)
    nx = occ.shape[1]
    dist = dijkstra(grid_graph(occ, spacing), indices=s[0] * nx + s[1])[g[0] * nx + g[1]]
    ref_cost, ref_expanded = _reference(occ, s, g)
    assert path.found == math.isfinite(dist) == math.isfinite(ref_cost)
    if not path.found:
        assert math.isinf(path.cost) and path.cells.shape == (0, 2)
        assert path.n_expanded == ref_expanded
        return path
    assert path.cost == pytest.approx(dist, rel=1e-12)
    assert path.cost == pytest.approx(ref_cost * spacing, rel=1e-12)
    assert ref_expanded <= path.n_expanded <= int(np.count_nonzero(~occ))
    _check_path(occ, path, s, g, spacing)
    return path


def _walls(rng: np.random.Generator, ny: int, nx: int, density: float, walls: int) -> np.ndarray:
    """Speckle and long walls with one or two openings each (poor heuristic, long detours)."""
    occ = rng.random((ny, nx)) < density
    for _ in range(walls):
        if rng.random() < 0.5:
            j = int(rng.integers(1, nx - 1))
            occ[:, j] = True
            for _ in range(int(rng.integers(1, 3))):
                a = int(rng.integers(0, ny - 1))
                occ[a:a + int(rng.integers(1, 3)), j] = False
        else:
            i = int(rng.integers(1, ny - 1))
            occ[i, :] = True
            for _ in range(int(rng.integers(1, 3))):
                a = int(rng.integers(0, nx - 1))
                occ[i, a:a + int(rng.integers(1, 3))] = False
    return occ


def _maze(rng: np.random.Generator) -> np.ndarray:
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
        occ[2 * a + 1, 2 * b + 1] = occ[i + a + 1, j + b + 1] = False
        stack.append((a, b))
    return occ


def _grid(kind: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + seed)
    if kind == "maze":
        return _maze(rng)
    ny, nx = int(rng.integers(5, 50)), int(rng.integers(5, 50))
    if kind == "random":
        return rng.random((ny, nx)) < float(rng.uniform(0.0, 0.45))
    return _walls(rng, ny, nx, 0.05, int(rng.integers(1, 5)))


def _pair(occ: np.ndarray, rng: np.random.Generator):
    free = np.argwhere(~occ)
    if len(free) < 2:
        pytest.skip("grid without two free cells")
    return (tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])


@pytest.mark.parametrize("kind,seed", [(k, s) for k in ("random", "walls", "maze") for s in range(25)])
def test_cost_equals_dijkstra_and_reference(kind, seed):
    """Oracles: scipy's Dijkstra and the textbook A* (:func:`_check_against_oracles`), on 75
    grids of three families (speckle, walls with openings, perfect mazes), any spacing."""
    occ = _grid(kind, seed)
    rng = np.random.default_rng(seed)
    s, g = _pair(occ, rng)
    _check_against_oracles(occ, s, g, float(rng.uniform(0.25, 4.0)))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), ny=st.integers(4, 60), nx=st.integers(4, 110),
       density=st.floats(0.0, 0.4), walls=st.integers(0, 6))
def test_cost_equals_dijkstra_and_reference_hypothesis(seed, ny, nx, density, walls):
    """Oracles: as above, on random grids of any shape (tall or wide, open or walled)."""
    rng = np.random.default_rng(seed)
    occ = _walls(rng, ny, nx, density, walls)
    if np.count_nonzero(~occ) < 2:
        return
    s, g = _pair(occ, rng)
    _check_against_oracles(occ, s, g, 1.0)


@pytest.mark.parametrize("start,goal", [((0, 0), (159, 159)), ((159, 0), (0, 159)),
                                        ((80, 3), (81, 7)), ((5, 40), (150, 12))])
def test_cost_on_the_bench_maze(start, goal):
    """Oracle: scipy's Dijkstra on grid_graph, on the bench's 160 x 160 maze (walls with two
    openings each, 10 % speckle): near and far goals, rel 1e-12; a valid path."""
    occ = bench_grid(160, seed=3)
    occ[start] = occ[goal] = False
    p = astar(occ, start, goal, spacing=0.5)
    d = dijkstra(grid_graph(occ, 0.5), indices=start[0] * 160 + start[1])[goal[0] * 160 + goal[1]]
    assert np.isfinite(d) and p.found
    assert p.cost == pytest.approx(d, rel=1e-12)
    _check_path(occ, p, start, goal, 0.5)


@pytest.mark.parametrize("kind,seed", [(k, s) for k in ("random", "walls", "maze") for s in range(10)])
def test_octile_admissible_and_consistent(kind, seed):
    """Oracle: property on 30 grids. Admissible: h(n) <= d(n, goal), d from scipy's Dijkstra run
    from the goal (the graph is symmetric); consistent: h(u) <= c(u, v) + h(v) on every edge;
    h(goal) = 0; in m with the spacing applied once (docs/thesis-notes.md on (6.8)). Slack 1e-12:
    the rounding of sums of ~100 steps of size ~1."""
    occ = _grid(kind, seed)
    free = np.argwhere(~occ)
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
    path, so A*'s cost equals it for every goal (rel 1e-12, rounding)."""
    occ = np.zeros((9, 13), dtype=bool)
    for gi in range(9):
        for gj in range(13):
            p = astar(occ, (4, 6), (gi, gj), spacing=0.7)
            assert p.cost == pytest.approx(octile((4, 6), (gi, gj), 0.7), rel=1e-12)


def test_path_turns_once_on_an_empty_grid():
    """Oracle: analytic. On an empty grid a shortest path can be one diagonal run and one
    straight run, so at most 3 corners with start and goal (the straightened walk; a zig-zag
    among equal-cost paths would give the planners a waypoint at every step)."""
    occ = np.zeros((25, 31), dtype=bool)
    rng = np.random.default_rng(4)
    for _ in range(30):
        s = (int(rng.integers(25)), int(rng.integers(31)))
        g = (int(rng.integers(25)), int(rng.integers(31)))
        p = astar(occ, s, g)
        assert len(p.corners()) <= 3
        assert p.cost == pytest.approx(octile(s, g), rel=1e-12)


def test_straight_line_cost_and_world_coordinates():
    """Oracle: analytic. On an empty grid the cost is the octile distance (6.8) in m; cell centres
    follow x = x0 + (j + 1/2) a, y = y0 + (i + 1/2) a; the straight runs between the corners
    rebuild the path."""
    occ = np.zeros((10, 20), dtype=bool)
    path = astar(occ, (1, 2), (7, 15), spacing=2.0)
    assert path.cost == pytest.approx(2.0 * (6 * _SQRT2 + 7))
    grid = OccupancyGrid((10.0, -4.0), 2.0, occ)
    xy = path.to_world(grid=grid)
    assert np.allclose(xy[0], [10.0 + 5.0, -4.0 + 3.0])
    assert np.allclose(path.to_world((10.0, -4.0), 2.0), xy)
    corners = path.corners()
    assert tuple(corners[0]) == (1, 2) and tuple(corners[-1]) == (7, 15)
    rebuilt = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        d = b - a
        n = int(np.max(np.abs(d)))
        assert np.all(np.abs(d) == n) or np.any(d == 0)
        rebuilt += [a + (d // n) * k for k in range(1, n + 1)]
    assert np.array_equal(np.array(rebuilt), path.cells)


def test_no_corner_cutting_through_diagonal_gap():
    """Oracle: property. (0, 0) is enclosed: its neighbours (0, 1), (1, 0) are blocked and the
    diagonal to (1, 1) would cut the corners of both, so there is no path."""
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = occ[1, 0] = occ[1, 2] = True
    path = astar(occ, (0, 0), (2, 2))
    assert not path.found
    with pytest.raises(NoPathError):
        path.raise_if_not_found()
    assert issubclass(NoPathError, SolverError)


def test_unreachable_goal_counts_the_start_component():
    """Oracle: property. A goal walled off (a wall across the grid; a ring) gives found=False,
    cost inf, no cells, and ``n_expanded`` = the start's component (50 x 25 cells; counted by
    scipy.ndimage.label for the ring)."""
    occ = np.zeros((50, 50), dtype=bool)
    occ[:, 25] = True
    path = astar(occ, (0, 0), (49, 49))
    assert isinstance(path, Path) and not path.found and math.isinf(path.cost)
    assert path.cells.shape == (0, 2) and path.n_expanded == 50 * 25
    occ = np.zeros((120, 150), dtype=bool)
    occ[50:70, 60] = occ[50:70, 80] = occ[50, 60:81] = occ[70, 60:81] = True
    path = astar(occ, (0, 0), (60, 70))
    labels, _ = ndimage.label(~occ, structure=np.ones((3, 3)))
    assert not path.found and path.n_expanded == int(np.count_nonzero(labels == labels[0, 0]))


def test_start_equals_goal():
    """Oracle: analytic. The path from a cell to itself is that cell, cost 0."""
    p = astar(np.zeros((4, 4), dtype=bool), (2, 1), (2, 1))
    assert p.found and p.cost == 0.0 and p.cells.tolist() == [[2, 1]]


def test_cells_in_walls_are_errors_or_snapped():
    """Oracle: property. A blocked or outside start or goal raises ConfigError naming it;
    snap=True moves it to the nearest free cell (Euclidean distance transform, unique here) and
    the path ends there; a float cell is rejected unless integral; a non-bool grid is rejected."""
    occ = np.zeros((10, 10), dtype=bool)
    occ[3:6, 3:6] = True
    with pytest.raises(ConfigError, match="start"):
        astar(occ, (4, 3), (9, 9))
    with pytest.raises(ConfigError, match="goal"):
        astar(occ, (0, 0), (5, 5))
    with pytest.raises(ConfigError, match="outside"):
        astar(occ, (0, 0), (10, 5))
    assert astar(occ, (4, 3), (9, 9), snap=True).start == (4, 2)
    with pytest.raises(ConfigError, match="bool"):
        astar(occ.astype(int), (0, 0), (9, 9))
    occ = np.zeros((12, 12), dtype=bool)
    occ[:, 6:9] = True
    occ[0, 6:9] = False
    p = astar(occ, (5, 0), (5, 8), snap=True)
    assert p.goal == (5, 9) and tuple(p.cells[-1]) == (5, 9) and p.found
    with pytest.raises(ConfigError, match="start"):
        astar(occ, (5.5, 0.0), (5, 9))
    assert astar(occ, (5.0, 0.0), (5, 9)).found


def test_occupancy_grid_and_world_points():
    """Oracle: second method, the same search on the bare array: an OccupancyGrid lends its
    spacing; astar_world between world points equals astar between their cells (x -> column,
    y -> row) and snaps a point in a wall."""
    occ = np.zeros((10, 20), dtype=bool)
    occ[2:8, 10] = True
    grid = OccupancyGrid((-5.0, 3.0), 0.5, occ)
    a = astar(grid, (0, 0), (9, 19))
    q = astar(occ, (0, 0), (9, 19), spacing=0.5)
    assert a.cost == q.cost and np.array_equal(a.cells, q.cells)
    p = astar_world(grid, (-4.9, 3.1), (4.9, 7.9))
    assert p.cost == q.cost and np.array_equal(p.cells, q.cells)
    wall_xy = grid.cell_to_world(np.array([[5, 10]]))[0]
    r = astar_world(grid, (-4.9, 3.1), wall_xy)
    assert r.found and not occ[r.goal]
    with pytest.raises(ConfigError):
        astar_world(grid, (-4.9, 3.1), wall_xy, snap=False)
