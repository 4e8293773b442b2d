"""Occupancy grid: which cells of a uniform square grid are blocked (walls, no-fly zones).

Convention (shared by the flow solver, the transport, the room field and A*): cell ``[i, j]`` is
row ``i`` (the y direction) and column ``j`` (the x direction); its centre is

    x = origin[0] + (j + 0.5) * spacing,   y = origin[1] + (i + 0.5) * spacing.

``blocked[i, j]`` is True where the cell is a wall, outside the region, or a no-fly cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from optsample.errors import ConfigError

__all__ = ["OccupancyGrid"]


def _as_points(xy: np.ndarray, name: str = "xy") -> np.ndarray:
    pts = np.asarray(xy, dtype=float)
    if pts.ndim == 1 and pts.shape[0] == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ConfigError(f"{name} must have shape (n, 2), got {np.shape(xy)}")
    if not np.all(np.isfinite(pts)):
        bad = pts[~np.all(np.isfinite(pts), axis=1)][0]
        raise ConfigError(f"{name} must hold finite coordinates in m, got {bad.tolist()}")
    return pts


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A uniform square grid of blocked / free cells.

    Parameters
    ----------
    origin : (2,) array
        World coordinates (x, y) in m of the lower-left corner of cell ``[0, 0]``.
    spacing : float
        Cell edge length in m (the thesis's ``a`` in (6.8)).
    blocked : (ny, nx) bool array
        True where the cell is not free, indexed ``[row (y), col (x)]``.
    """

    origin: np.ndarray
    spacing: float
    blocked: np.ndarray
    shape: tuple[int, int] = field(init=False)

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=float).reshape(-1)
        if origin.shape != (2,):
            raise ConfigError(f"origin must have shape (2,), got {np.shape(self.origin)}")
        if not (np.isfinite(self.spacing) and self.spacing > 0):
            raise ConfigError(f"spacing must be > 0, got {self.spacing}")
        blocked = np.array(self.blocked, dtype=bool)
        if blocked.ndim != 2 or min(blocked.shape) < 1:
            raise ConfigError(f"blocked must be a non-empty 2-D array, got shape {blocked.shape}")
        blocked.setflags(write=False)
        origin.setflags(write=False)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "spacing", float(self.spacing))
        object.__setattr__(self, "blocked", blocked)
        object.__setattr__(self, "shape", blocked.shape)

    # ------------------------------------------------------------------ coordinates
    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid in m."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.spacing, y0, y0 + ny * self.spacing)

    @property
    def free(self) -> np.ndarray:
        """(ny, nx) bool: True where the cell is free."""
        return ~self.blocked

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """1-D arrays (x of columns (nx,), y of rows (ny,)) of cell centres in m."""
        ny, nx = self.shape
        xc = self.origin[0] + (np.arange(nx) + 0.5) * self.spacing
        yc = self.origin[1] + (np.arange(ny) + 0.5) * self.spacing
        return xc, yc

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Cell ``[i, j]`` (row, col) containing each point; may lie outside the grid.

        xy : (n, 2) m -> (n, 2) int.
        """
        pts = _as_points(xy)
        j = np.floor((pts[:, 0] - self.origin[0]) / self.spacing).astype(int)
        i = np.floor((pts[:, 1] - self.origin[1]) / self.spacing).astype(int)
        return np.column_stack([i, j])

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        """Centres (x, y) in m of cells ``[i, j]``: (m, 2) int -> (m, 2) float."""
        c = np.asarray(cells)
        if c.ndim == 1 and c.shape[0] == 2:
            c = c[None, :]
        if c.ndim != 2 or c.shape[1] != 2:
            raise ConfigError(f"cells must have shape (m, 2), got {np.shape(cells)}")
        x = self.origin[0] + (c[:, 1] + 0.5) * self.spacing
        y = self.origin[1] + (c[:, 0] + 0.5) * self.spacing
        return np.column_stack([x, y]).astype(float)

    def in_grid(self, cells: np.ndarray) -> np.ndarray:
        """(m,) bool: the cells ``[i, j]`` lie inside the grid."""
        c = np.atleast_2d(np.asarray(cells))
        ny, nx = self.shape
        return (c[:, 0] >= 0) & (c[:, 0] < ny) & (c[:, 1] >= 0) & (c[:, 1] < nx)

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: the point lies in a free cell of the grid (points off the grid are not free)."""
        cells = self.world_to_cell(xy)
        inside = self.in_grid(cells)
        out = np.zeros(len(cells), dtype=bool)
        ci = cells[inside]
        out[inside] = ~self.blocked[ci[:, 0], ci[:, 1]]
        return out

    # ------------------------------------------------------------------ operations
    def inflate(self, margin_m: float) -> OccupancyGrid:
        """A new grid with every cell whose centre lies within ``margin_m`` of a blocked cell blocked.

        The distance is from the free cell's centre to the nearest edge of a blocked cell, taken as
        the centre-to-centre distance minus half a cell (exact for axis-aligned neighbours). Cells
        off the grid count as blocked, so the grid's edge is a wall too. These are the thesis's
        no-fly zones (Sec. 6.2): the walls grown by the formation's size.
        """
        if not (np.isfinite(margin_m) and margin_m >= 0):
            raise ConfigError(f"margin_m must be >= 0, got {margin_m}")
        if margin_m == 0:
            return self
        padded = np.pad(self.blocked, 1, constant_values=True)
        dist = ndimage.distance_transform_edt(~padded) * self.spacing
        grown = (dist - 0.5 * self.spacing) < margin_m
        return OccupancyGrid(self.origin, self.spacing, grown[1:-1, 1:-1] | self.blocked)

    def nearest_free_cell(self, cells: np.ndarray) -> np.ndarray:
        """The nearest free cell (Euclidean, in cells) to each cell ``[i, j]`` (clamped to the grid).

        Raises ConfigError if the grid has no free cell.
        """
        if self.blocked.all():
            raise ConfigError("occupancy grid has no free cell")
        c = np.atleast_2d(np.asarray(cells, dtype=int)).copy()
        ny, nx = self.shape
        c[:, 0] = np.clip(c[:, 0], 0, ny - 1)
        c[:, 1] = np.clip(c[:, 1], 0, nx - 1)
        _, idx = ndimage.distance_transform_edt(self.blocked, return_indices=True)
        return np.column_stack([idx[0][c[:, 0], c[:, 1]], idx[1][c[:, 0], c[:, 1]]])

    def project_to_free(self, xy: np.ndarray) -> np.ndarray:
        """Nearest free point to each point: a free point is returned unchanged, any other point
        moves to the centre of the nearest free cell. (n, 2) m -> (n, 2) m."""
        pts = _as_points(xy).copy()
        ok = self.is_free(pts)
        if not ok.all():
            cells = self.nearest_free_cell(self.world_to_cell(pts[~ok]))
            pts[~ok] = self.cell_to_world(cells)
        return pts
