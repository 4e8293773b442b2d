"""The compiled grid kernel of A*'s plain search (optsample.planning.grid_kernel).

Oracles: ``scipy.sparse.csgraph.dijkstra`` on the same graph (distances bit for bit, predecessors
equal), the Python walk ``astar._straight_chain`` (the same chain), and ``astar`` with scipy's
engine (``OPTSAMPLE_GRID_KERNEL=0``: the same cells, cost and ``n_expanded``).
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import sys

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from optsample.bench.problem2_astar import bench_grid
from optsample.jitcache import JitError, compile_source
from optsample.planning import astar, grid_kernel

A = sys.modules["optsample.planning.astar"]

# without a C compiler A* keeps scipy's engine; with one, the kernel must load (a packaging slip,
# such as the C source missing from the install, fails test_kernel_is_in_use)
pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC") or "gcc") is None,
                                reason="no C compiler: A* keeps scipy's engine")


def test_kernel_is_in_use():
    assert grid_kernel.available()

# scipy with a priority queue (1.17 here) settles, of two nodes at exactly the same distance, the
# larger first; versions with Fibonacci heaps may settle the other first
_PQ_SCIPY = "Fibonacci" not in (dijkstra.__doc__ or "")


def _maps():
    rng = np.random.default_rng(7)
    out = [bench_grid(120), np.zeros((40, 57), dtype=bool)]
    for p in (0.05, 0.2, 0.35):
        out.append(rng.random((45, 70)) < p)
    rooms = np.zeros((50, 50), dtype=bool)
    rooms[25, :] = rooms[:, 25] = True
    rooms[25, 10] = rooms[25, 40] = rooms[10, 25] = False  # doors
    out.append(rooms)
    return out


def _sources(occ, k, rng):
    free = np.flatnonzero(~occ.reshape(-1))
    return [int(v) for v in rng.choice(free, size=min(k, free.size), replace=False)]


def _least_parent_unique(graph, dist, v):
    """Whether node v has one neighbour of least distance among those that give dist[v]."""
    st = graph.steps
    us = st.indices[st.indptr[v]:st.indptr[v + 1]]
    ws = st.data[st.indptr[v]:st.indptr[v + 1]]
    cand = us[dist[us] + ws == dist[v]]
    return np.count_nonzero(dist[cand] == dist[cand].min()) == 1


@pytest.mark.parametrize("limit", [math.inf, 37.5])
def test_distances_bitwise_and_predecessors_as_scipy(limit):
    rng = np.random.default_rng(1)
    for occ in _maps():
        graph = A._structure(occ)
        for src in _sources(occ, 4, rng):
            d_ref, p_ref = dijkstra(graph.steps, directed=True, indices=src,
                                    return_predecessors=True, limit=limit)
            d, p, n_settled = grid_kernel.dijkstra(occ, src, limit)
            assert np.array_equal(d, d_ref)  # bit for bit, inf included
            assert n_settled == np.count_nonzero(np.isfinite(d_ref))
            differ = np.flatnonzero(p != p_ref)
            # where the least parent is unique the choice does not depend on scipy's queue
            assert all(not _least_parent_unique(graph, d_ref, v) for v in differ)
            if _PQ_SCIPY:
                assert differ.size == 0


def test_ties_are_resolved_as_scipy_does():
    """In the bench's maze some 400 nodes have two least parents at exactly the same distance:
    the kernel takes scipy's."""
    if not _PQ_SCIPY:
        pytest.skip("this scipy's Dijkstra uses Fibonacci heaps: its ties may differ")
    occ = bench_grid(120)
    graph = A._structure(occ)
    src = 7373
    d_ref, p_ref = dijkstra(graph.steps, directed=True, indices=src, return_predecessors=True)
    ties = [v for v in np.flatnonzero(np.isfinite(d_ref))
            if v != src and not _least_parent_unique(graph, d_ref, v)]
    assert len(ties) > 20  # the case is exercised
    _, p, _ = grid_kernel.dijkstra(occ, src)
    assert np.array_equal(p[ties], p_ref[ties])


def test_blocked_source_reaches_nothing():
    occ = np.zeros((5, 6), dtype=bool)
    occ[2, 3] = True
    d, p, n = grid_kernel.dijkstra(occ, 2 * 6 + 3)
    assert n == 0 and np.all(np.isinf(d)) and np.all(p == grid_kernel.NULL_IDX)


def test_walk_equals_python_walk():
    rng = np.random.default_rng(2)
    n_pairs = 0
    for occ in _maps():
        graph = A._structure(occ)
        for src in _sources(occ, 3, rng):
            d, p, _ = grid_kernel.dijkstra(occ, src)
            reach = np.flatnonzero(np.isfinite(d))
            for g in rng.choice(reach, size=min(6, reach.size), replace=False):
                ref = A._straight_chain(graph.blocked, d.item, p, src, int(g))
                got = grid_kernel.walk(occ, d, p, src, int(g))
                assert np.array_equal(got, ref)
                n_pairs += 1
    assert n_pairs > 50


def test_walk_rejects_unreached_goal():
    occ = np.zeros((4, 4), dtype=bool)
    occ[:, 2] = True
    d, p, _ = grid_kernel.dijkstra(occ, 0)
    with pytest.raises(ValueError, match="not reached"):
        grid_kernel.walk(occ, d, p, 0, 3)


def test_astar_plans_equal_scipy_engine(monkeypatch):
    """Whole plans, far goals included (the plain search): the kernel changes no result."""
    rng = np.random.default_rng(3)
    calls = []
    plain = A._plain_search

    def counted(*args, **kw):
        calls.append(1)
        return plain(*args, **kw)

    monkeypatch.setattr(A, "_plain_search", counted)
    pairs = []
    for occ in _maps():
        free = np.argwhere(~occ)
        for _ in range(8):
            s, g = free[rng.integers(len(free), size=2)]
            pairs.append((occ, tuple(s), tuple(g)))
    occ = bench_grid(120)
    pairs.append((occ, (0, 0), (119, 119)))
    with_kernel = [astar(o, s, g) for o, s, g in pairs]
    n_plain = len(calls)
    A._CACHE.clear()  # landmarks again, by scipy
    monkeypatch.setenv("OPTSAMPLE_GRID_KERNEL", "0")
    assert not grid_kernel.available()
    without = [astar(o, s, g) for o, s, g in pairs]
    assert n_plain >= 5  # the plain search was exercised
    for a, b in zip(with_kernel, without):
        assert a.found == b.found
        assert np.array_equal(a.cells, b.cells)
        assert a.cost == b.cost and a.n_expanded == b.n_expanded


def test_unreachable_goal_counts_the_component(monkeypatch):
    occ = np.zeros((30, 30), dtype=bool)
    occ[:, 15] = True
    got = astar(occ, (0, 0), (29, 29))
    monkeypatch.setenv("OPTSAMPLE_GRID_KERNEL", "0")
    ref = astar(occ, (0, 0), (29, 29))
    assert not got.found and not ref.found
    assert got.n_expanded == ref.n_expanded == 30 * 15


def test_compile_source_builds_caches_and_reports_errors(tmp_path):
    src = "int osm_twice(int x) { return 2 * x; }\n"
    lib = compile_source(src, "osm_test_twice", ctypes.CDLL, folder=tmp_path)
    assert lib.osm_twice(21) == 42
    assert len(list(tmp_path.glob("osm_test_twice-*.so"))) == 1
    again = compile_source(src, "osm_test_twice", ctypes.CDLL, folder=tmp_path)  # from cache
    assert again.osm_twice(4) == 8
    with pytest.raises(JitError, match="osm_test_broken"):
        compile_source("int f( {", "osm_test_broken", ctypes.CDLL, folder=tmp_path)
