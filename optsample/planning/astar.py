"""Shortest paths on an 8-connected occupancy grid (thesis Sec. 6.2, heuristic (6.8)).

The thesis's listing sorts OPEN by the heuristic alone and never re-parents a node (greedy
best-first search, docs/thesis-notes.md), which is not optimal. :func:`astar` returns the optimal
path: it runs Dijkstra's algorithm from the start (``scipy.sparse.csgraph.dijkstra`` on
:func:`grid_graph`), which gives the same cost as A* with the octile heuristic (admissible and
consistent on this grid, so A* is exact too), and then walks back from the goal, keeping each
straight run as long as it stays on a shortest path (:func:`_straight_chain`): among the many
paths of equal cost on a grid it picks one with few corners, the waypoints of the planners that
follow it. ``n_expanded`` is the size of A*'s closed set, the nodes with ``g + h`` at most the
goal's cost. A plan on a 500 x 500 maze takes well under a second, most of it building the
graph and Dijkstra's search (``optsample bench --section problem2`` times both against scipy's
Dijkstra alone).

Grid convention (the same as :class:`~optsample.world.occupancy.OccupancyGrid`): ``occupancy[i, j]``
is row ``i`` (y) and column ``j`` (x); True = blocked. Cells are ``(i, j)`` integer pairs; node
``i * nx + j`` in the graph. A diagonal move is allowed only when both orthogonal cells it passes
are free (no cutting of wall corners).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import dijkstra

from optsample.errors import ConfigError, SolverError

__all__ = ["Path", "NoPathError", "astar", "astar_world", "octile", "grid_graph"]

_SQRT2 = math.sqrt(2.0)
# (di, dj, step length in grid steps), in the order of their node offsets di * nx + dj
_MOVES = (
    (-1, -1, _SQRT2), (-1, 0, 1.0), (-1, 1, _SQRT2), (0, -1, 1.0),
    (0, 1, 1.0), (1, -1, _SQRT2), (1, 0, 1.0), (1, 1, _SQRT2),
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
    n_expanded : int, the size of A*'s closed set (nodes with ``g + h`` at most the goal's cost);
        the size of the start's component when the goal cannot be reached.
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


def astar(occupancy, start, goal, *, spacing: float = 1.0, snap: bool = False) -> Path:
    """Shortest 8-connected path on an occupancy grid: A*'s optimal cost (octile heuristic (6.8)),
    found by Dijkstra from the start, with long straight runs (module notes).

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
        ``found=False`` (cost inf, no cells) when the goal cannot be reached.
    """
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
    ny, nx = occ.shape
    s_idx, g_idx = s[0] * nx + s[1], g[0] * nx + g[1]
    dist, pred = dijkstra(grid_graph(occ), indices=s_idx, return_predecessors=True)
    if not math.isfinite(dist[g_idx]):
        n_component = int(np.count_nonzero(np.isfinite(dist)))
        return Path(np.zeros((0, 2), dtype=int), math.inf, False, n_component, s, g)
    idx = _straight_chain(occ, dist, pred, s_idx, g_idx)
    cells = np.column_stack(np.divmod(idx, nx)).astype(int)
    n_diag = int(np.count_nonzero(np.all(np.diff(cells, axis=0) != 0, axis=1)))
    cost = ((len(idx) - 1 - n_diag) + _SQRT2 * n_diag) * float(spacing)
    # A*'s closed set: f = g + h <= g(goal), h the octile distance (grid steps) to the goal
    di = np.abs(np.arange(ny) - g[0])[:, None]
    dj = np.abs(np.arange(nx) - g[1])[None, :]
    f = dist.reshape(ny, nx) + _SQRT2 * np.minimum(di, dj) + np.abs(di - dj)
    n_expanded = int(np.count_nonzero(f <= dist[g_idx] * (1.0 + 1e-12)))
    return Path(cells, cost, True, n_expanded, s, g)


def _straight_chain(occ: np.ndarray, dist: np.ndarray, pred: np.ndarray, s_idx: int,
                    g_idx: int) -> np.ndarray:
    """A shortest path from node ``s_idx`` to ``g_idx`` with long straight runs, (m,) int64.

    Walking back from the goal, keep the current direction while its next cell is free (with both
    corner cells for a diagonal) and on a shortest path (``dist(u) + w(u, v) = dist(v)``; the costs
    ``a + b sqrt(2)`` of distinct paths differ by far more than the rounding tolerance), else take
    Dijkstra's predecessor. Among equal-cost paths Dijkstra's own choice zig-zags.

    dist : (ny nx,) float, grid steps from the start (inf where not reached); pred : (ny nx,) int,
        Dijkstra's predecessors.
    """
    ny, nx = occ.shape
    blocked, d = occ.reshape(-1).item, dist.item  # scalar access without numpy scalars
    tol = 1e-9 * (1.0 + d(g_idx))
    chain = [g_idx]
    v, di, dj, step = g_idx, 0, 0, 0.0
    while v != s_idx:
        vi, vj = divmod(v, nx)
        ui, uj = vi - di, vj - dj
        u = ui * nx + uj
        if not (step and 0 <= ui < ny and 0 <= uj < nx and not blocked(u)
                and (di == 0 or dj == 0 or not (blocked(u + dj) or blocked(v - dj)))
                and abs(d(u) + step - d(v)) <= tol):
            u = int(pred[v])  # Dijkstra's predecessor: a new direction
            ui, uj = divmod(u, nx)
            di, dj = vi - ui, vj - uj
            step = _SQRT2 if di and dj else 1.0
        chain.append(u)
        v = u
    return np.array(chain[::-1], dtype=np.int64)


def astar_world(grid, start_xy, goal_xy, *, snap: bool = True) -> Path:
    """A* between two world points (m) on an OccupancyGrid; by default both snap to free cells.

    The path's world waypoints are ``path.to_world(grid=grid)``.
    """
    s = grid.world_to_cell(np.asarray(start_xy, dtype=float))[0]
    g = grid.world_to_cell(np.asarray(goal_xy, dtype=float))[0]
    return astar(grid.blocked, s, g, spacing=grid.spacing, snap=snap)


def grid_graph(occupancy: np.ndarray, spacing: float = 1.0) -> sparse.csr_matrix:
    """The 8-connected graph :func:`astar` searches: a scipy.sparse CSR matrix of step lengths
    (m; 1 or sqrt(2) times ``spacing``), (ny nx, ny nx), nodes ``i * nx + j``, an entry ``(u, v)``
    for each allowed move from ``u`` to ``v`` (both free; a diagonal with both corner cells free)."""
    occ = np.asarray(occupancy, dtype=bool)
    ny, nx = occ.shape
    free = ~occ
    pad = np.pad(free, 1, constant_values=False)
    ok = np.empty((ny, nx, 8), dtype=bool)
    for k, (di, dj, _) in enumerate(_MOVES):
        m = free & pad[1 + di:1 + di + ny, 1 + dj:1 + dj + nx]
        if di and dj:  # no corner cutting: both orthogonal cells free
            m &= pad[1:1 + ny, 1 + dj:1 + dj + nx] & pad[1 + di:1 + di + ny, 1:1 + nx]
        ok[:, :, k] = m
    node, k = np.divmod(np.flatnonzero(ok), 8)  # row by row, columns ascending in each row
    offset = np.array([di * nx + dj for di, dj, _ in _MOVES])
    length = np.array([step * spacing for _, _, step in _MOVES])
    indptr = np.zeros(ny * nx + 1, dtype=np.int64)
    np.cumsum(np.count_nonzero(ok.reshape(ny * nx, 8), axis=1), out=indptr[1:])
    return sparse.csr_matrix((length[k], node + offset[k], indptr), shape=(ny * nx, ny * nx))
