"""Benchmark: A* (optsample.planning.astar) against ``scipy.sparse.csgraph.dijkstra`` on the same
8-connected graph of a 500 x 500 maze (section ``problem2``; 200 x 200 with ``--quick``).

What is compared, in one process and interleaved (each round times every contender once):

* the same start/goal pairs: three starts (a corner, and the cells nearest the centre and the
  opposite corner on the same side that the first corner reaches) and for each a goal *near*
  (shortest-path cost 15-40 cells), *mid* (150-300 cells) and *far* (at least 80 % of the
  start's largest finite cost; from the corner, the opposite corner, the pair this benchmark
  used before), drawn with a fixed seed from Dijkstra's own distances;
* ``astar(occ, start, goal)``, a full plan (validation, heuristic, search, path), on a map whose
  move structure is cached (as in a mission, which plans many times on one map);
* ``dijkstra(graph, indices=start)`` (distances only) and with ``return_predecessors=True`` (what
  a path needs) on a prebuilt ``grid_graph``: scipy cannot stop at a goal, so it settles the
  start's whole component whatever the goal; its graph build is timed apart.

Reported: per class the median over its pairs of the per-pair median times and of the ratio A* /
Dijkstra (distances only) and A* / Dijkstra with predecessors; the largest relative difference
between A*'s cost and Dijkstra's over all pairs (must be <= 1e-9); the first call on a new map
(structure build included) against Dijkstra plus its graph build; the pure-Python reference A*
once on the far corner pair; an empty grid corner to corner. ``astar_engine`` says which engine
A*'s plain search used (the compiled grid kernel, :mod:`optsample.planning.grid_kernel`, or
scipy's where no C compiler works); the far class is timed again with scipy's engine
(:func:`optsample.fastpath.legacy_paths`) in the same rounds, as the before/after ratio of that
change.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from optsample.bench import median_time

__all__ = ["run", "astar_vs_dijkstra", "bench_grid", "bench_pairs"]

#: Shortest-path cost bands (grid steps) of the near and mid classes; far is >= 80 % of the max.
_NEAR = (15.0, 40.0)
_MID = (150.0, 300.0)
_FAR_FRACTION = 0.8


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
    """``(class, start, goal, dijkstra_cost)`` for the three starts and three classes (module
    notes); the costs are Dijkstra's on ``graph`` (grid steps)."""
    from scipy.sparse.csgraph import dijkstra

    n = occ.shape[0]
    rng = np.random.default_rng(seed)
    main = np.isfinite(dijkstra(graph, indices=0)).reshape(n, n)  # the corner's component
    cells = np.argwhere(main)
    centre = cells[np.argmin(np.abs(cells - n // 2).sum(axis=1))]
    other = cells[np.argmin(np.abs(cells - [n - 1, 0]).sum(axis=1))]
    starts = [(0, 0), (int(centre[0]), int(centre[1])), (int(other[0]), int(other[1]))]
    pairs = []
    for s in starts:
        d = dijkstra(graph, indices=s[0] * n + s[1])
        finite = np.isfinite(d)
        for name, (lo, hi) in (("near", _NEAR), ("mid", _MID),
                               ("far", (_FAR_FRACTION * d[finite].max(), np.inf))):
            if name == "far" and s == (0, 0):
                g_idx = (n - 1) * n + (n - 1)
            else:
                cand = np.flatnonzero(finite & (d >= lo) & (d <= hi))
                g_idx = int(rng.choice(cand))
            pairs.append((name, s, (g_idx // n, g_idx % n), float(d[g_idx])))
    return pairs


def astar_vs_dijkstra(quick: bool = False) -> dict:
    """Median times (s) of A* and of scipy's Dijkstra on the same pairs, per class, their ratios
    and the cost agreement (module notes)."""
    import sys

    from scipy.sparse.csgraph import dijkstra

    from optsample.fastpath import legacy_paths
    from optsample.planning import grid_kernel
    from optsample.planning.astar import astar, astar_reference, grid_graph

    astar_module = sys.modules["optsample.planning.astar"]  # the package exports the function
    n = 200 if quick else 500
    repeat = 3 if quick else 7
    occ = bench_grid(n)
    t0 = time.perf_counter()
    graph = grid_graph(occ)
    t_graph = time.perf_counter() - t0
    pairs = bench_pairs(occ, graph)

    astar_module._CACHE.clear()
    t0 = time.perf_counter()
    astar(occ, (0, 0), (n - 1, n - 1))
    t_first = time.perf_counter() - t0
    for _, s, g, _ in pairs:  # warm: the grid's structures (and its transpose's) are cached
        astar(occ, s, g)

    times = {k: [[] for _ in pairs] for k in ("astar", "dij", "dij_pred")}
    max_rel = 0.0
    expanded = []
    for _ in range(repeat):
        for p, (_, s, g, cost) in enumerate(pairs):
            t0 = time.perf_counter()
            path = astar(occ, s, g)
            times["astar"][p].append(time.perf_counter() - t0)
            src = s[0] * n + s[1]
            t0 = time.perf_counter()
            dijkstra(graph, indices=src)
            times["dij"][p].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dijkstra(graph, indices=src, return_predecessors=True)
            times["dij_pred"][p].append(time.perf_counter() - t0)
            max_rel = max(max_rel, abs(path.cost - cost) / max(cost, 1.0))
            if len(expanded) < len(pairs):
                expanded.append(path.n_expanded)
    med = {k: [statistics.median(t) for t in v] for k, v in times.items()}
    n_free = int(np.count_nonzero(~occ))
    out: dict = {
        "astar_grid": f"{n}x{n}",
        "astar_pairs": "; ".join(f"{c} {s}->{g} cost {cost:.1f}" for c, s, g, cost in pairs),
        "astar_timing": f"median of {repeat} interleaved rounds per pair, then median over the "
                        "class's 3 pairs; Dijkstra = one source to all nodes, graph prebuilt",
        "astar_cost_max_rel_diff_vs_dijkstra": max_rel,
        "astar_cost_equal_1e-9": bool(max_rel <= 1e-9),
    }
    for cls in ("near", "mid", "far"):
        ps = [p for p, pair in enumerate(pairs) if pair[0] == cls]
        out[f"astar_{cls}_median_s"] = statistics.median(med["astar"][p] for p in ps)
        out[f"dijkstra_{cls}_median_s"] = statistics.median(med["dij"][p] for p in ps)
        out[f"astar_over_dijkstra_{cls}"] = statistics.median(
            med["astar"][p] / med["dij"][p] for p in ps)
        out[f"astar_over_dijkstra_with_pred_{cls}"] = statistics.median(
            med["astar"][p] / med["dij_pred"][p] for p in ps)
        out[f"astar_{cls}_expanded_fraction"] = statistics.median(
            expanded[p] / n_free for p in ps)

    out["astar_engine"] = ("compiled grid kernel (C)" if grid_kernel.available()
                           else "scipy (no working C compiler)")
    if grid_kernel.available():  # the far class again with scipy's engine, in the same rounds
        far = [p for p, pair in enumerate(pairs) if pair[0] == "far"]
        t_k, t_s, t_d = ([[] for _ in far] for _ in range(3))
        for _ in range(repeat):
            for q, p in enumerate(far):
                _, s, g, _ = pairs[p]
                t0 = time.perf_counter()
                astar(occ, s, g)
                t_k[q].append(time.perf_counter() - t0)
                with legacy_paths():
                    t0 = time.perf_counter()
                    astar(occ, s, g)
                    t_s[q].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                dijkstra(graph, indices=s[0] * n + s[1])
                t_d[q].append(time.perf_counter() - t0)
        med_k = [statistics.median(t) for t in t_k]
        med_s = [statistics.median(t) for t in t_s]
        med_d = [statistics.median(t) for t in t_d]
        out["astar_scipy_engine_over_dijkstra_far"] = statistics.median(
            a / d for a, d in zip(med_s, med_d))
        out["astar_kernel_over_scipy_engine_far"] = statistics.median(
            a / b for a, b in zip(med_k, med_s))

    corner = next(p for p, pair in enumerate(pairs) if pair[0] == "far" and pair[1] == (0, 0))
    t_ref, _ = median_time(lambda: astar_reference(occ, (0, 0), (n - 1, n - 1)), repeat=1,
                           warmup=0)
    ref = astar_reference(occ, (0, 0), (n - 1, n - 1))
    out.update({
        "astar_far_corner_s": med["astar"][corner],
        "dijkstra_far_corner_s": med["dij"][corner],
        "astar_over_dijkstra_far_corner": med["astar"][corner] / med["dij"][corner],
        "astar_first_call_s": t_first,
        "dijkstra_graph_build_s": t_graph,
        "astar_first_call_over_dijkstra_with_build": t_first / (med["dij"][corner] + t_graph),
        "astar_reference_python_s": t_ref,
        "astar_reference_over_astar_far_corner": t_ref / med["astar"][corner],
        "astar_reference_cost_rel_diff": abs(ref.cost - pairs[corner][3]) / pairs[corner][3],
    })
    open_occ = np.zeros((n, n), dtype=bool)
    astar(open_occ, (0, 0), (n - 1, n - 1))
    t_open, _ = median_time(lambda: astar(open_occ, (0, 0), (n - 1, n - 1)), repeat=repeat)
    open_graph = grid_graph(open_occ)
    t_dij_open, _ = median_time(lambda: dijkstra(open_graph, indices=0), repeat=repeat)
    out.update({
        "astar_open_grid_median_s": t_open,
        "dijkstra_open_grid_median_s": t_dij_open,
        "astar_over_dijkstra_open_grid": t_open / t_dij_open,
    })
    return out


def run(quick: bool = False) -> dict:
    """The A* part of the ``problem2`` bench section."""
    return astar_vs_dijkstra(quick)
