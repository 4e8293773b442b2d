"""The linear transport operator, its adjoint, and source-receptor maps on a computed flow.

With the first-order upwind scheme the transport of :mod:`optsample.world.transport` is
``dc/dt = A c + b`` (``A`` from :func:`transport_matrix`, ``b`` from :func:`inflow_source`); one
run of the transposed problem per receptor cell gives that reading's sensitivity to every candidate
source: steady (:class:`SourceReceptor`, ``G[r, :] = -(A^{-T} e_r) / h^2``), from an initial
field (:func:`adjoint_transient`), or for a release held from ``t = 0``
(:class:`TransientSourceReceptor`). Each is the discrete adjoint of the forward upwind runs (they
agree to round-off). The derivations are in docs/world.md ("The adjoint"); the Bayesian STE that
uses them in docs/sensors-and-baselines.md.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import linalg as splinalg

from optsample.errors import ConfigError, SolverError
from optsample.world.flow import FlowProblem
from optsample.world.occupancy import OccupancyGrid
from optsample.world.transport import inlet_inflow, n_steps_for, upwind_operator

__all__ = ["transport_matrix", "inflow_source", "adjoint_transient", "SourceReceptor",
           "TransientSourceReceptor"]


def transport_matrix(grid: OccupancyGrid, u, v, diffusivity: float) -> sparse.csr_matrix:
    """The upwind transport operator ``A`` as a sparse matrix: the one
    :func:`~optsample.world.transport.transport` steps with (``limiter="upwind"``).

    Parameters
    ----------
    grid : OccupancyGrid (blocked = solid).
    u : (ny, nx + 1) array, v : (ny + 1, nx) array
        Face velocities, m/s (``FlowSolution.u``, ``.v``).
    diffusivity : float, m^2/s.

    Returns
    -------
    (ny nx, ny nx) csr_matrix, cells numbered row-major (``k = i nx + j``), units 1/s.
    """
    return upwind_operator(grid, u, v, diffusivity).upwind_terms()[0]


def inflow_source(problem: FlowProblem, flow, diffusivity: float,
                  concentration: Mapping[str, float]) -> np.ndarray:
    """The inflow term ``b`` (ny nx,) in concentration/s of a release on the named openings
    (``{name: c_in}``), for the flow ``flow`` (a FlowSolution) of ``problem``."""
    iu, iv = inlet_inflow(problem, concentration)
    return upwind_operator(problem.grid, flow.u, flow.v, diffusivity, iu, iv).upwind_terms()[1]


def adjoint_transient(grid: OccupancyGrid, u, v, diffusivity: float, t_end: float, receptors,
                      *, cfl: float = 0.45) -> np.ndarray:
    """Sensitivity of the concentration at receptor cells at ``t_end`` to a unit initial
    concentration in every cell (the discrete adjoint of ``transport(..., limiter="upwind")``).

    Parameters
    ----------
    grid, u, v, diffusivity
        As for :func:`transport_matrix`.
    t_end : float, s, > 0.
    receptors : (k, 2) int array of cells ``[i, j]``.
    cfl : float, as for :func:`~optsample.world.transport.transport` (the same steps are taken).

    Returns
    -------
    (k, ny, nx) array: ``S[r, i, j] = c_r(t_end)`` for ``c(0) = 1`` in cell ``(i, j)``, 0 elsewhere.
    """
    if not (np.isfinite(t_end) and t_end > 0):
        raise ConfigError(f"t_end must be > 0 s, got {t_end!r}")
    if not 0 < cfl <= 1:
        raise ConfigError(f"cfl must be in (0, 1], got {cfl}")
    op = upwind_operator(grid, u, v, diffusivity)
    AT = op.upwind_terms()[0].T.tocsr()
    ny, nx = grid.shape
    rc = np.atleast_2d(np.asarray(receptors, dtype=int))
    if rc.shape[1] != 2 or not grid.in_grid(rc).all():
        raise ConfigError(f"receptors must be (k, 2) cells on the grid {grid.shape}, got {rc.tolist()}")
    L = np.zeros((ny * nx, len(rc)))
    L[rc[:, 0] * nx + rc[:, 1], np.arange(len(rc))] = 1.0
    m = n_steps_for(t_end, op.stable_dt(cfl))
    dt = t_end / m
    for _ in range(m):
        L1 = L + dt * (AT @ L)
        L = 0.5 * (L + L1 + dt * (AT @ L1))
    return L.T.reshape(len(rc), ny, nx)


class _Candidates:
    """The candidate sources of a map: point sources in the cells :attr:`fluid` (flat indices
    ``i nx + j``), then the :attr:`openings` (name -> inflow term)."""

    grid: OccupancyGrid
    fluid: np.ndarray
    openings: dict

    @property
    def n_sources(self) -> int:
        """Candidate sources: the cells, then the openings."""
        return self.fluid.size + len(self.openings)

    def source_xy(self, opening_xy: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """(n_sources, 2) positions (m) of the candidates: cell centres, then the openings'
        centres from ``opening_xy`` (NaN where not given)."""
        xy = self.grid.cell_to_world(np.column_stack(np.divmod(self.fluid, self.grid.shape[1])))
        extra = np.array([np.asarray((opening_xy or {}).get(k, (np.nan, np.nan)), dtype=float)
                          for k in self.openings]).reshape(-1, 2)
        return np.vstack([xy, extra])


class SourceReceptor(_Candidates):
    """Steady source-receptor map of a ventilated room's computed flow: one sparse LU of ``A^T``
    on the fluid cells, then a pair of triangular solves per receptor cell (cached).

    Parameters
    ----------
    grid : OccupancyGrid
    u, v : face velocities (m/s) of the computed flow.
    diffusivity : float, m^2/s.
    openings : mapping name -> (ny nx,) array, optional
        Inflow terms per unit release concentration of candidate openings
        (:func:`inflow_source` with ``{name: 1.0}``).
    """

    def __init__(self, grid: OccupancyGrid, u, v, diffusivity: float,
                 openings: Mapping[str, np.ndarray] | None = None) -> None:
        self.grid = grid
        A = transport_matrix(grid, u, v, diffusivity)
        self.fluid = np.flatnonzero(~grid.blocked.ravel())
        Af = A[self.fluid][:, self.fluid].tocsc()
        try:
            self._lu = splinalg.splu(Af.T.tocsc())
        except RuntimeError as exc:
            raise SolverError(f"the transport operator is singular (no outlet drains some cells?): "
                              f"{exc}") from None
        self.openings = {k: np.asarray(b, dtype=float).ravel()[self.fluid]
                         for k, b in (openings or {}).items()}
        self._cache: dict[int, np.ndarray] = {}
        self._h2 = grid.spacing ** 2

    def adjoint(self, cell) -> np.ndarray:
        """``lambda = A^{-T} e_r`` on the fluid cells for receptor cell ``[i, j]`` (cached)."""
        i, j = (int(c) for c in np.asarray(cell).reshape(2))
        k = i * self.grid.shape[1] + j
        lam = self._cache.get(k)
        if lam is None:
            pos = np.searchsorted(self.fluid, k)
            if pos >= self.fluid.size or self.fluid[pos] != k:
                raise ConfigError(f"receptor cell {(i, j)} is not a fluid cell")
            e = np.zeros(self.fluid.size)
            e[pos] = 1.0
            lam = self._lu.solve(e)
            self._cache[k] = lam
        return lam

    def rows(self, cells, times=None) -> np.ndarray:
        """:meth:`row` of each cell ``(k, 2)``: ``(k, n_sources)`` (``times`` ignored: steady)."""
        return np.array([self.row(c) for c in np.atleast_2d(np.asarray(cells, dtype=int))])

    def row(self, cell) -> np.ndarray:
        """Steady sensitivities ``(n_sources,)`` of the reading in ``cell``: to a unit point
        source (concentration m^2/s) in each fluid cell, then to a unit release concentration
        on each opening."""
        lam = self.adjoint(cell)
        out = [-lam / self._h2] + [np.array([-lam @ b]) for b in self.openings.values()]
        return np.concatenate(out)


class TransientSourceReceptor(_Candidates):
    """Sensitivities of readings to releases that start at ``t = 0`` and are then held, from
    backward runs of the discrete adjoint, one per receptor cell (cached; docs/world.md).

    Exact (to round-off) at the snapshot times, linear in time between them, held after ``t_max``.

    Parameters
    ----------
    grid, u, v, diffusivity
        As for :func:`transport_matrix`.
    snapshot_dt : float, s.  t_max : float, s (the latest reading time needed).
    openings : mapping name -> (ny nx,) array, optional
        Inflow terms per unit release concentration of candidate openings (:func:`inflow_source`).
    candidates : (ny, nx) bool array, optional
        Cells that are candidate point sources (default: every fluid cell).
    cfl : float
    prefetch : int
        An uncached receptor's run also computes the fluid cells within ``prefetch`` cells of it
        (Chebyshev distance): one run costs about the same for dozens of columns as for one.
    """

    def __init__(self, grid: OccupancyGrid, u, v, diffusivity: float, *, snapshot_dt: float,
                 t_max: float, openings: Mapping[str, np.ndarray] | None = None, candidates=None,
                 cfl: float = 0.45, prefetch: int = 0) -> None:
        if not (isinstance(prefetch, int | np.integer) and prefetch >= 0):
            raise ConfigError(f"prefetch must be an integer >= 0, got {prefetch!r}")
        self.prefetch = int(prefetch)
        if not (np.isfinite(snapshot_dt) and snapshot_dt > 0):
            raise ConfigError(f"snapshot_dt must be > 0 s, got {snapshot_dt!r}")
        if not (np.isfinite(t_max) and t_max > 0):
            raise ConfigError(f"t_max must be > 0 s, got {t_max!r}")
        self.grid = grid
        op = upwind_operator(grid, u, v, diffusivity)
        self._AT = op.upwind_terms()[0].T.tocsr()
        self.m = n_steps_for(snapshot_dt, op.stable_dt(cfl))
        self.dt = snapshot_dt / self.m
        self.snapshot_dt = float(snapshot_dt)
        self.n_snap = int(np.ceil(t_max / snapshot_dt - 1e-9))
        self.times = self.snapshot_dt * np.arange(self.n_snap + 1)
        fluid = ~grid.blocked
        cand = fluid if candidates is None else (np.asarray(candidates, dtype=bool) & fluid)
        if cand.shape != grid.shape:
            raise ConfigError(f"candidates must have shape {grid.shape}, got {cand.shape}")
        self.cells = np.flatnonzero(cand.ravel())
        self.fluid = self.cells  # the candidate point sources (the name SourceReceptor uses)
        self.openings = {k: np.asarray(b, dtype=float).ravel() for k, b in (openings or {}).items()}
        # columns of the source matrix B (n_cells, n_sources): e_s / h^2, then the openings' b
        n = grid.shape[0] * grid.shape[1]
        cols = [sparse.csr_matrix((np.full(self.cells.size, 1.0 / grid.spacing ** 2),
                                   (self.cells, np.arange(self.cells.size))), shape=(n, self.cells.size))]
        if self.openings:
            cols.append(sparse.csr_matrix(np.column_stack(list(self.openings.values()))))
        self._BT = sparse.hstack(cols).T.tocsr()
        self._cache: dict[int, np.ndarray] = {}

    def _run(self, keys: list[int]) -> None:
        n = self._AT.shape[0]
        k = len(keys)
        lam = np.zeros((n, k))
        lam[keys, np.arange(k)] = 1.0
        S = np.zeros((n, k))
        AT, dt = self._AT, self.dt
        out = np.zeros((self.n_snap + 1, self.n_sources, k), dtype=np.float32)
        for j in range(1, self.n_snap + 1):
            for _ in range(self.m):
                S += lam
                l1 = lam + dt * (AT @ lam)
                lam = 0.5 * (lam + l1 + dt * (AT @ l1))
            W = dt * S + 0.5 * dt * dt * (AT @ S)
            out[j] = self._BT @ W
        for i, key in enumerate(keys):
            self._cache[key] = np.ascontiguousarray(out[:, :, i])

    def table(self, cell) -> np.ndarray:
        """(n_snap + 1, n_sources) sensitivities of a reading in ``cell`` at :attr:`times`."""
        i, j = (int(c) for c in np.asarray(cell).reshape(2))
        key = i * self.grid.shape[1] + j
        if key not in self._cache:
            self.rows([[i, j]], [0.0])
        return self._cache[key]

    def rows(self, cells, times) -> np.ndarray:
        """Sensitivities ``(k, n_sources)`` of readings in ``cells`` ((k, 2) ``[i, j]``, fluid)
        at ``times`` ((k,) s): to a unit point source (concentration m^2/s) in each candidate
        cell and a unit release concentration on each opening, both switched on at t = 0."""
        c = np.atleast_2d(np.asarray(cells, dtype=int))
        t = np.broadcast_to(np.asarray(times, dtype=float), (len(c),))
        nx = self.grid.shape[1]
        if not self.grid.in_grid(c).all() or self.grid.blocked[c[:, 0], c[:, 1]].any():
            raise ConfigError(f"receptor cells must be fluid cells of the grid, got {c.tolist()}")
        keys = (c[:, 0] * nx + c[:, 1]).tolist()
        new = {k for k in keys if k not in self._cache}
        if new and self.prefetch:  # the fluid cells within `prefetch` cells (Chebyshev) of each
            seed = np.zeros(self.grid.shape, dtype=bool)
            seed.flat[sorted(new)] = True
            near = ndimage.binary_dilation(seed, np.ones((2 * self.prefetch + 1,) * 2, dtype=bool))
            new |= {k for k in np.flatnonzero(near & ~self.grid.blocked).tolist()
                    if k not in self._cache}
        if new:
            self._run(sorted(new))
        f = np.clip(t / self.snapshot_dt, 0.0, float(self.n_snap))
        k0 = np.minimum(np.floor(f).astype(int), self.n_snap - 1)
        w = (f - k0)[:, None]
        out = np.empty((len(c), self.n_sources))
        for r, key in enumerate(keys):
            tab = self._cache[key]
            out[r] = (1 - w[r]) * tab[k0[r]] + w[r] * tab[k0[r] + 1]
        return out
