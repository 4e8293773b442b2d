"""The surveillance region: an outer boundary polygon with interior walls (polygons).

Free space is inside the outer polygon and outside every wall. ``rasterise`` turns it into an
:class:`~optsample.world.occupancy.OccupancyGrid` (a cell is free when its centre is free).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from optsample.errors import ConfigError
from optsample.world.occupancy import OccupancyGrid, _as_points

__all__ = ["Region", "segment_polygon", "rectangle_polygon"]


def rectangle_polygon(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Counter-clockwise (4, 2) polygon of the axis-aligned rectangle [x0, x1] x [y0, y1] in m."""
    if not (x1 > x0 and y1 > y0):
        raise ConfigError(f"rectangle must have x1 > x0 and y1 > y0, got {(x0, y0, x1, y1)}")
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def segment_polygon(p0: Sequence[float], p1: Sequence[float], thickness: float) -> np.ndarray:
    """A thick wall segment from p0 to p1 (m) of the given thickness (m) as a (4, 2) polygon.

    The rectangle extends thickness/2 either side of the segment and thickness/2 past each end.
    """
    a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    if not thickness > 0:
        raise ConfigError(f"wall thickness must be > 0, got {thickness}")
    d = b - a
    length = float(np.hypot(*d))
    if length == 0:
        raise ConfigError(f"wall segment must have distinct end points, got {a.tolist()} twice")
    t = d / length * thickness / 2
    n = np.array([-t[1], t[0]])
    return np.array([a - t - n, b + t - n, b + t + n, a - t + n])


def _check_polygon(poly: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(poly, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ConfigError(f"{name} must be a (k >= 3, 2) polygon, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ConfigError(f"{name} must have finite vertices")
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    if abs(area) == 0:
        raise ConfigError(f"{name} must have a non-zero area")
    p = p.copy()
    p.setflags(write=False)
    return p


def _inside_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd ray casting; points on an edge may go either way. (n, 2), (k, 2) -> (n,) bool."""
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    x1, y1 = poly[:, 0][None, :], poly[:, 1][None, :]
    x2, y2 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    crosses = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_int = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    hits = crosses & (x < x_int)
    return (np.count_nonzero(hits, axis=1) % 2) == 1


def _box_of(poly: np.ndarray) -> tuple[float, float, float, float] | None:
    """``(x0, y0, x1, y1)`` when ``poly`` is :func:`rectangle_polygon`'s axis-aligned rectangle
    (that vertex order), else None. For it :func:`_inside_polygon`'s even-odd test gives exactly
    ``x0 <= x < x1 and y0 <= y < y1`` (only the vertical edges cross the ray, at ``x0`` and ``x1``)."""
    if poly.shape != (4, 2):
        return None
    (a, b), (c, d), (e, f), (g, h) = poly.tolist()
    if a == g and c == e and b == d and f == h and c > a and f > b:
        return (a, b, c, f)
    return None


def _distance_to_edges(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Euclidean distance from each point to the polygon's boundary. (n, 2) -> (n,) m."""
    a = poly[None, :, :]
    b = np.roll(poly, -1, axis=0)[None, :, :]
    p = pts[:, None, :]
    ab = b - a
    denom = np.sum(ab * ab, axis=2)
    s = np.clip(np.sum((p - a) * ab, axis=2) / denom, 0.0, 1.0)
    closest = a + s[:, :, None] * ab
    return np.min(np.linalg.norm(p - closest, axis=2), axis=1)


@dataclass(frozen=True, eq=False)
class Region:
    """A 2-D region: the outer boundary minus interior walls.

    Parameters
    ----------
    outer : (k, 2) array
        Vertices (x, y) in m of the outer boundary polygon.
    walls : sequence of (k_w, 2) arrays
        Interior wall polygons (m); see :func:`segment_polygon` for thick segments.
    """

    outer: np.ndarray
    walls: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "outer", _check_polygon(self.outer, "region.outer"))
        walls = tuple(_check_polygon(w, f"region.walls[{k}]") for k, w in enumerate(self.walls))
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "_box", _box_of(self.outer) if not walls else None)

    @classmethod
    def rectangle(
        cls, width: float, height: float, walls: Sequence[np.ndarray] = (), origin=(0.0, 0.0)
    ) -> Region:
        """The rectangle [x0, x0 + width] x [y0, y0 + height] (m) with interior walls."""
        if not width > 0 or not height > 0:
            raise ConfigError(f"region width and height must be > 0, got {width}, {height}")
        x0, y0 = float(origin[0]), float(origin[1])
        return cls(rectangle_polygon(x0, y0, x0 + width, y0 + height), tuple(walls))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the outer boundary in m."""
        lo, hi = self.outer.min(axis=0), self.outer.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: the point (n, 2) m lies in free space (inside outer, outside every wall)."""
        pts = _as_points(xy)
        if self._box is not None:  # the ray casting's answer in four comparisons (_box_of)
            x0, y0, x1, y1 = self._box
            x, y = pts[:, 0], pts[:, 1]
            return (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
        inside = _inside_polygon(pts, self.outer)
        for w in self.walls:
            inside &= ~_inside_polygon(pts, w)
        return inside

    def signed_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) to the nearest boundary or wall edge, positive in free space and negative
        inside walls or outside the region. (n, 2) -> (n,).

        Exact in free space; inside overlapping walls it is the distance to the nearest edge of any
        wall, which is a lower bound of the depth (good enough for a planner's margin).
        """
        pts = _as_points(xy)
        d = _distance_to_edges(pts, self.outer)
        for w in self.walls:
            d = np.minimum(d, _distance_to_edges(pts, w))
        return np.where(self.contains(pts), d, -d)

    def rasterise(self, spacing: float, *, check_openings: bool = True) -> OccupancyGrid:
        """Occupancy grid of the bounding box at ``spacing`` m; a cell is free if its centre is.

        Raises ConfigError if a wall covers no cell centre (thinner than the grid resolves) or, with
        ``check_openings``, if the grid closes an opening: its free cells fall into more
        4-connected pieces than a grid four times finer shows (an opening narrower than a cell).
        """
        if not (np.isfinite(spacing) and spacing > 0):
            raise ConfigError(f"spacing must be > 0, got {spacing}")
        x0, y0, x1, y1 = self.bounds
        nx = int(np.ceil((x1 - x0) / spacing - 1e-9))
        ny = int(np.ceil((y1 - y0) / spacing - 1e-9))
        if nx < 2 or ny < 2:
            raise ConfigError(
                f"spacing {spacing} m is too coarse for a region {x1 - x0} x {y1 - y0} m"
            )
        grid = self._raster(spacing, nx, ny)
        for k, w in enumerate(self.walls):
            if not _inside_polygon(self._centres(grid), w).any():
                raise ConfigError(
                    f"region.walls[{k}] covers no cell at spacing {spacing} m; expected a spacing"
                    " below the wall's thickness"
                )
        if check_openings:
            fine = self._raster(spacing / 4, 4 * nx, 4 * ny)
            n_coarse = _count_pieces(grid.free, min_cells=1)
            n_fine = _count_pieces(fine.free, min_cells=16)
            if n_coarse > n_fine:
                raise ConfigError(
                    f"spacing {spacing} m is too coarse to resolve an opening between walls: free"
                    f" space falls into {n_coarse} pieces instead of {n_fine}; expected a smaller"
                    " spacing"
                )
        return grid

    def _centres(self, grid: OccupancyGrid) -> np.ndarray:
        xc, yc = grid.cell_centres()
        X, Y = np.meshgrid(xc, yc)
        return np.column_stack([X.ravel(), Y.ravel()])

    def _raster(self, spacing: float, nx: int, ny: int) -> OccupancyGrid:
        x0, y0, _, _ = self.bounds
        dummy = OccupancyGrid((x0, y0), spacing, np.zeros((ny, nx), dtype=bool))
        free = self.contains(self._centres(dummy)).reshape(ny, nx)
        return OccupancyGrid((x0, y0), spacing, ~free)


def _count_pieces(free: np.ndarray, min_cells: int) -> int:
    labels, n = ndimage.label(free)
    if n == 0:
        return 0
    sizes = np.bincount(labels.ravel())[1:]
    return int(np.count_nonzero(sizes >= min_cells))
