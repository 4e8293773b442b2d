"""A computed room field: concentration snapshots and a steady wind on a cell grid.

:class:`RoomField` follows the :class:`~optsample.world.field.Field` protocol: bilinear in space
between cell centres, linear in time between snapshots (held before the first and after the last),
zero wind in solid cells, solid cells' concentration taken from the nearest fluid cell. Built by
:func:`optsample.world.rooms.room_field`, which also caches it on disk. See docs/world.md
("The room field").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from optsample.errors import ConfigError
from optsample.world.occupancy import OccupancyGrid, _as_points
from optsample.world.region import Region

__all__ = ["RoomField"]


def _bilinear_setup(grid: OccupancyGrid, pts: np.ndarray):
    ny, nx = grid.shape
    h = grid.spacing
    fx = (pts[:, 0] - grid.origin[0]) / h - 0.5
    fy = (pts[:, 1] - grid.origin[1]) / h - 0.5
    j0 = np.clip(np.floor(fx).astype(int), 0, max(nx - 2, 0))
    i0 = np.clip(np.floor(fy).astype(int), 0, max(ny - 2, 0))
    wx = np.clip(fx - j0, 0.0, 1.0) if nx > 1 else np.zeros(len(pts))
    wy = np.clip(fy - i0, 0.0, 1.0) if ny > 1 else np.zeros(len(pts))
    j1 = np.minimum(j0 + 1, nx - 1)
    i1 = np.minimum(i0 + 1, ny - 1)
    return i0, i1, j0, j1, wx, wy


def _bilinear(a: np.ndarray, s) -> np.ndarray:
    i0, i1, j0, j1, wx, wy = s
    if a.ndim == 3:  # trailing component axis
        wx, wy = wx[:, None], wy[:, None]
    return ((1 - wy) * ((1 - wx) * a[i0, j0] + wx * a[i0, j1])
            + wy * ((1 - wx) * a[i1, j0] + wx * a[i1, j1]))


@dataclass(frozen=True, eq=False)
class RoomField:
    """A room's truth: steady wind and a transient plume on the cells of an occupancy grid.

    Parameters
    ----------
    region : Region
        Outer boundary and walls (m).
    occupancy : OccupancyGrid
        The walls rasterised at the flow grid's spacing (``blocked`` = wall); inflate it for
        no-fly zones.
    times : (nt,) array
        Snapshot times, s (increasing, from the start of the release at t = 0).
    c : (nt, ny, nx) array
        Cell-average concentration at ``times`` (release concentration units; 0 in walls).
    velocity : (ny, nx, 2) array
        Steady wind at cell centres, m/s (0 in walls).
    inlets, outlets : dict name -> (2,) array
        Centres (x, y) in m of the openings, e.g. ``{"contaminated": ..., "A": ...}``.
    release : dict name -> float
        Release concentration per inlet.
    info : dict
        Plain numbers about the computation (Picard iterations, divergence, time step, ...).
    """

    region: Region
    occupancy: OccupancyGrid
    times: np.ndarray
    c: np.ndarray
    velocity: np.ndarray
    inlets: dict
    outlets: dict
    release: dict
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float).reshape(-1)
        c = np.asarray(self.c, dtype=float)
        ny, nx = self.occupancy.shape
        if c.shape != (times.size, ny, nx):
            raise ConfigError(f"c must have shape {(times.size, ny, nx)}, got {c.shape}")
        vel = np.asarray(self.velocity, dtype=float)
        if vel.shape != (ny, nx, 2):
            raise ConfigError(f"velocity must have shape {(ny, nx, 2)}, got {vel.shape}")
        if times.size == 0 or np.any(np.diff(times) <= 0):
            raise ConfigError("times must be a non-empty strictly increasing sequence")
        blocked = self.occupancy.blocked
        if blocked.all():
            raise ConfigError("room has no free cell")
        # nearest fluid value into the walls (for interpolation next to walls)
        _, (ii, jj) = ndimage.distance_transform_edt(blocked, return_indices=True)
        c_filled = c[:, ii, jj]
        vel = np.where(blocked[..., None], 0.0, vel)
        for a in (times, c, c_filled, vel):
            a.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "velocity", vel)
        object.__setattr__(self, "_c_filled", c_filled)
        object.__setattr__(self, "inlets", {k: np.asarray(v, dtype=float) for k, v in self.inlets.items()})
        object.__setattr__(self, "outlets", {k: np.asarray(v, dtype=float) for k, v in self.outlets.items()})

    # ------------------------------------------------------------------ time
    def _time_weights(self, t: float) -> tuple[int, int, float]:
        ts = self.times
        if not np.isfinite(t):
            raise ConfigError(f"t must be finite, got {t}")
        if t <= ts[0]:
            return 0, 0, 0.0
        if t >= ts[-1]:
            k = ts.size - 1
            return k, k, 0.0
        k = int(np.searchsorted(ts, t, side="right") - 1)
        w = (t - ts[k]) / (ts[k + 1] - ts[k])
        return k, k + 1, float(w)

    def snapshot(self, t: float) -> np.ndarray:
        """Cell concentrations at time ``t`` (linear between snapshots): ``(ny, nx)`` (0 in walls)."""
        k0, k1, w = self._time_weights(float(t))
        return (1 - w) * self.c[k0] + w * self.c[k1]

    # ------------------------------------------------------------------ Field protocol
    def concentration(self, xy: np.ndarray, t: float) -> np.ndarray:
        """Concentration at points ``xy`` ``(n, 2)`` m at time ``t`` s: ``(n,)``."""
        pts = _as_points(xy)
        s = _bilinear_setup(self.occupancy, pts)
        k0, k1, w = self._time_weights(float(t))
        a = _bilinear(self._c_filled[k0], s)
        if w > 0:
            a = (1 - w) * a + w * _bilinear(self._c_filled[k1], s)
        return a

    def wind(self, xy: np.ndarray, t: float) -> np.ndarray:
        """Wind velocity at ``xy`` ``(n, 2)`` m: ``(n, 2)`` m/s (steady: ``t`` is ignored)."""
        pts = _as_points(xy)
        return _bilinear(self.velocity, _bilinear_setup(self.occupancy, pts))

    # ------------------------------------------------------------------ summaries
    def maximum(self, t: float | None = None) -> np.ndarray:
        """Centre (x, y) in m of the free cell with the largest concentration at time ``t``: (2,).

        ``t = None`` takes the last snapshot (``times[-1]``). Before any contaminant has arrived
        (the field is zero everywhere, e.g. at t = 0) the maximum is taken at the free cell
        nearest the contaminated inlet, where it will appear.
        """
        t = self.times[-1] if t is None else t
        snap = np.where(self.occupancy.blocked, -np.inf, self.snapshot(t))
        if not snap.max() > 0:
            cell = self.occupancy.nearest_free_cell(self.occupancy.world_to_cell(
                self.source_position[None, :]))
            return self.occupancy.cell_to_world(cell)[0]
        i, j = np.unravel_index(int(np.argmax(snap)), snap.shape)
        return self.occupancy.cell_to_world(np.array([[i, j]]))[0]

    def maximum_value(self, t: float | None = None) -> float:
        """The largest cell concentration over the free area at time ``t`` (None: the last)."""
        t = self.times[-1] if t is None else t
        snap = self.snapshot(t)
        return float(snap[self.occupancy.free].max())

    @property
    def source_position(self) -> np.ndarray:
        """Centre of the first inlet with a positive release (the contaminated inlet): (2,) m."""
        for name, value in self.release.items():
            if value > 0:
                return self.inlets[name]
        raise ConfigError("room has no inlet with a positive release concentration")
