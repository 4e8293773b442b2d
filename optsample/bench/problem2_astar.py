"""Benchmark: A* (optsample.planning.astar) on a 500 x 500 grid against
``scipy.sparse.csgraph.dijkstra`` on the same 8-connected graph (issue 5, section ``problem2``).

``run(quick)`` returns plain numbers; :func:`astar_vs_dijkstra` is the part the ``problem2``
section can include. The grid is a room-like maze (long walls with openings) plus random
blocked cells, fixed by a seed; start and goal are opposite corners. Dijkstra is timed for one
source to all nodes (what csgraph offers; ``limit`` cannot stop it at the goal) and the graph
build is timed separately, so the ratio compares the searches alone.
"""

from __future__ import annotations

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
    """Median times (s) of A* and of Dijkstra on the same grid, their ratio and the costs."""
    from scipy.sparse.csgraph import dijkstra

    from optsample.planning.astar import astar, grid_graph

    n = 200 if quick else 500
    repeat = 2 if quick else 3
    occ = bench_grid(n)
    start, goal = (0, 0), (n - 1, n - 1)
    t_astar, _ = median_time(lambda: astar(occ, start, goal), repeat=repeat)
    t_graph, _ = median_time(lambda: grid_graph(occ), repeat=repeat)
    graph = grid_graph(occ)
    t_dij, _ = median_time(lambda: dijkstra(graph, indices=0), repeat=repeat)
    path = astar(occ, start, goal)
    d = float(dijkstra(graph, indices=0)[goal[0] * n + goal[1]])
    return {
        "astar_grid": f"{n}x{n}",
        "astar_median_s": t_astar,
        "astar_expanded": int(path.n_expanded),
        "dijkstra_median_s": t_dij,
        "dijkstra_graph_build_s": t_graph,
        "astar_over_dijkstra": t_astar / t_dij if t_dij > 0 else float("nan"),
        "astar_cost": float(path.cost),
        "dijkstra_cost": d,
    }


def run(quick: bool = False) -> dict:
    """The A* part of the ``problem2`` bench section."""
    return astar_vs_dijkstra(quick)
