"""Geometry oracles shared by the tests: is a straight sensor move clear of the walls?"""

from __future__ import annotations

import numpy as np

from optsample.world.occupancy import OccupancyGrid


def segments_touch_cells(a: np.ndarray, b: np.ndarray, grid: OccupancyGrid) -> np.ndarray:
    """(k,) bool: the closed segment from ``a[k]`` to ``b[k]`` (m) touches a closed blocked cell
    of ``grid``, by the separating-axis test of a segment against each square (vectorised over
    segments and blocked cells; a geometry oracle independent of :func:`segment_cells`). The
    segments' ends lie in free cells of the rectangular grid, so none leaves it."""
    h = grid.spacing
    lo = grid.origin[None, :] + h * np.argwhere(grid.blocked)[:, ::-1]  # (c, 2) corners (x, y)
    seg_lo, seg_hi = np.minimum(a, b)[:, None, :], np.maximum(a, b)[:, None, :]
    boxes = np.all((seg_hi >= lo[None]) & (seg_lo <= lo[None] + h), axis=2)  # (k, c)
    d = (b - a)[:, None, :]
    side = []
    for cx, cy in ((0, 0), (h, 0), (0, h), (h, h)):  # each corner's side of the segment's line
        rx, ry = lo[None, :, 0] + cx - a[:, None, 0], lo[None, :, 1] + cy - a[:, None, 1]
        side.append(np.sign(d[..., 0] * ry - d[..., 1] * rx))
    side = np.array(side)
    line = ~(np.all(side > 0, axis=0) | np.all(side < 0, axis=0))
    return np.any(boxes & line, axis=1)
