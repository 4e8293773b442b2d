"""Benchmark: A* (:mod:`optsample.planning.astar`) against ``scipy.sparse.csgraph.dijkstra`` on the
same 8-connected graph, on a large maze and on one of the studies' size (:func:`bench_grid`,
:func:`bench_pairs`); the design of the timing is in docs/performance.md.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

__all__ = ["run", "astar_vs_dijkstra", "bench_grid", "bench_pairs"]

#: Cost bands of the goal classes, as fractions of the start's largest finite cost.
_CLASSES = {"near": (0.03, 0.10), "mid": (0.40, 0.60), "far": (0.80, 1.00)}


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


def bench_pairs(occ: np.ndarray, graph, seed: int = 1) -> list[tuple[str, tuple, tuple, float]]:
    """``(class, start, goal, dijkstra_cost)`` for the three starts and three classes
    (docs/performance.md); the costs are Dijkstra's on ``graph`` (grid steps)."""
    from scipy.sparse.csgraph import dijkstra

    n = occ.shape[0]
    rng = np.random.default_rng(seed)
    cells = np.argwhere(np.isfinite(dijkstra(graph, indices=0)).reshape(n, n))
    centre = cells[np.argmin(np.abs(cells - n // 2).sum(axis=1))]
    other = cells[np.argmin(np.abs(cells - [n - 1, 0]).sum(axis=1))]
    pairs = []
    for s in [(0, 0), tuple(int(v) for v in centre), tuple(int(v) for v in other)]:
        d = dijkstra(graph, indices=s[0] * n + s[1])
        top = d[np.isfinite(d)].max()
        for name, (lo, hi) in _CLASSES.items():
            if name == "far" and s == (0, 0):
                g_idx = n * n - 1
            else:
                g_idx = int(rng.choice(np.flatnonzero((d >= lo * top) & (d <= hi * top))))
            pairs.append((name, s, (g_idx // n, g_idx % n), float(d[g_idx])))
    return pairs


def astar_vs_dijkstra(n: int, repeat: int) -> dict:
    """Median times (s) of A* and of scipy's Dijkstra on the pairs of an ``n x n`` maze, per
    class, their ratio and the cost agreement."""
    from scipy.sparse.csgraph import dijkstra

    from optsample.planning.astar import astar, grid_graph

    occ = bench_grid(n)
    graph = grid_graph(occ)
    pairs = bench_pairs(occ, graph)
    times = {k: [[] for _ in pairs] for k in ("astar", "dijkstra")}
    max_rel = 0.0
    for _ in range(repeat):
        for p, (_, s, g, cost) in enumerate(pairs):
            t0 = time.perf_counter()
            path = astar(occ, s, g)
            times["astar"][p].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dijkstra(graph, indices=s[0] * n + s[1], return_predecessors=True)
            times["dijkstra"][p].append(time.perf_counter() - t0)
            max_rel = max(max_rel, abs(path.cost - cost) / max(cost, 1.0))
    med = {k: [statistics.median(t) for t in v] for k, v in times.items()}
    key = f"astar_{n}x{n}"
    out: dict = {
        f"{key}_pairs": "; ".join(f"{c} {s}->{g} cost {cost:.1f}" for c, s, g, cost in pairs),
        f"{key}_cost_max_rel_diff_vs_dijkstra": max_rel,
        f"{key}_cost_equal_1e-9": bool(max_rel <= 1e-9),
    }
    for cls in _CLASSES:
        ps = [p for p, pair in enumerate(pairs) if pair[0] == cls]
        out[f"{key}_{cls}_median_s"] = statistics.median(med["astar"][p] for p in ps)
        out[f"{key}_{cls}_dijkstra_median_s"] = statistics.median(med["dijkstra"][p] for p in ps)
        out[f"{key}_{cls}_over_dijkstra"] = statistics.median(
            med["astar"][p] / med["dijkstra"][p] for p in ps)
    return out


def run(quick: bool = False) -> dict:
    """The A* part of the ``problem2`` bench section: the large maze and the studies' size."""
    out = {"astar_timing": "median of interleaved rounds per pair, then median over the class's "
                           "3 pairs; Dijkstra = one source to all nodes with predecessors, graph "
                           "prebuilt"}
    out.update(astar_vs_dijkstra(200 if quick else 500, 3 if quick else 7))
    out.update(astar_vs_dijkstra(80, 5 if quick else 15))
    return out
