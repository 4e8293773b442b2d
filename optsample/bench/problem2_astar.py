"""Benchmark: A* (optsample.planning.astar) on a 500 x 500 grid against
``scipy.sparse.csgraph.dijkstra`` on the same 8-connected graph (section ``problem2``), with the
pure-Python reference A* (``astar_reference``) timed once, and both searches on an empty grid of
the same size (where A*'s heuristic is exact and the search stays near the diagonal).

``run(quick)`` returns plain numbers; :func:`astar_vs_dijkstra` is the part the ``problem2``
section can include. The grid is a room-like maze (long walls with openings) plus random
blocked cells, fixed by a seed; start and goal are opposite corners. Dijkstra is timed for one
source to all nodes (what csgraph offers; ``limit`` cannot stop it at the goal) and the graph
build is timed separately, so the ratio compares the searches alone.
"""

from __future__ import annotations

import time

import numpy as np

from optsample.bench import median_time

__all__ = ["run", "astar_vs_dijkstra", "bench_grid"]


def bench_grid(n: int, seed: int = 0) -> np.ndarray:
    """(n, n) bool occupancy: a wall every n/10 columns with two openings each, 10% speckle;
    the corners (0, 0) and (n-1, n-1) free."""
    rng = np.random.default_rng(seed)
    occ = rng.random((n, n)) < 0.10
    step = max(n // 10, 3)
    for j in range(step, n - 1, step):
        occ[:, j] = True
        for _ in range(2):
            a = int(rng.integers(0, n - 3))
            occ[a:a + 3, j] = False
    occ[0, 0] = occ[-1, -1] = False
    return occ


def astar_vs_dijkstra(quick: bool = False) -> dict:
    """Median times (s) of A* (compiled, and the pure-Python reference) and of Dijkstra on the
    same grid, their ratios and the costs.

    ``astar_median_s`` is a repeated plan on one map (the move structure cached, as in a mission);
    ``astar_first_call_s`` includes building that structure (a map never seen), to be compared
    with Dijkstra's search plus its graph build.
    """
    import sys

    from scipy.sparse.csgraph import dijkstra

    from optsample.planning.astar import astar, astar_reference, grid_graph

    astar_module = sys.modules["optsample.planning.astar"]  # the package exports the function
    n = 200 if quick else 500
    repeat = 3 if quick else 7
    occ = bench_grid(n)
    start, goal = (0, 0), (n - 1, n - 1)
    astar_module._CACHE.clear()
    t0 = time.perf_counter()
    path = astar(occ, start, goal)
    t_first = time.perf_counter() - t0
    t_astar, _ = median_time(lambda: astar(occ, start, goal), repeat=repeat)
    t_ref, _ = median_time(lambda: astar_reference(occ, start, goal), repeat=1, warmup=0)
    t_graph, _ = median_time(lambda: grid_graph(occ), repeat=repeat)
    graph = grid_graph(occ)
    t_dij, _ = median_time(lambda: dijkstra(graph, indices=0), repeat=repeat)
    ref = astar_reference(occ, start, goal)
    d = float(dijkstra(graph, indices=0)[goal[0] * n + goal[1]])
    open_occ = np.zeros((n, n), dtype=bool)
    astar(open_occ, start, goal)
    t_open, _ = median_time(lambda: astar(open_occ, start, goal), repeat=repeat)
    open_graph = grid_graph(open_occ)
    t_dij_open, _ = median_time(lambda: dijkstra(open_graph, indices=0), repeat=repeat)
    return {
        "astar_grid": f"{n}x{n}",
        "astar_median_s": t_astar,
        "astar_first_call_s": t_first,
        "astar_reference_python_s": t_ref,
        "astar_expanded": int(path.n_expanded),
        "astar_reference_expanded": int(ref.n_expanded),
        "dijkstra_median_s": t_dij,
        "dijkstra_graph_build_s": t_graph,
        "astar_over_dijkstra": t_astar / t_dij if t_dij > 0 else float("nan"),
        "astar_first_call_over_dijkstra_with_build": t_first / (t_dij + t_graph),
        "astar_reference_over_astar": t_ref / t_astar if t_astar > 0 else float("nan"),
        "astar_cost": float(path.cost),
        "astar_reference_cost": float(ref.cost),
        "dijkstra_cost": d,
        "astar_open_grid_median_s": t_open,
        "dijkstra_open_grid_median_s": t_dij_open,
        "astar_over_dijkstra_open_grid": t_open / t_dij_open if t_dij_open > 0 else float("nan"),
    }


def run(quick: bool = False) -> dict:
    """The A* part of the ``problem2`` bench section."""
    return astar_vs_dijkstra(quick)
