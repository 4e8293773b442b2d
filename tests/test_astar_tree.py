"""The landmark-tree upper bound and the run-wise path walk of optsample.planning.astar."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from optsample.bench.problem2_astar import bench_grid
from optsample.planning.astar import astar

astar_module = sys.modules["optsample.planning.astar"]
_SQRT2 = math.sqrt(2.0)


def _queries(occ: np.ndarray, seed: int, k: int):
    free = np.argwhere(~occ)
    rng = np.random.default_rng(seed)
    out = [tuple(tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])
           for _ in range(k)]
    return out + [((0, 0), (occ.shape[0] - 1, occ.shape[1] - 1))]


@pytest.mark.parametrize("seed", range(3))
def test_tree_upper_bound_holds(seed):
    """Oracle: scipy's Dijkstra. The tree-path bound is at least the shortest path's length and
    at most the landmarks' triangle bound (property: it contains that path), on mazes."""
    occ = bench_grid(120, seed)
    graph = astar_module._structure(occ)
    n_tighter = 0
    for s, g in _queries(occ, seed, 25):
        d = dijkstra(graph.steps, directed=True, indices=s[0] * 120 + s[1])[g[0] * 120 + g[1]]
        _, upper = astar_module._bounds(graph, s, g)
        tree = astar_module._tree_upper(graph, s, g)
        assert d <= tree * (1 + 1e-12) and tree <= upper * (1 + 1e-12)
        n_tighter += tree < upper * (1 - 1e-9)
    assert n_tighter >= 5  # it does tighten the triangle bound on these mazes


def test_tree_paths_follow_the_landmark_trees():
    """Oracle: second method, a node-by-node walk up scipy's predecessor array from the same
    landmark Dijkstra; each node's length from the start is the landmark distances' difference
    (property of a shortest-path tree), and consecutive nodes are grid neighbours."""
    occ = bench_grid(90, seed=5)
    graph = astar_module._structure(occ)
    table = astar_module._landmarks(graph)
    nx = occ.shape[1]
    free = np.flatnonzero(~occ.reshape(-1))
    for v in (int(free[0]), int(free[len(free) // 2]), int(free[-1])):
        paths = astar_module._tree_paths(graph, v)
        reach = [k for k in range(len(table)) if np.isfinite(table[k, v])]
        assert len(paths) == len(reach)
        for k, (nodes, length) in zip(reach, paths):
            root = int(np.argmin(table[k]))
            _, pred = dijkstra(graph.steps, directed=True, indices=root, return_predecessors=True)
            walk = [v]
            while walk[-1] != root:
                walk.append(int(pred[walk[-1]]))
            nodes = list(nodes)
            while len(nodes) > 1 and nodes[-1] == nodes[-2]:  # the root repeated at the end
                nodes.pop()
            assert nodes == walk
            assert np.allclose(length[:len(walk)], table[k, v] - table[k, walk], rtol=0, atol=1e-12)
            i, j = np.divmod(np.array(walk), nx)
            assert np.all(np.maximum(np.abs(np.diff(i)), np.abs(np.diff(j))) == 1)


@pytest.mark.parametrize("seed", range(3))
def test_tree_bound_changes_no_result(seed, monkeypatch):
    """Oracle: second method, the search stopped at the landmarks' triangle bound alone (the
    tree bound never read): the same cells, cost and expanded count, on mazes where the tree
    bound is read and is tighter."""
    occ = bench_grid(150, seed)
    queries = _queries(occ, 40 + seed, 20)
    used = []
    real = astar_module._tree_upper

    def spy(graph, s, g):
        used.append(real(graph, s, g))
        return used[-1]

    monkeypatch.setattr(astar_module, "_tree_upper", spy)
    with_tree = [astar(occ, s, g) for s, g in queries]
    monkeypatch.setattr(astar_module, "_tree_upper", lambda graph, s, g: math.inf)
    without = [astar(occ, s, g) for s, g in queries]
    assert len(used) >= 3
    for a, b in zip(with_tree, without):
        assert a.found == b.found and a.n_expanded == b.n_expanded
        assert np.array_equal(a.cells, b.cells) and (a.cost == b.cost or not a.found)


def _stepwise_walk(occ, g, pred, s_idx, g_idx):
    """The straightened walk one cell at a time (the previous implementation, kept as the
    readable reference): from the goal, keep the direction while its cell is free (with both
    corner cells for a diagonal) and on a shortest path within the tolerance, else take the
    predecessor."""
    ny, nx = occ.shape
    blocked = occ.reshape(-1)
    tol = 1e-9 * (1.0 + abs(g(g_idx) - g(s_idx)))
    chain = [g_idx]
    v, gv = g_idx, g(g_idx)
    vi, vj = divmod(v, nx)
    di = dj = 0
    step = 0.0
    move = False
    while v != s_idx:
        if move:
            ui, uj = vi - di, vj - dj
            u = ui * nx + uj
            if (0 <= ui < ny and 0 <= uj < nx and not blocked[u]
                    and (di == 0 or dj == 0 or not (blocked[u + dj] or blocked[v - dj]))):
                gu = g(u)
                if abs(gu + step - gv) <= tol:
                    chain.append(u)
                    v, gv, vi, vj = u, gu, ui, uj
                    continue
        u = int(pred[v])
        ui, uj = divmod(u, nx)
        di, dj = vi - ui, vj - uj
        step = _SQRT2 if di != 0 and dj != 0 else 1.0
        move = True
        chain.append(u)
        v, gv, vi, vj = u, g(u), ui, uj
    return np.array(chain[::-1], dtype=np.int64)


@pytest.mark.parametrize("seed", range(6))
def test_run_wise_walk_equals_the_stepwise_walk(seed):
    """Oracle: second method, the cell-by-cell walk (``_stepwise_walk`` above) on the same
    Dijkstra distances and predecessors: the same node chain, on speckled flat and tall grids
    (long runs that end at every border) and with distances shifted by a constant (as the reduced-
    cost searches give them)."""
    rng = np.random.default_rng(70 + seed)
    ny, nx = int(rng.integers(3, 15)), int(rng.integers(20, 90))  # flat, then tall
    ny, nx = (ny, nx) if seed % 2 == 0 else (nx, ny)
    occ = rng.random((ny, nx)) < float(rng.uniform(0.0, 0.3))
    graph = astar_module._structure(occ)
    free = np.flatnonzero(~occ.reshape(-1))
    for _ in range(12):
        s_idx, g_idx = (int(v) for v in rng.choice(free, 2, replace=False))
        dist, pred = dijkstra(graph.steps, directed=True, indices=s_idx, return_predecessors=True)
        if not np.isfinite(dist[g_idx]):
            continue
        shift = float(rng.uniform(-50, 0))
        for g in (dist.item, lambda v, d=dist.item, c=shift: d(v) + c):
            fast = astar_module._straight_chain(occ, g, pred, s_idx, g_idx)
            assert np.array_equal(fast, _stepwise_walk(occ, g, pred, s_idx, g_idx))
