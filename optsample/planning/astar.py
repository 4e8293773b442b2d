"""A* graph search on an 8-connected occupancy grid (thesis Sec. 6.2, heuristic (6.8)).

The thesis's listing sorts OPEN by the heuristic alone and never re-parents a node (greedy
best-first search, docs/thesis-notes.md). This is real A*: OPEN is ordered by ``f = g + h`` and a node
is relaxed whenever a cheaper way to it appears. With the octile heuristic, which is admissible and
consistent on this grid, the returned path is optimal.

Two implementations of the same search:

* :func:`astar` runs A* as Dijkstra's algorithm on *reduced* step costs
  ``w'(u, v) = w(u, v) - h(u) + h(v)`` (compiled, ``scipy.sparse.csgraph.dijkstra``). With a
  consistent ``h`` these costs are >= 0, and the reduced distance of every node is
  ``d'(v) = g(v) + h(v) - h(start) = f(v) - h(start)``: Dijkstra settles nodes in the order of A*'s
  ``f``. Dijkstra's ``limit`` stops the search at reduced distance ``L``; every node whose true
  reduced distance is at most ``L`` is still exact (its shortest path only passes nodes of smaller
  reduced distance), so any ``L >= f(goal) - h(start)`` gives the exact goal distance and path.
  Such an ``L`` comes from an upper bound ``U`` on the goal's cost: the cost of the fewest-steps path
  that a breadth-first search (also compiled, ``breadth_first_order``) finds, ``L = U - h(start)``
  plus a rounding slack. The breadth-first search also says, before any Dijkstra, whether the goal
  is reachable at all. The graph's structure (which moves are allowed) is cached per occupancy
  array, so repeated plans on one map only recompute the reduced costs.
* :func:`astar_reference` is the textbook A* in pure Python (a binary heap of ``(f, -g, node)``):
  the readable reference the tests compare :func:`astar` against.

Grid convention (the same as :class:`~optsample.world.occupancy.OccupancyGrid`): ``occupancy[i, j]``
is row ``i`` (y) and column ``j`` (x); True = blocked. Cells are ``(i, j)`` integer pairs.
"""

from __future__ import annotations

import hashlib
import heapq
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from optsample.errors import ConfigError, SolverError

__all__ = ["Path", "NoPathError", "astar", "astar_reference", "astar_world", "octile", "grid_graph"]

_SQRT2 = math.sqrt(2.0)
# (di, dj, step length in grid steps)
_MOVES = (
    (-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
    (-1, -1, _SQRT2), (-1, 1, _SQRT2), (1, -1, _SQRT2), (1, 1, _SQRT2),
)


class NoPathError(SolverError):
    """No free path joins the start and the goal."""


def octile(cell: tuple[int, int], goal: tuple[int, int], spacing: float = 1.0) -> float:
    """Octile distance (6.8) in m, with delta_x, delta_y counted in grid steps (docs/thesis-notes.md):

    h = spacing * (sqrt(2) * min(|di|, |dj|) + | |di| - |dj| |).
    """
    di, dj = abs(cell[0] - goal[0]), abs(cell[1] - goal[1])
    return spacing * (_SQRT2 * min(di, dj) + abs(di - dj))


@dataclass(frozen=True, eq=False)
class Path:
    """Result of :func:`astar`.

    cells : (m, 2) int array of ``[i, j]`` from start to goal (empty when not found).
    cost : float, path length in m (sum of steps times spacing; inf when not found).
    found : bool.
    n_expanded : int, nodes taken off OPEN.
    start, goal : the (possibly snapped) start and goal cells.
    """

    cells: np.ndarray
    cost: float
    found: bool
    n_expanded: int
    start: tuple[int, int]
    goal: tuple[int, int]

    def to_world(self, origin=(0.0, 0.0), spacing: float = 1.0, *, grid=None) -> np.ndarray:
        """Cell centres (m, 2) in m: x = origin_x + (j + 0.5) spacing, y = origin_y + (i + 0.5)
        spacing; or through ``grid.cell_to_world`` when an OccupancyGrid is given."""
        if grid is not None:
            return grid.cell_to_world(self.cells) if len(self.cells) else np.zeros((0, 2))
        c = self.cells
        return np.column_stack(
            [origin[0] + (c[:, 1] + 0.5) * spacing, origin[1] + (c[:, 0] + 0.5) * spacing]
        ).astype(float)

    def corners(self) -> np.ndarray:
        """The cells where the path changes direction, with start and goal: (k, 2) int. Straight
        runs between them are free, so these are waypoints for the reference filter."""
        c = self.cells
        if len(c) <= 2:
            return c.copy()
        d = np.diff(c, axis=0)
        turn = np.any(d[1:] != d[:-1], axis=1)
        keep = np.concatenate([[True], turn, [True]])
        return c[keep]

    def raise_if_not_found(self) -> Path:
        """Return self, or raise NoPathError when no path was found."""
        if not self.found:
            raise NoPathError(f"no free path from cell {self.start} to cell {self.goal}")
        return self


def _check_cell(occ: np.ndarray, cell, name: str, snap: bool) -> tuple[int, int]:
    c = np.asarray(cell)
    if c.shape != (2,) or not np.issubdtype(c.dtype, np.integer):
        if c.shape == (2,) and np.all(np.equal(np.mod(c, 1), 0)):
            c = c.astype(int)
        else:
            raise ConfigError(f"{name} must be an integer cell (i, j), got {cell!r}")
    i, j = int(c[0]), int(c[1])
    ny, nx = occ.shape
    inside = 0 <= i < ny and 0 <= j < nx
    if inside and not occ[i, j]:
        return (i, j)
    if not snap:
        where = "inside a wall or no-fly cell" if inside else f"outside the grid {occ.shape}"
        raise ConfigError(f"{name} {(i, j)} is {where}; expected a free cell (or snap=True)")
    if occ.all():
        raise ConfigError("occupancy has no free cell to snap to")
    _, idx = ndimage.distance_transform_edt(occ, return_indices=True)
    i, j = min(max(i, 0), ny - 1), min(max(j, 0), nx - 1)
    return (int(idx[0][i, j]), int(idx[1][i, j]))


def _prepare(occupancy, start, goal, spacing: float, snap: bool):
    """Validated ``(occ, spacing, start, goal)`` for both implementations."""
    if hasattr(occupancy, "blocked") and hasattr(occupancy, "spacing"):
        spacing = occupancy.spacing
        occupancy = occupancy.blocked
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or occ.dtype != bool:
        raise ConfigError(
            f"occupancy must be a 2-D bool array, got dtype {occ.dtype} shape {occ.shape}"
        )
    if not (np.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"spacing must be > 0, got {spacing}")
    s = _check_cell(occ, start, "start", snap)
    g = _check_cell(occ, goal, "goal", snap)
    return occ, float(spacing), s, g


def astar(
    occupancy: np.ndarray,
    start,
    goal,
    *,
    spacing: float = 1.0,
    snap: bool = False,
) -> Path:
    """Shortest 8-connected path on an occupancy grid by A* with the octile heuristic (6.8).

    Runs as Dijkstra on the heuristic's reduced costs with a ``limit`` (module notes), in compiled
    code; the same result as :func:`astar_reference` (the same cost; among several shortest paths
    possibly another one).

    Parameters
    ----------
    occupancy : (ny, nx) bool array, True = blocked, indexed ``[i, j] = [row (y), col (x)]``;
        or an OccupancyGrid (its ``blocked`` and ``spacing`` are used).
    start, goal : (i, j) integer cells.
    spacing : float, cell size in m; step costs are 1 or sqrt(2) times spacing.
    snap : if True a start or goal in a blocked cell (or off the grid) moves to the nearest free
        cell; otherwise that is a ConfigError.

    Returns
    -------
    Path
        ``found=False`` (cost inf, no cells) when the goal cannot be reached; ``n_expanded`` is
        then the size of the start's component (what A* expands before it gives up), otherwise
        the number of nodes with ``f`` at most the goal's (what A* expands, up to ties).

    Notes
    -----
    A diagonal move is allowed only when both orthogonal cells it passes are free (no cutting of
    wall corners).
    """
    occ, spacing, s, g = _prepare(occupancy, start, goal, spacing, snap)
    ny, nx = occ.shape
    s_idx, g_idx = s[0] * nx + s[1], g[0] * nx + g[1]
    if s_idx == g_idx:
        return Path(np.array([s], dtype=int), 0.0, True, 1, s, g)
    graph = _structure(occ)
    h = _H_SCALE * _octile_field(ny, nx, g)
    reduced = _reduced(graph, h)
    # Cheap tries first: small limits suffice when the heuristic is nearly exact (open maps).
    for limit in _FIRST_LIMITS:
        limit = limit + 2.0 * (1.0 - _H_SCALE) * h[s_idx]
        dist, pred = dijkstra(reduced, directed=True, indices=s_idx, limit=limit,
                              return_predecessors=True)
        if np.isfinite(dist[g_idx]):
            break
    else:
        order, bfs_pred = breadth_first_order(graph.steps, s_idx, directed=True,
                                              return_predecessors=True)
        if bfs_pred[g_idx] < 0:
            return Path(np.zeros((0, 2), dtype=int), math.inf, False, int(order.size), s, g)
        # a real path's cost bounds the goal's: d(goal) <= upper, so this limit is exact
        upper = _chain_cost(_chain(bfs_pred, s_idx, g_idx), nx)
        limit = (upper - h[s_idx]) * (1.0 + 1e-12) + 1e-9  # slack for the rounded sums
        dist, pred = dijkstra(reduced, directed=True, indices=s_idx, limit=limit,
                              return_predecessors=True)
        if not np.isfinite(dist[g_idx]):  # cannot happen (upper is a path's cost); never hide it
            raise SolverError(f"reduced-cost search did not reach goal {g} within limit {limit}")
    idx = _straight_chain(occ, dist + h[s_idx] - h, pred, s_idx, g_idx)
    n_expanded = int(np.count_nonzero(dist <= dist[g_idx]))
    cells = np.column_stack([idx // nx, idx % nx]).astype(int)
    return Path(cells, _chain_cost(idx, nx) * spacing, True, n_expanded, s, g)


def astar_reference(
    occupancy: np.ndarray,
    start,
    goal,
    *,
    spacing: float = 1.0,
    snap: bool = False,
) -> Path:
    """:func:`astar` as textbook A* in pure Python: the readable reference (slow on big grids).

    Same parameters and result as :func:`astar`; ``n_expanded`` counts the nodes taken off OPEN.
    Ties in ``f`` are broken towards larger ``g`` (deeper nodes), which does not affect
    optimality.
    """
    occ, spacing, s, g = _prepare(occupancy, start, goal, spacing, snap)
    ny, nx = occ.shape
    free = ~occ
    gi, gj = g

    def h(i: int, j: int) -> float:
        di, dj = abs(i - gi), abs(j - gj)
        return _SQRT2 * min(di, dj) + abs(di - dj)

    n = ny * nx
    gcost = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=bool)
    s_idx, g_idx = s[0] * nx + s[1], gi * nx + gj
    gcost[s_idx] = 0.0
    heap = [(h(*s), 0.0, s_idx)]
    n_expanded = 0
    free_l = free.tolist()  # list-of-lists is faster than numpy scalar indexing in the loop
    while heap:
        f, neg_g, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        n_expanded += 1
        if u == g_idx:
            break
        gu = -neg_g
        ui, uj = divmod(u, nx)
        for di, dj, step in _MOVES:
            vi, vj = ui + di, uj + dj
            if vi < 0 or vi >= ny or vj < 0 or vj >= nx or not free_l[vi][vj]:
                continue
            if di != 0 and dj != 0 and not (free_l[ui][vj] and free_l[vi][uj]):
                continue
            v = vi * nx + vj
            if closed[v]:
                continue
            gv = gu + step
            if gv < gcost[v]:
                gcost[v] = gv
                parent[v] = u
                heapq.heappush(heap, (gv + h(vi, vj), -gv, v))
    if not closed[g_idx]:
        return Path(np.zeros((0, 2), dtype=int), math.inf, False, n_expanded, s, g)
    chain = [g_idx]
    while chain[-1] != s_idx:
        chain.append(int(parent[chain[-1]]))
    chain.reverse()
    idx = np.array(chain, dtype=np.int64)
    cells = np.column_stack([idx // nx, idx % nx]).astype(int)
    return Path(cells, float(gcost[g_idx]) * spacing, True, n_expanded, s, g)



@dataclass(frozen=True, eq=False)
class _Structure:
    """The 8-connected graph of one occupancy array: ``steps`` (CSR, step lengths in grid
    steps, nodes ``i * nx + j``, columns sorted in each row); ``tails`` and ``heads``, each
    entry's row and column as int64 (for fast gathers)."""

    steps: sparse.csr_matrix
    tails: np.ndarray
    heads: np.ndarray


#: The heuristic used by :func:`astar` is this fraction of the octile distance: still consistent
#: (hence exact), and every reduced cost is then > 0, which breaks the large plateaus of equal
#: ``f`` (zero reduced cost along the heuristic's own directions) that made the search about
#: 1.4x slower; it widens the searched set only by nodes with ``f`` within 0.1 % of the goal's.
_H_SCALE = 1.0 - 1e-3
#: Limits tried first (grid steps, plus twice the heuristic's 0.1 % shortfall at the start): they
#: suffice for a path a few cells longer than the octile distance and cost little when they do
#: not; beyond them a breadth-first search bounds the cost (module notes).
_FIRST_LIMITS = (4.0, 32.0)

_CACHE: OrderedDict[tuple, _Structure] = OrderedDict()
_CACHE_SIZE = 4
_CACHE_LOCK = threading.Lock()
# Moves in the order of their node offsets (di * nx + dj ascending), so CSR rows come out sorted.
_SORTED_MOVES = sorted(_MOVES, key=lambda m: (m[0], m[1]))


def _structure(occ: np.ndarray) -> _Structure:
    """The allowed moves of ``occ`` (cached by its shape and contents; a few maps are kept)."""
    key = (occ.shape, hashlib.blake2b(np.packbits(occ).tobytes(), digest_size=16).digest())
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    ny, nx = occ.shape
    free = ~occ
    pad = np.pad(free, 1, constant_values=False)
    ok = np.empty((ny, nx, 8), dtype=bool)
    for k, (di, dj, _) in enumerate(_SORTED_MOVES):
        m = free & pad[1 + di:1 + di + ny, 1 + dj:1 + dj + nx]
        if di != 0 and dj != 0:  # no corner cutting: both orthogonal cells free
            m &= pad[1:1 + ny, 1 + dj:1 + dj + nx] & pad[1 + di:1 + di + ny, 1:1 + nx]
        ok[:, :, k] = m
    pos = np.flatnonzero(ok)
    node, k = np.divmod(pos, 8)
    offset = np.array([di * nx + dj for di, dj, _ in _SORTED_MOVES], dtype=np.int64)
    length = np.array([step for _, _, step in _SORTED_MOVES])
    counts = np.count_nonzero(ok.reshape(ny * nx, 8), axis=1)
    indptr = np.zeros(ny * nx + 1, dtype=np.int32)
    np.cumsum(counts, out=indptr[1:])
    steps = sparse.csr_matrix(
        (length[k], (node + offset[k]).astype(np.int32), indptr), shape=(ny * nx, ny * nx))
    out = _Structure(steps, node, node + offset[k])
    with _CACHE_LOCK:
        _CACHE[key] = out
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return out


def _reduced(graph: _Structure, h: np.ndarray) -> sparse.csr_matrix:
    """The graph with reduced step costs ``w(u, v) - h(u) + h(v)`` (h: (ny * nx,), grid steps),
    sharing the structure's index arrays."""
    data = h[graph.heads]
    data -= h[graph.tails]
    data += graph.steps.data  # >= (1 - _H_SCALE) * step > 0 for the scaled octile h
    return sparse.csr_matrix((data, graph.steps.indices, graph.steps.indptr),
                             shape=graph.steps.shape, copy=False)


def _octile_field(ny: int, nx: int, goal: tuple[int, int]) -> np.ndarray:
    """(ny * nx,) octile distance (6.8) of every cell to ``goal``, in grid steps."""
    di = np.abs(np.arange(ny) - goal[0])[:, None]
    dj = np.abs(np.arange(nx) - goal[1])[None, :]
    return (_SQRT2 * np.minimum(di, dj) + np.abs(di - dj)).ravel()


def _chain(pred: np.ndarray, s_idx: int, g_idx: int) -> np.ndarray:
    """Node indices from ``s_idx`` to ``g_idx`` along a predecessor array."""
    chain = [g_idx]
    while chain[-1] != s_idx:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    return np.array(chain, dtype=np.int64)


def _straight_chain(occ: np.ndarray, g: np.ndarray, pred: np.ndarray, s_idx: int,
                    g_idx: int) -> np.ndarray:
    """A shortest path from ``s_idx`` to ``g_idx`` with long straight runs: walking back from the
    goal, keep the current direction whenever its cell is a predecessor on a shortest path
    (``g(u) + w(u, v) = g(v)``; the costs a + b sqrt(2) of distinct paths differ by far more than
    the rounding tolerance), else take Dijkstra's predecessor. Among equal-cost paths Dijkstra's
    own choice zig-zags, and every corner is a waypoint for the planners that follow the path.

    g : (ny * nx,) distances from the start in grid steps (inf where not settled).
    """
    ny, nx = occ.shape
    free = ~occ
    tol = 1e-9 * (1.0 + float(g[g_idx]))
    chain = [g_idx]
    v, move = g_idx, None
    while v != s_idx:
        u = -1
        if move is not None:
            di, dj, step = move
            vi, vj = divmod(v, nx)
            ui, uj = vi - di, vj - dj
            if (0 <= ui < ny and 0 <= uj < nx and free[ui, uj]
                    and (di == 0 or dj == 0 or (free[ui, vj] and free[vi, uj]))
                    and abs(g[ui * nx + uj] + step - g[v]) <= tol):
                u = ui * nx + uj
        if u < 0:
            u = int(pred[v])
            (ui, uj), (vi, vj) = divmod(u, nx), divmod(v, nx)
            di, dj = vi - ui, vj - uj
            move = (di, dj, _SQRT2 if di != 0 and dj != 0 else 1.0)
        chain.append(u)
        v = u
    chain.reverse()
    return np.array(chain, dtype=np.int64)


def _chain_cost(idx: np.ndarray, nx: int) -> float:
    """Length in grid steps of a chain of neighbouring nodes (1 straight, sqrt(2) diagonal)."""
    i, j = np.divmod(idx, nx)
    n_diag = int(np.count_nonzero((np.diff(i) != 0) & (np.diff(j) != 0)))
    return (len(idx) - 1 - n_diag) + _SQRT2 * n_diag


def astar_world(grid, start_xy, goal_xy, *, snap: bool = True) -> Path:
    """A* between two world points (m) on an OccupancyGrid; by default both snap to free cells.

    The path's world waypoints are ``path.to_world(grid=grid)``.
    """
    s = grid.world_to_cell(np.asarray(start_xy, dtype=float))[0]
    g = grid.world_to_cell(np.asarray(goal_xy, dtype=float))[0]
    return astar(grid.blocked, s, g, spacing=grid.spacing, snap=snap)


def grid_graph(occupancy: np.ndarray, spacing: float = 1.0):
    """The same 8-connected graph A* searches, as a scipy.sparse CSR matrix of step lengths (m),
    nodes numbered ``i * nx + j``; for checking A* against ``scipy.sparse.csgraph.dijkstra``."""
    from scipy import sparse

    occ = np.asarray(occupancy, dtype=bool)
    ny, nx = occ.shape
    free = ~occ
    pad = np.pad(free, 1, constant_values=False)
    rows, cols, vals = [], [], []
    I, J = np.nonzero(free)
    for di, dj, step in _MOVES:
        ok = pad[I + 1 + di, J + 1 + dj]
        if di != 0 and dj != 0:
            ok &= pad[I + 1, J + 1 + dj] & pad[I + 1 + di, J + 1]
        rows.append((I * nx + J)[ok])
        cols.append(((I + di) * nx + (J + dj))[ok])
        vals.append(np.full(int(ok.sum()), step * spacing))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    return sparse.csr_matrix((v, (r, c)), shape=(ny * nx, ny * nx))
