"""The compiled A* (optsample.planning.astar: Dijkstra on reduced costs with a limit) against
the pure-Python reference A* (astar_reference) and against scipy's Dijkstra."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from optsample.bench.problem2_astar import bench_grid
from optsample.planning.astar import astar, astar_reference, grid_graph


def _check_path_valid(occ: np.ndarray, cells: np.ndarray) -> None:
    """Consecutive cells are 8-neighbours, all free, and a diagonal step has both orthogonal
    cells free (the corner rule of grid_graph and astar_reference)."""
    for (ai, aj), (bi, bj) in zip(cells[:-1], cells[1:]):
        assert max(abs(bi - ai), abs(bj - aj)) == 1
        assert not occ[ai, aj] and not occ[bi, bj]
        if ai != bi and aj != bj:
            assert not occ[ai, bj] and not occ[bi, aj]


def _check_against_oracles(occ: np.ndarray, s, g, spacing: float):
    """``astar`` on ``occ`` from ``s`` to ``g`` against the pure-Python A* and scipy's Dijkstra
    on ``grid_graph``: found alike; unreachable: the same expanded count; else the same cost
    (1e-9), ends at s and g, a valid path whose re-summed length is the cost. Returns
    ``(fast, ref)``."""
    fast = astar(occ, s, g, spacing=spacing)
    ref = astar_reference(occ, s, g, spacing=spacing)
    nx = occ.shape[1]
    dist = dijkstra(grid_graph(occ, spacing), indices=s[0] * nx + s[1])[g[0] * nx + g[1]]
    assert fast.found == ref.found == bool(np.isfinite(dist))
    if not fast.found:
        assert fast.n_expanded == ref.n_expanded
        return fast, ref
    assert fast.cost == pytest.approx(ref.cost, rel=1e-9)
    assert fast.cost == pytest.approx(dist, rel=1e-9)
    assert tuple(fast.cells[0]) == s and tuple(fast.cells[-1]) == g
    _check_path_valid(occ, fast.cells)
    assert _length(fast.cells, spacing) == pytest.approx(fast.cost, rel=1e-12)
    return fast, ref


def _length(cells: np.ndarray, spacing: float) -> float:
    steps = np.diff(cells, axis=0)
    return spacing * float(np.sum(np.where(np.all(steps != 0, axis=1), math.sqrt(2.0), 1.0)))


def _grid(kind: str, rng: np.random.Generator) -> np.ndarray:
    ny, nx = int(rng.integers(4, 60)), int(rng.integers(4, 60))
    if kind == "random":
        return rng.random((ny, nx)) < float(rng.uniform(0.0, 0.45))
    occ = rng.random((ny, nx)) < 0.05
    for _ in range(int(rng.integers(1, 5))):  # walls with one opening each
        if rng.random() < 0.5:
            j = int(rng.integers(1, nx - 1))
            occ[:, j] = True
            a = int(rng.integers(0, ny - 1))
            occ[a:a + int(rng.integers(1, 3)), j] = False
        else:
            i = int(rng.integers(1, ny - 1))
            occ[i, :] = True
            a = int(rng.integers(0, nx - 1))
            occ[i, a:a + int(rng.integers(1, 3))] = False
    return occ


@pytest.mark.parametrize("kind,seed", [(k, s) for k in ("random", "walls") for s in range(30)])
def test_fast_equals_reference_and_dijkstra(kind, seed):
    """Oracles: two second methods. The cost equals the pure-Python A*'s and scipy's Dijkstra's
    on the same graph to 1e-9 (relative); the path is valid (property) and its re-summed length
    is the cost; unreachable goals agree, with the same expanded count (the start's component)."""
    rng = np.random.default_rng(500 + seed)
    occ = _grid(kind, rng)
    free = np.argwhere(~occ)
    if len(free) < 2:
        pytest.skip("grid without two free cells")
    s, g = (tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])
    fast, ref = _check_against_oracles(occ, s, g, float(rng.uniform(0.2, 3.0)))
    if not fast.found:
        assert math.isinf(fast.cost) and fast.cells.shape == (0, 2)
        return
    assert fast.cells.dtype.kind == "i" and (fast.start, fast.goal) == (ref.start, ref.goal)


@pytest.mark.parametrize("start,goal", [((0, 0), (159, 159)), ((159, 0), (0, 159)),
                                        ((80, 3), (81, 7)), ((5, 40), (150, 12))])
def test_fast_on_bench_style_grid(start, goal):
    """Oracle: second method, scipy's Dijkstra on grid_graph, on the bench's maze (walls with two
    openings each, 10 % speckle) at 160 x 160: the long searches that need the breadth-first bound
    and the short ones that the first limits settle give the same cost (1e-9) and valid paths."""
    occ = bench_grid(160, seed=3)
    occ[start] = occ[goal] = False
    p = astar(occ, start, goal, spacing=0.5)
    d = dijkstra(grid_graph(occ, 0.5), indices=start[0] * 160 + start[1])[goal[0] * 160 + goal[1]]
    assert np.isfinite(d) and p.found
    assert p.cost == pytest.approx(d, rel=1e-9)
    _check_path_valid(occ, p.cells)
    assert _length(p.cells, 0.5) == pytest.approx(p.cost, rel=1e-12)
    assert 1 <= p.n_expanded <= int(np.count_nonzero(~occ))


def test_structure_cache_follows_the_array_contents():
    """Oracle: property and second method. The move structure is cached by the grid's contents:
    blocking the path's cells in place (same array object) gives the reference's new answer,
    not the cached one; unblocking restores the first cost."""
    occ = np.zeros((30, 40), dtype=bool)
    first = astar(occ, (2, 2), (27, 37))
    occ[:, 20] = True
    occ[28, 20] = False
    second = astar(occ, (2, 2), (27, 37))
    assert second.cost == pytest.approx(astar_reference(occ, (2, 2), (27, 37)).cost, rel=1e-12)
    assert second.cost > first.cost
    _check_path_valid(occ, second.cells)
    occ[:, 20] = False
    assert astar(occ, (2, 2), (27, 37)).cost == pytest.approx(first.cost, rel=1e-12)


def test_fast_unreachable_and_trivial_cases():
    """Oracle: analytic / property. start == goal is one cell at cost 0; a walled-off goal is
    found=False after the start's component (50 x 25 cells here, as the reference counts)."""
    occ = np.zeros((50, 50), dtype=bool)
    p = astar(occ, (3, 4), (3, 4))
    assert p.found and p.cost == 0.0 and p.cells.tolist() == [[3, 4]]
    occ[:, 25] = True
    q = astar(occ, (0, 0), (49, 49))
    assert not q.found and math.isinf(q.cost) and q.n_expanded == 50 * 25
    assert astar_reference(occ, (0, 0), (49, 49)).n_expanded == q.n_expanded


def test_fast_path_turns_once_on_an_empty_grid():
    """Oracle: analytic. On an empty grid a shortest path can be one diagonal run and one
    straight run, so at most one turn (3 corners with start and goal); the planners that follow
    the path take every corner as a waypoint, so a zig-zag among equal-cost paths would cost them
    time."""
    occ = np.zeros((25, 31), dtype=bool)
    rng = np.random.default_rng(4)
    for _ in range(30):
        s = (int(rng.integers(25)), int(rng.integers(31)))
        g = (int(rng.integers(25)), int(rng.integers(31)))
        p = astar(occ, s, g)
        assert len(p.corners()) <= 3
        assert p.cost == pytest.approx(astar_reference(occ, s, g).cost, rel=1e-12)


def _random_grid(seed: int, ny: int, nx: int, density: float, walls: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    occ = rng.random((ny, nx)) < density
    for _ in range(walls):  # long walls with one or two openings: poor heuristic, long detours
        if rng.random() < 0.5:
            j = int(rng.integers(1, nx - 1))
            occ[:, j] = True
            for _ in range(int(rng.integers(1, 3))):
                a = int(rng.integers(0, ny - 2))
                occ[a:a + 2, j] = False
        else:
            i = int(rng.integers(1, ny - 1))
            occ[i, :] = True
            for _ in range(int(rng.integers(1, 3))):
                a = int(rng.integers(0, nx - 2))
                occ[i, a:a + 2] = False
    return occ


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), ny=st.integers(4, 60), nx=st.integers(4, 110),
       density=st.floats(0.0, 0.4), walls=st.integers(0, 6))
def test_fast_equals_reference_and_dijkstra_hypothesis(seed, ny, nx, density, walls):
    """Oracles: two second methods, on random obstacle grids of any shape (tall or wide, so both
    the grid and its transpose are searched; open or walled, so the limited tries, their
    subgraphs and the plain-Dijkstra fallback all occur). The cost equals the pure-Python A*'s
    and scipy's Dijkstra's on grid_graph to 1e-9; the path is valid and its length is the cost;
    an unreachable goal gives the start's component as the reference counts it."""
    occ = _random_grid(seed, ny, nx, density, walls)
    free = np.argwhere(~occ)
    if len(free) < 2:
        return
    rng = np.random.default_rng(seed + 1)
    s, g = (tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])
    _check_against_oracles(occ, s, g, 1.0)


@pytest.mark.parametrize("seed", range(6))
def test_limited_search_and_plain_fallback_agree(seed, monkeypatch):
    """Oracle: second method. The same queries answered by the reduced-cost searches (tries
    allowed on the whole graph) and by the plain-Dijkstra fallback (no try beyond the first)
    give the same cost (1e-12) and the same A* closed-set size up to ties at f = f(goal)
    (0.5 % here); a goal the first try reaches needs no fallback, so both answers are one."""
    astar_module = sys.modules["optsample.planning.astar"]
    occ = _random_grid(900 + seed, 70, 110, 0.15, 4)
    free = np.argwhere(~occ)
    rng = np.random.default_rng(seed)
    queries = [tuple(tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])
               for _ in range(8)]
    monkeypatch.setattr(astar_module, "_MAX_TRY_FRACTION", 1.0)
    tries = [astar(occ, s, g) for s, g in queries]
    monkeypatch.setattr(astar_module, "_MAX_TRY_FRACTION", 0.0)
    plain = [astar(occ, s, g) for s, g in queries]
    for a, b in zip(tries, plain):
        assert a.found == b.found
        if a.found:
            assert a.cost == pytest.approx(b.cost, rel=1e-12)
            assert abs(a.n_expanded - b.n_expanded) <= max(2, 0.005 * a.n_expanded)
        else:
            assert a.n_expanded == b.n_expanded


def _maze_queries(n: int, seed: int, k: int):
    occ = bench_grid(n, seed)
    free = np.argwhere(~occ)
    rng = np.random.default_rng(seed)
    queries = [tuple(tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])
               for _ in range(k)]
    return occ, queries + [((0, 0), (n - 1, n - 1))]


@pytest.mark.parametrize("seed", range(3))
def test_landmark_bounds_hold(seed):
    """Oracle: scipy's Dijkstra. The landmarks' triangle-inequality bounds bracket every pair's
    shortest-path length (grid steps): lower <= d(s, g) <= upper."""
    astar_module = sys.modules["optsample.planning.astar"]
    occ, queries = _maze_queries(120, seed, 25)
    graph = astar_module._structure(occ)
    for s, g in queries:
        d = dijkstra(graph.steps, directed=True, indices=s[0] * 120 + s[1])[g[0] * 120 + g[1]]
        lower, upper = astar_module._bounds(graph, s, g)
        assert lower <= d * (1 + 1e-12) and d <= upper * (1 + 1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_landmark_bounds_change_no_result(seed, monkeypatch):
    """Oracle: second method, the search without the landmarks' bounds (never read): with them
    the same cells, cost and closed-set size on mazes, an open grid and a split one (the bounds
    only skip tries that cannot reach the goal and stop plain Dijkstra beyond a path's length)."""
    astar_module = sys.modules["optsample.planning.astar"]
    occ, queries = _maze_queries(150, seed, 20)
    split = np.zeros((40, 90), dtype=bool)
    split[:, 45] = True
    cases = [(occ, q) for q in queries] + [(np.zeros((90, 90), dtype=bool), ((0, 0), (89, 89))),
                                           (split, ((0, 0), (39, 89))), (split, ((0, 0), (39, 40)))]
    with_bounds = [astar(o, s, g) for o, (s, g) in cases]
    monkeypatch.setattr(astar_module, "_BOUND_FRACTION", math.inf)
    without = [astar(o, s, g) for o, (s, g) in cases]
    assert sum(astar_module._ellipse_fraction(o.shape, s, g, 4.0) > 0.05
               for o, (s, g) in cases) >= 3  # the bounds were read on some pairs
    for a, b in zip(with_bounds, without):
        assert a.found == b.found and a.n_expanded == b.n_expanded
        assert np.array_equal(a.cells, b.cells) and (a.cost == b.cost or not a.found)
