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
  reduced distance), so any ``L >= f(goal) - h(start)`` gives the exact goal distance and path,
  and a search that misses the goal proves ``f(goal) - h(start) > L``. The searches try
  ``L = 4, 16, 64, ...`` grid steps. Each runs on a subgraph built for its ``L`` only: a node it
  can settle has ``octile(start, v) + h(v) <= h(start) + L`` (the octile distance is the
  obstacle-free path length, a lower bound on ``g``), an ellipse about start and goal, so only
  the moves out of the ellipse's cells are kept and only their reduced costs are computed (the
  grid is transposed first when that puts start and goal on fewer rows). When the next ellipse
  would hold more than a tenth of the grid's moves the heuristic is poor here (walls force long
  detours) and A* would expand much of the grid anyway: the search then runs as plain Dijkstra on
  the step lengths, in the compiled grid kernel (:mod:`optsample.planning.grid_kernel`: the
  same distances and predecessors as scipy's, about 2x faster on a maze; scipy's where no C
  compiler works), which needs no per-goal costs, and A*'s result follows from it (every node
  with ``g(v) <= g(goal)`` is exact: the same cost, the same
  straightened path, ``n_expanded`` counted as A*'s closed set ``g + h <= g(goal)``). That
  Dijkstra stops at an upper bound on the goal's distance: the length of a real path along the
  shortest-path trees of a few landmark cells (``_tree_upper``; often the exact distance on maps
  whose walls have few openings), so it settles little beyond the goal's distance. The graph's
  structure (which moves are allowed) and the landmarks are cached per occupancy array, so
  repeated plans on one map only compute the reduced costs they use. docs/performance.md has the
  measured times.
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
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import dijkstra

from optsample import fastpath
from optsample.errors import ConfigError, SolverError
from optsample.planning import grid_kernel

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

    Runs as Dijkstra on the heuristic's reduced costs with a ``limit``, or as plain Dijkstra where
    the heuristic is poor (module notes), in compiled code; the same result as
    :func:`astar_reference` (the same cost; among several shortest paths possibly another one).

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
    # Search the grid or its transpose, whichever puts start and goal on fewer rows: a search only
    # touches the rows its limit can reach (_band), at the full width of the grid.
    if (abs(s[0] - g[0]) + 1) * nx <= (abs(s[1] - g[1]) + 1) * ny:
        cells, n_expanded = _search(occ, s, g)
    else:
        cells, n_expanded = _search(np.ascontiguousarray(occ.T), s[::-1], g[::-1])
        cells = cells[:, ::-1] if cells is not None else None
    if cells is None:
        return Path(np.zeros((0, 2), dtype=int), math.inf, False, n_expanded, s, g)
    cells = np.ascontiguousarray(cells, dtype=int)
    return Path(cells, _chain_cost(cells[:, 0] * nx + cells[:, 1], nx) * spacing, True,
                n_expanded, s, g)


def _search(occ: np.ndarray, s: tuple[int, int], g: tuple[int, int]):
    """:func:`astar`'s search on ``occ`` (start != goal): ``(cells, n_expanded)``, cells (m, 2)
    from start to goal or None when the goal cannot be reached."""
    graph = _structure(occ)
    nnz = graph.steps.nnz
    h_start = _H_SCALE * octile(s, g)
    # Cheap tries first: small limits suffice when the heuristic is nearly exact (open maps), and
    # each searches only the rows its limit can reach; a try is made only while it stays small.
    # A try whose limit is below the goal's reduced distance fails: where the first try's
    # ellipse is large, the landmarks' lower bound on the path (_bounds) tells which tries
    # would, and those are not made; the same tries as before decide the result.
    limit = _FIRST_LIMIT + 2.0 * (1.0 - _H_SCALE) * h_start
    lower, upper = 0.0, math.inf
    if _ellipse_fraction(graph.shape, s, g, limit) > _BOUND_FRACTION:
        lower, upper = _bounds(graph, s, g)
    fails_below = (lower - h_start) * (1.0 - 1e-9) - 1e-9  # the goal's reduced distance exceeds it
    found, skipped = None, None
    for k in range(64):
        if k:
            if _ellipse_fraction(graph.shape, s, g, limit) > _MAX_TRY_FRACTION:
                break
            if skipped is not None and _subgraph_entries(graph, s, g, skipped) >= nnz:
                break  # the skipped try covered the whole graph: as a failed one, no more tries
        skipped = None
        if limit < fails_below:
            skipped = limit
        else:
            sub = _subgraph(graph, s, g, limit)
            found = _limited_search(graph, sub, s, g)
            if found is not None or sub.n_entries >= nnz:
                break
        limit *= _GROWTH
    if found is None:  # the heuristic is poor here: plain Dijkstra, the same result
        if math.isfinite(upper) and upper > lower * (1.0 + 1e-9) + 1e-9:
            upper = min(upper, _tree_upper(graph, s, g))  # a tighter stop (same result)
        found = _plain_search(graph, s, g, upper)
    idx, n_expanded = found
    if idx is None:
        return None, n_expanded
    return np.column_stack(np.divmod(idx, occ.shape[1])), n_expanded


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
    steps, nodes ``i * nx + j``, columns sorted in each row, int32 indices); ``tails``, each entry's
    row (its move's tail) as int64; ``blocked``, a read-only copy of the occupancy."""

    steps: sparse.csr_matrix
    tails: np.ndarray
    blocked: np.ndarray
    #: ``(dist, pred)``: (k, ny nx) distances (grid steps) from k landmark cells and their
    #: shortest-path trees (scipy's predecessors), built on first use (_landmarks)
    landmark_dist: list = field(default_factory=list, repr=False)
    #: (k, ny nx) the trees' ``_JUMP``-th ancestors, built on the first :func:`_tree_upper`
    landmark_jumps: list = field(default_factory=list, repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape


#: The heuristic used by :func:`astar` is this fraction of the octile distance: still consistent
#: (hence exact), and every reduced cost is then > 0, which breaks the large plateaus of equal
#: ``f`` (zero reduced cost along the heuristic's own directions) that made the search about
#: 1.4x slower; it widens the searched set only by nodes with ``f`` within 0.1 % of the goal's.
_H_SCALE = 1.0 - 1e-3
#: First limit tried (grid steps, plus twice the heuristic's 0.1 % shortfall at the start): enough
#: for a path a few cells longer than the octile distance. Each failed try multiplies the limit by
#: ``_GROWTH``; tries go on while the part of the grid they can reach (bounded by
#: :func:`_ellipse_fraction`) is at most ``_MAX_TRY_FRACTION`` of it; beyond that, plain Dijkstra
#: (module notes). Chosen on the
#: bench's maze (docs/performance.md): a larger fraction wastes more failed tries on far goals.
_FIRST_LIMIT = 4.0
_GROWTH = 4.0
_MAX_TRY_FRACTION = 0.1
#: Where the first try's ellipse may cover more than this fraction of the grid, the landmarks'
#: bounds on the path (:func:`_bounds`) are read first (built on the first such plan of a map):
#: they skip the tries that cannot reach the goal and stop plain Dijkstra at a path's length.
_BOUND_FRACTION = 0.05
#: Landmark cells per map (:func:`_landmarks`): one Dijkstra each, once per map.
_N_LANDMARKS = 4
#: Tree paths to the landmarks are walked this many nodes at a time (:func:`_tree_paths`).
_JUMP = 16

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
    blocked = occ.copy()
    blocked.flags.writeable = False
    out = _Structure(steps, node, blocked)
    with _CACHE_LOCK:
        _CACHE[key] = out
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return out


@dataclass(frozen=True)
class _Band:
    """The rows ``lo..hi`` (inclusive) that a search with a given limit can settle, padded by one
    row each side (``a..b``, the subgrid searched); ``e0:e1`` are the CSR entries (moves) of the
    rows ``lo..hi``, the only rows whose moves the search can use."""

    a: int
    b: int
    e0: int
    e1: int

    @property
    def n_entries(self) -> int:
        return self.e1 - self.e0


def _band(graph: _Structure, s: tuple[int, int], g: tuple[int, int], limit: float) -> _Band:
    """Rows a search on the reduced costs with ``limit`` can reach.

    A settled node ``v`` has ``g(v) + H h(v) <= H h(s) + limit`` (H = ``_H_SCALE``), and both
    octile distances are at least the row difference, so ``|v_i - s_i| + H |v_i - g_i| <= F``.
    Outside that row range no node is settled; the moves of the rows inside lead at most one row
    further (hence the padding).
    """
    ny, nx = graph.shape
    F = _H_SCALE * octile(s, g) + limit
    c = s[0] + _H_SCALE * g[0]
    lo = min(s[0], g[0], math.floor((c - F) / (1.0 + _H_SCALE)) - 1)
    hi = max(s[0], g[0], math.ceil((c + F) / (1.0 + _H_SCALE)) + 1)
    lo, hi = max(lo, 0), min(hi, ny - 1)
    indptr = graph.steps.indptr
    return _Band(max(lo - 1, 0), min(hi + 1, ny - 1), int(indptr[lo * nx]),
                 int(indptr[(hi + 1) * nx]))


@dataclass(frozen=True, eq=False)
class _Subgraph:
    """The part of the graph a search with ``limit`` can use (:func:`_subgraph`): ``csr`` over the
    nodes of rows ``a..b`` (node ``v`` of the grid is ``v - off``) with the reduced step costs."""

    csr: sparse.csr_matrix
    a: int
    b: int
    off: int
    limit: float

    @property
    def n_entries(self) -> int:
        return int(self.csr.indptr[-1])


def _octile_arr(di: np.ndarray, dj: np.ndarray) -> np.ndarray:
    """Octile distance (6.8) of integer offsets (arrays), in grid steps."""
    di, dj = np.abs(di), np.abs(dj)
    return _SQRT2 * np.minimum(di, dj) + np.abs(di - dj)


def _row_intervals(s, g, F: float, rows: np.ndarray, nx: int):
    """For each row ``i`` of ``rows``, the columns ``c0..c1`` where
    ``phi(j) = octile((i, j), s) + H octile((i, j), g) <= F`` (empty: ``c0 > c1``).

    ``phi`` is convex in ``j`` (a sum of norms), so each row's set is an interval: its minimum is
    at one of the octile distances' breakpoints, and each end is found by bisection, all rows at
    once (about 30 evaluations per row instead of one per cell).
    """
    i = rows[:, None]

    def phi(j):
        return _octile_arr(i - s[0], j - s[1]) + _H_SCALE * _octile_arr(i - g[0], j - g[1])

    di_s, di_g = np.abs(rows - s[0])[:, None], np.abs(rows - g[0])[:, None]
    cand = np.concatenate([np.full_like(i, s[1]), np.full_like(i, g[1]), s[1] - di_s,
                           s[1] + di_s, g[1] - di_g, g[1] + di_g], axis=1)
    cand = np.clip(cand, 0, nx - 1)
    vals = phi(cand)
    k = np.argmin(vals, axis=1)
    jmin = cand[np.arange(len(rows)), k]
    ok = vals[np.arange(len(rows)), k] <= F
    jm = jmin[:, None]
    # left end: smallest j <= jmin with phi(j) <= F (phi is non-increasing on [0, jmin])
    lo, hi = np.zeros_like(jm), jm.copy()  # phi(hi) <= F where ok
    for _ in range(max(int(nx).bit_length(), 1) + 1):
        mid = (lo + hi) // 2
        inside = phi(mid) <= F
        hi = np.where(inside, mid, hi)
        lo = np.where(inside, lo, np.minimum(mid + 1, hi))
    c0 = hi[:, 0]
    lo, hi = jm.copy(), np.full_like(jm, nx - 1)  # right end: largest j >= jmin, phi(j) <= F
    for _ in range(max(int(nx).bit_length(), 1) + 1):
        mid = (lo + hi + 1) // 2
        inside = phi(mid) <= F
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, np.maximum(mid - 1, lo))
    c1 = lo[:, 0]
    c0, c1 = np.maximum(c0 - 1, 0), np.minimum(c1 + 1, nx - 1)  # one cell of margin
    c1 = np.where(ok, c1, c0 - 1)
    return c0, c1


def _ellipse_fraction(shape: tuple[int, int], s: tuple[int, int], g: tuple[int, int],
                      limit: float) -> float:
    """An upper bound on the fraction of the grid's cells that a search with ``limit`` can settle
    (the ellipse of :func:`_subgraph`), in O(1): as ``octile >= euclidean``, the ellipse lies in
    the Euclidean one with foci ``s, g`` and ``|v - s| + |v - g| <= F / H``; its area, capped by
    the bounding box of the rows and columns it spans, over the grid's. Only decides whether to
    try; never affects a result."""
    ny, nx = shape
    F = (_H_SCALE * octile(s, g) + limit) / _H_SCALE
    d = math.hypot(s[0] - g[0], s[1] - g[1])
    a = 0.5 * F
    b = math.sqrt(max(a * a - 0.25 * d * d, 0.0))
    ci, cj = 0.5 * (s[0] + g[0]), 0.5 * (s[1] + g[1])
    rows = min(ci + a + 1, ny) - max(ci - a - 1, 0)
    cols = min(cj + a + 1, nx) - max(cj - a - 1, 0)
    return min(math.pi * (a + 1) * (b + 1), rows * cols) / (ny * nx)


def _ellipse_moves(graph: _Structure, s: tuple[int, int], g: tuple[int, int], limit: float):
    """The first part of :func:`_subgraph`: ``(band, rows, start, end, count, total)``, the CSR
    slice ``start:end`` of each row's ellipse interval and ``total = count.sum()``."""
    band = _band(graph, s, g, limit)
    nx = graph.shape[1]
    F = _H_SCALE * octile(s, g) + limit
    F += 1e-9 * (1.0 + F)  # slack for rounding: a larger set is still exact
    rows = np.arange(band.a, band.b + 1)
    c0, c1 = _row_intervals(s, g, F, rows, nx)
    full = graph.steps.indptr
    start = full[rows * nx + c0].astype(np.int64)
    end = np.where(c1 >= c0, full[rows * nx + np.maximum(c1, c0 - 1) + 1], start)
    count = end - start
    return band, rows, start, end, count, int(count.sum())


def _subgraph_entries(graph: _Structure, s: tuple[int, int], g: tuple[int, int],
                      limit: float) -> int:
    """``_subgraph(graph, s, g, limit).n_entries`` without building the subgraph."""
    band, _rows, _start, _end, _count, total = _ellipse_moves(graph, s, g, limit)
    return band.e1 - band.e0 if total > 0.5 * band.n_entries else total


def _subgraph(graph: _Structure, s: tuple[int, int], g: tuple[int, int],
              limit: float) -> _Subgraph:
    """The subgraph on which Dijkstra with ``limit`` settles exactly what it would on the whole
    graph.

    It keeps every node of the band's rows ``a..b`` (:func:`_band`) but only the moves out of
    nodes the search can settle: a settled ``v`` has
    ``octile(s, v) + H octile(v, g) <= g(v) + H h(v) <= H h(s) + limit`` (the octile distance is
    the obstacle-free path length, a lower bound on ``g``), an ellipse about start and goal whose
    row intervals :func:`_row_intervals` gives (with a cell of margin). The moves of one row's
    interval are one contiguous slice of the CSR arrays; when the ellipse holds most of the
    band's moves, all moves of the band's rows are kept (slices, no gathers).
    """
    band, rows, start, end, count, total = _ellipse_moves(graph, s, g, limit)
    ny, nx = graph.shape
    off = band.a * nx
    n_rows = band.b - band.a + 1
    n_sub = n_rows * nx
    full = graph.steps.indptr
    if total > 0.5 * band.n_entries:  # most of the band: all moves of its rows, no gathers
        e0, e1 = band.e0, band.e1
        indptr = np.clip(full[off:off + n_sub + 1], e0, e1) - e0
        sel = slice(e0, e1)
        total = e1 - e0
    else:
        first = np.cumsum(count) - count  # each row's first move in the subgraph
        indptr = np.empty(n_sub + 1, dtype=np.int32)
        rows_ptr = indptr[:-1].reshape(n_rows, nx)
        np.clip(full[off:off + n_sub].reshape(n_rows, nx), start.astype(np.int32)[:, None],
                end.astype(np.int32)[:, None], out=rows_ptr)
        rows_ptr -= (start - first).astype(np.int32)[:, None]
        indptr[-1] = total
        sel = np.arange(total) + np.repeat(start - first, count)
    heads = graph.steps.indices[sel]
    tails_h = graph.tails[sel]
    steps = graph.steps.data[sel]
    # Each move end's octile distance to the goal, gathered from the shape's tables (_h_table):
    # node i * nx + j is entry (i - g_i + ny - 1) (2 nx - 1) + (j - g_j + nx - 1).
    raw, scaled = _h_table(ny, nx)
    base = (ny - 1 - g[0]) * (2 * nx - 1) + (nx - 1 - g[1])
    heads64 = heads.astype(np.int64)
    pos_h = heads64 + (heads64 // nx) * (nx - 1) + base
    pos_t = tails_h + (tails_h // nx) * (nx - 1) + base
    if total > 2 * n_sub:  # dense (was: one heuristic field for the band's nodes): H h(v) - H h(u)
        data = scaled[pos_h]
        data -= scaled[pos_t]
    else:  # sparse: H (h(v) - h(u))
        data = raw[pos_h]
        data -= raw[pos_t]
        data *= _H_SCALE
    data += steps  # >= (1 - _H_SCALE) * step > 0 for the scaled octile h
    heads = heads - np.int32(off) if off else heads
    csr = sparse.csr_matrix((data, heads, indptr), shape=(n_sub, n_sub), copy=False)
    return _Subgraph(csr, band.a, band.b, off, limit)


def _limited_search(graph: _Structure, sub: _Subgraph, s: tuple[int, int],
                    g: tuple[int, int]):
    """Dijkstra on the subgraph's reduced costs from ``s``, stopped at its ``limit``.

    Returns ``(idx, n_expanded)``, the path's node indices (whole grid) and the number of nodes
    with ``f`` at most the goal's; or None when the goal's reduced distance exceeds the limit.
    """
    nx = graph.shape[1]
    s_loc, g_loc = s[0] * nx + s[1] - sub.off, g[0] * nx + g[1] - sub.off
    dist, pred = dijkstra(sub.csr, directed=True, indices=s_loc, limit=sub.limit,
                          return_predecessors=True)
    if not np.isfinite(dist[g_loc]):
        return None
    ny = graph.shape[0]
    d_at = dist.item
    # H h(v) of the grid's node w = v + off from the shape's table (_h_table): the same values
    # as H * octile(v, g)
    h_at = _h_table(ny, nx)[1].item
    off, base = sub.off, (ny - 1 - g[0]) * (2 * nx - 1) + (nx - 1 - g[1])

    def g_true(v: int) -> float:  # distance from the start (grid steps) of a settled node
        w = v + off
        return d_at(v) - h_at(w + (w // nx) * (nx - 1) + base)

    occ_band = graph.blocked[sub.a:sub.b + 1]
    idx = _straight_chain(occ_band, g_true, pred, s_loc, g_loc) + sub.off
    return idx, int(np.count_nonzero(dist <= dist[g_loc]))


def _plain_search(graph: _Structure, s: tuple[int, int], g: tuple[int, int],
                  upper: float = math.inf):
    """A*'s result by plain Dijkstra on the step lengths, when the limited tries failed.

    Returns ``(idx, n_expanded)`` as :func:`_limited_search`, or ``(None, size of the start's
    component)`` when the goal cannot be reached. Every node with ``g(v) <= g(goal)`` has its
    exact distance, so A*'s closed set ``g(v) + H h(v) <= g(goal)`` (its ``n_expanded``) and the
    same straightened shortest path follow from the one search (:func:`_grid_dijkstra`, which
    needs no per-goal costs, and the walk, both in the grid kernel where :func:`_kernel` says
    so). ``upper``:
    a bound on the goal's distance (grid steps, :func:`_bounds`, :func:`_tree_upper`); the
    search stops beyond it (with slack for rounding), which settles the same nodes up to the
    goal's distance.
    """
    ny, nx = graph.shape
    s_idx, g_idx = s[0] * nx + s[1], g[0] * nx + g[1]
    limit = upper * (1.0 + 1e-9) + 1e-9 if math.isfinite(upper) else math.inf
    dist, pred = _grid_dijkstra(graph, s_idx, limit)
    if math.isfinite(limit) and not math.isfinite(float(dist[g_idx])):
        return _plain_search(graph, s, g)  # cannot happen for a true bound: no limit
    d_goal = float(dist[g_idx])
    if not math.isfinite(d_goal):
        return None, int(np.count_nonzero(np.isfinite(dist)))
    if _kernel(graph):
        idx = grid_kernel.walk(graph.blocked, dist, pred, s_idx, g_idx)
    else:
        idx = _straight_chain(graph.blocked, dist.item, pred, s_idx, g_idx)
    # A*'s closed set g + H h <= g(goal), with dist (not used further) overwritten by g + H h:
    # H h for this goal is a view of the shape's table, so one addition and one comparison.
    t = _h_table(ny, nx)[1].reshape(2 * ny - 1, 2 * nx - 1)
    f = dist.reshape(ny, nx)
    np.add(f, t[ny - 1 - g[0]:2 * ny - 1 - g[0], nx - 1 - g[1]:2 * nx - 1 - g[1]], out=f)
    n_expanded = int(np.count_nonzero(f <= d_goal * (1.0 + 1e-12)))
    return idx, n_expanded


def _kernel(graph: _Structure) -> bool:
    """Whether the plain search runs in the compiled grid kernel: it is available, the grid fits
    its int32 node indices, and the process is not inside :func:`optsample.fastpath.legacy_paths`
    (scipy's engine there, the same results)."""
    return (graph.blocked.size <= grid_kernel.MAX_NODES and fastpath.fast()
            and grid_kernel.available())


def _grid_dijkstra(graph: _Structure, source: int, limit: float = math.inf):
    """``(dist, pred)`` of Dijkstra on the step lengths from node ``source``, stopped at
    ``limit`` (grid steps): the compiled grid kernel (:mod:`optsample.planning.grid_kernel`, the
    same arrays as scipy's) where :func:`_kernel` says so, else ``scipy.sparse.csgraph.dijkstra``."""
    if _kernel(graph):
        dist, pred, _ = grid_kernel.dijkstra(graph.blocked, source, limit)
        return dist, pred
    return dijkstra(graph.steps, directed=True, indices=source, return_predecessors=True,
                    limit=limit)


def _landmarks(graph: _Structure) -> np.ndarray:
    """(k, ny nx) distances (grid steps, inf where unreachable) from ``_N_LANDMARKS`` cells of
    the map, chosen far apart (the first free cell, then each time the cell farthest from those
    chosen): one Dijkstra each, on the first call for a map, then kept with its structure (with
    the landmarks' shortest-path trees, :func:`_landmark_trees`)."""
    return _landmark_data(graph)[0]


def _landmark_trees(graph: _Structure) -> np.ndarray:
    """(k, ny nx) int32 parents in the landmarks' shortest-path trees (scipy's predecessors from
    the same Dijkstra as :func:`_landmarks`), a node itself at the landmark and where the
    landmark does not reach it."""
    return _landmark_data(graph)[1]


def _tree_jumps(graph: _Structure) -> np.ndarray:
    """(k, ny nx) int32 ``_JUMP``-th ancestor of every node in each landmark's tree (the root's
    is itself): built by squaring the parent map on the first call for a map, then kept."""
    with _CACHE_LOCK:
        if graph.landmark_jumps:
            return graph.landmark_jumps[0]
    jumps = np.array(_landmark_trees(graph))
    for row in jumps:
        for _ in range(_JUMP.bit_length() - 1):
            row[:] = row[row]
    jumps.flags.writeable = False
    with _CACHE_LOCK:
        if not graph.landmark_jumps:
            graph.landmark_jumps.append(jumps)
        return graph.landmark_jumps[0]


def _landmark_data(graph: _Structure) -> tuple[np.ndarray, np.ndarray]:
    with _CACHE_LOCK:
        if graph.landmark_dist:
            return graph.landmark_dist[0]
    free = np.flatnonzero(~graph.blocked.reshape(-1))
    rows, preds = [], []
    if free.size:
        node = int(free[0])
        nearest = None
        for _ in range(_N_LANDMARKS):
            d, p = _grid_dijkstra(graph, node)
            rows.append(d)
            preds.append(p)
            nearest = d if nearest is None else np.minimum(nearest, d)
            reach = np.where(np.isfinite(nearest), nearest, -1.0)
            node = int(np.argmax(reach))
            if reach[node] <= 0:
                break
    table = np.array(rows) if rows else np.zeros((0, graph.blocked.size))
    trees = np.zeros((len(preds), graph.blocked.size), dtype=np.int32)
    for k, p in enumerate(preds):  # parents, a node itself at the root and where unreachable
        np.copyto(trees[k], np.where(p >= 0, p, np.arange(p.size, dtype=p.dtype)))
    table.flags.writeable = trees.flags.writeable = False
    with _CACHE_LOCK:
        if not graph.landmark_dist:
            graph.landmark_dist.append((table, trees))
        return graph.landmark_dist[0]


def _bounds(graph: _Structure, s: tuple[int, int], g: tuple[int, int]) -> tuple[float, float]:
    """``(lower, upper)`` bounds (grid steps) on the shortest path's length from ``s`` to ``g``
    by the triangle inequality through the landmarks (:func:`_landmarks`; the moves are
    symmetric): ``|d(L, g) - d(L, s)| <= d(s, g) <= d(L, s) + d(L, g)``. ``(0, inf)`` when no
    landmark reaches both."""
    nx = graph.shape[1]
    table = _landmarks(graph)
    if not len(table):
        return 0.0, math.inf
    ds, dg = table[:, s[0] * nx + s[1]], table[:, g[0] * nx + g[1]]
    both = np.isfinite(ds) & np.isfinite(dg)
    if not both.any():
        return 0.0, math.inf
    return float(np.max(np.abs(dg[both] - ds[both]))), float(np.min(ds[both] + dg[both]))


def _tree_paths(graph: _Structure, node: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each landmark that reaches ``node``: ``(nodes, length)``, the nodes of ``node``'s path
    up that landmark's tree (:func:`_landmark_trees`) to it (the landmark possibly repeated at the
    end) and each one's length (grid steps) along the path from ``node``. The paths are walked
    ``_JUMP`` nodes at a time in Python (:func:`_tree_jumps`) and filled in between in numpy, all
    landmarks at once."""
    table, trees = _landmark_data(graph)
    jumps = _tree_jumps(graph)
    heads, which = [], []
    for k in range(len(table)):
        if not math.isfinite(table[k, node]):
            continue
        at = jumps[k].item
        v = node
        n0 = len(heads)
        heads.append(v)
        while True:
            u = at(v)
            if u == v:
                break
            heads.append(u)
            v = u
        which.append((k, n0, len(heads)))
    if not heads:
        return []
    rows = np.empty((len(heads), _JUMP), dtype=np.int64)
    rows[:, 0] = heads
    flat = trees.reshape(-1)  # row k's node v at k * n + v
    row0 = np.repeat(np.array([k * trees.shape[1] for k, _, _ in which]),
                     [b - a for _, a, b in which])
    for c in range(1, _JUMP):
        rows[:, c] = flat[row0 + rows[:, c - 1]]
    out = []
    for k, a, b in which:
        nodes = rows[a:b].reshape(-1)
        out.append((nodes, table[k, node] - table[k][nodes]))
    return out


def _tree_upper(graph: _Structure, s: tuple[int, int], g: tuple[int, int]) -> float:
    """An upper bound (grid steps) on the shortest path's length from ``s`` to ``g``: the length
    of a real path, from ``s`` along landmark ``a``'s shortest-path tree (:func:`_landmark_trees`)
    to a node ``v`` that also lies on ``g``'s tree path to landmark ``b``, then down that one to
    ``g``: ``d(a, s) - d(a, v) + d(b, g) - d(b, v)``, least over all landmark pairs and such
    nodes (inf when there is none). With ``v`` the landmark itself and ``a = b`` this is the
    triangle bound of :func:`_bounds`; where shortest paths funnel through the same gaps (walls
    with few openings) the tree paths usually meet on the shortest path itself, and the bound
    is then exact. Costs one walk up each tree from ``s`` and from ``g`` (:func:`_tree_paths`)."""
    nx = graph.shape[1]
    ends = []
    for node in (s[0] * nx + s[1], g[0] * nx + g[1]):
        paths = _tree_paths(graph, node)
        if not paths:
            return math.inf
        ends.append((np.concatenate([p for p, _ in paths]),
                     np.concatenate([c for _, c in paths])))
    (n_s, c_s), (n_g, c_g) = ends
    order = np.argsort(n_s, kind="stable")  # the nodes reached from s, each with its least length
    n_s, c_s = n_s[order], c_s[order]
    first = np.flatnonzero(np.concatenate([[True], n_s[1:] != n_s[:-1]]))
    n_s, c_s = n_s[first], np.minimum.reduceat(c_s, first)
    pos = np.minimum(np.searchsorted(n_s, n_g), len(n_s) - 1)
    meet = n_s[pos] == n_g
    return float(np.min(c_s[pos[meet]] + c_g[meet])) if meet.any() else math.inf


_H_TABLES: OrderedDict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = OrderedDict()


def _h_table(ny: int, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """``(raw, scaled)``: read-only ((2 ny - 1) (2 nx - 1),) tables of the octile distance (6.8)
    (grid steps) of every offset ``(di, dj)`` and of ``H`` times it (H = ``_H_SCALE``), at
    ``(di + ny - 1) (2 nx - 1) + dj + nx - 1``: the heuristic of any goal of an (ny, nx) grid is one
    slice of them, with the same floating-point operations as :func:`_octile_arr` (so the same
    values). Cached by shape (a few are kept)."""
    key = (ny, nx)
    with _CACHE_LOCK:
        hit = _H_TABLES.get(key)
        if hit is not None:
            _H_TABLES.move_to_end(key)
            return hit
    di = np.abs(np.arange(-(ny - 1), ny))[:, None]
    dj = np.abs(np.arange(-(nx - 1), nx))[None, :]
    raw = (_SQRT2 * np.minimum(di, dj) + np.abs(di - dj)).ravel()
    scaled = raw * _H_SCALE
    raw.flags.writeable = scaled.flags.writeable = False
    with _CACHE_LOCK:
        _H_TABLES[key] = (raw, scaled)
        while len(_H_TABLES) > _CACHE_SIZE:
            _H_TABLES.popitem(last=False)
    return raw, scaled


def _chain(pred: np.ndarray, s_idx: int, g_idx: int) -> np.ndarray:
    """Node indices from ``s_idx`` to ``g_idx`` along a predecessor array."""
    chain = [g_idx]
    while chain[-1] != s_idx:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    return np.array(chain, dtype=np.int64)


def _straight_chain(occ: np.ndarray, g, pred: np.ndarray, s_idx: int,
                    g_idx: int) -> np.ndarray:
    """A shortest path from ``s_idx`` to ``g_idx`` with long straight runs: walking back from the
    goal, keep the current direction whenever its cell is a predecessor on a shortest path
    (``g(u) + w(u, v) = g(v)``; the costs a + b sqrt(2) of distinct paths differ by far more than
    the rounding tolerance), else take Dijkstra's predecessor. Among equal-cost paths Dijkstra's
    own choice zig-zags, and every corner is a waypoint for the planners that follow the path.
    Walked run by run: after each predecessor, the cells on in its direction are tested in a
    tight loop (the grid's edge bounds the run; a blocked cell fails the test by its infinite
    ``g``), the same chain as a cell-by-cell walk (tests/test_astar_tree.py).

    g : callable, ``g(v)`` the distance (grid steps) from the start of node ``v`` up to a constant
        (inf where not settled, hence at every blocked cell).
    """
    ny, nx = occ.shape
    blocked, pred_at = occ.reshape(-1).item, pred.item  # flat scalar access, no numpy scalars
    tol = 1e-9 * (1.0 + abs(g(g_idx) - g(s_idx)))
    chain = [g_idx]
    append = chain.append
    v = g_idx
    vi, vj = divmod(v, nx)
    while v != s_idx:
        u = pred_at(v)  # Dijkstra's predecessor, then on in its direction while that stays tight
        ui, uj = divmod(u, nx)
        di, dj = vi - ui, vj - uj
        append(u)
        gu = g(u)
        o = v - u
        # how many further steps back in this direction stay on the grid
        k = ui if di > 0 else (ny - 1 - ui if di < 0 else nx)  # (dj != 0 when di == 0)
        if dj:
            k = min(k, uj if dj > 0 else nx - 1 - uj)
        if di and dj:  # diagonal: both corner cells free, (wi, uj) = w + dj and (ui, wj) = u - dj
            while k:
                w = u - o
                gw = g(w)  # inf where blocked or not settled
                if abs(gw + _SQRT2 - gu) > tol or blocked(w + dj) or blocked(u - dj):
                    break
                append(w)
                u, gu, k = w, gw, k - 1
        else:
            while k:
                w = u - o
                gw = g(w)
                if abs(gw + 1.0 - gu) > tol:
                    break
                append(w)
                u, gu, k = w, gw, k - 1
        v = u
        vi, vj = divmod(v, nx)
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
