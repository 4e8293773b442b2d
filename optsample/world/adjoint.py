"""The linear transport operator, its adjoint, and source-receptor maps on a computed flow.

With the first-order upwind scheme, the semi-discrete transport of :mod:`optsample.world.transport`
is linear and affine in the release:

    dc/dt = A c + b,

``A`` the (n_cells, n_cells) upwind advection–diffusion operator of a flow (zero rows and columns
in solid cells) and ``b`` the inflow term of the openings' release concentrations (``A 0 + b`` is
the operator applied to ``c = 0``). :func:`transport_matrix` builds ``A`` exactly by applying the
transport's own operator to five probe fields (cells coloured ``(i + 2 j) mod 5``: a 5-point
stencil's columns of one colour never share a row), so ``A c`` equals the operator to round-off.

The concentration at a receptor cell ``r`` is linear in the source term, so one solve of the
adjoint (transposed) problem for ``r`` gives the sensitivity of that reading to every candidate
source at once:

* steady, a point source of ``q`` (concentration m^2/s per unit depth) in cell ``s`` adds
  ``q / h^2`` to ``dc_s/dt``; the steady state ``c = -A^{-1} e_s q / h^2`` gives
  ``c_r = q G[r, s]`` with ``G[r, :] = -(A^{-T} e_r) / h^2`` (one sparse solve with ``A^T``);
  a release concentration ``c_in`` on an opening gives ``c_r = c_in (-(A^{-T} e_r) . b_1)``,
  ``b_1`` that opening's inflow term per unit concentration (:class:`SourceReceptor`).
* transient, an initial field ``c(0) = e_s`` evolves as ``c(T) = M^m e_s`` with the transport's
  Heun step ``M = I + dt A + dt^2 A^2 / 2`` and the same steps ``dt``; so
  ``c_r(T) = ((M^T)^m e_r)[s]`` for every ``s`` from one backward run
  (:func:`adjoint_transient`). This is the discrete adjoint: it agrees with forward runs to
  round-off.

``A`` is non-singular when every fluid cell drains to an outlet (a ventilated room); a closed box
conserves mass and has no steady state for a source.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy import sparse
from scipy.sparse import linalg as splinalg

from optsample.errors import ConfigError, SolverError
from optsample.world.flow import FlowProblem
from optsample.world.occupancy import OccupancyGrid
from optsample.world.transport import _Operator, inlet_inflow

__all__ = ["transport_matrix", "inflow_source", "adjoint_transient", "SourceReceptor"]


def _operator(grid, u, v, diffusivity, inflow_u=None, inflow_v=None):
    ny, nx = grid.shape
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    if u.shape != (ny, nx + 1) or v.shape != (ny + 1, nx):
        raise ConfigError(f"u, v must have shapes {(ny, nx + 1)} and {(ny + 1, nx)}, got {u.shape},"
                          f" {v.shape}")
    if not (np.isfinite(diffusivity) and diffusivity >= 0):
        raise ConfigError(f"diffusivity must be >= 0 m^2/s, got {diffusivity}")
    iu = np.zeros_like(u) if inflow_u is None else np.asarray(inflow_u, dtype=float)
    iv = np.zeros_like(v) if inflow_v is None else np.asarray(inflow_v, dtype=float)
    return _Operator(grid, u, v, float(diffusivity), iu, iv, "upwind")


def transport_matrix(grid: OccupancyGrid, u, v, diffusivity: float) -> sparse.csr_matrix:
    """The upwind transport operator ``A`` (module docstring) as a sparse matrix.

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
    op = _operator(grid, u, v, diffusivity)
    ny, nx = grid.shape
    ii, jj = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    colour = (ii + 2 * jj) % 5
    rows, cols, vals = [], [], []
    for col in range(5):
        probe = (colour == col).astype(float)
        out = op(probe)
        nz = np.flatnonzero(out.ravel())
        if nz.size == 0:
            continue
        ri, rj = np.divmod(nz, nx)
        # the probed column that reaches row (ri, rj): the cell of this colour among its stencil
        for di, dj in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)):
            si, sj = ri + di, rj + dj
            ok = (si >= 0) & (si < ny) & (sj >= 0) & (sj < nx)
            ok[ok] &= colour[si[ok], sj[ok]] == col
            rows.append(nz[ok])
            cols.append(si[ok] * nx + sj[ok])
            vals.append(out.ravel()[nz[ok]])
    n = ny * nx
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n, n))


def inflow_source(problem: FlowProblem, flow, diffusivity: float,
                  concentration: Mapping[str, float]) -> np.ndarray:
    """The inflow term ``b`` (ny nx,) in concentration/s of a release on the named openings
    (``{name: c_in}``), for the flow ``flow`` (a FlowSolution) of ``problem``."""
    iu, iv = inlet_inflow(problem, concentration)
    op = _operator(problem.grid, flow.u, flow.v, diffusivity, iu, iv)
    return op(np.zeros(problem.grid.shape)).ravel()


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
    op = _operator(grid, u, v, diffusivity)
    A = transport_matrix(grid, u, v, diffusivity)
    AT = A.T.tocsr()
    ny, nx = grid.shape
    rc = np.atleast_2d(np.asarray(receptors, dtype=int))
    if rc.shape[1] != 2 or not grid.in_grid(rc).all():
        raise ConfigError(f"receptors must be (k, 2) cells on the grid {grid.shape}, got {rc.tolist()}")
    L = np.zeros((ny * nx, len(rc)))
    L[rc[:, 0] * nx + rc[:, 1], np.arange(len(rc))] = 1.0
    dt_max = op.stable_dt(cfl)
    m = 1 if not np.isfinite(dt_max) else int(np.ceil(t_end / dt_max - 1e-9))
    dt = t_end / m
    for _ in range(m):
        L1 = L + dt * (AT @ L)
        L = 0.5 * (L + L1 + dt * (AT @ L1))
    return L.T.reshape(len(rc), ny, nx)


class SourceReceptor:
    """Steady source-receptor map of a ventilated room's computed flow (module docstring).

    One sparse LU factorisation of ``A^T`` on the fluid cells; each receptor cell then costs one
    pair of triangular solves, cached.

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

    @property
    def n_sources(self) -> int:
        """Candidate sources: the fluid cells, then the openings."""
        return self.fluid.size + len(self.openings)

    def source_xy(self, opening_xy: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """(n_sources, 2) positions (m) of the candidates: cell centres, then the openings'
        centres from ``opening_xy`` (NaN where not given)."""
        ny, nx = self.grid.shape
        cells = np.column_stack(np.divmod(self.fluid, nx))
        xy = self.grid.cell_to_world(cells)
        extra = np.array([np.asarray((opening_xy or {}).get(k, (np.nan, np.nan)), dtype=float)
                          for k in self.openings]).reshape(-1, 2)
        return np.vstack([xy, extra])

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

    def row(self, cell) -> np.ndarray:
        """Steady sensitivities ``(n_sources,)`` of the reading in ``cell``: to a unit point
        source (concentration m^2/s) in each fluid cell, then to a unit release concentration
        on each opening."""
        lam = self.adjoint(cell)
        out = [-lam / self._h2] + [np.array([-lam @ b]) for b in self.openings.values()]
        return np.concatenate(out)
