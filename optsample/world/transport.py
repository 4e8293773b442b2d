"""Transient advection–diffusion of a contaminant on the cells of a flow grid.

:func:`transport` solves ``dc/dt + div(u c) = K lap c`` in conservative finite-volume form on the
fluid cells, with the face velocities of a MAC flow (:mod:`optsample.world.flow`): upwind or TVD
(:data:`LIMITERS`) advection, central diffusion, Heun (SSP RK2) steps. :func:`inlet_inflow` sets
the release on the inlets; :func:`upwind_operator` assembles the linear upwind operator that
:mod:`optsample.world.adjoint` transposes. Units: m, s, and the release's concentration unit. The
scheme, boundary faces and time step are in docs/world.md ("The transport").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from optsample.errors import ConfigError
from optsample.world.flow import FlowProblem, boundary_segment
from optsample.world.occupancy import OccupancyGrid

__all__ = ["LIMITERS", "TransportResult", "transport", "inlet_inflow", "upwind_operator",
           "n_steps_for"]

LIMITERS = ("upwind", "minmod", "van_leer")


@dataclass(frozen=True, eq=False)
class TransportResult:
    """Concentration snapshots of a transport run.

    Attributes
    ----------
    times : (nt,) array
        Output times, s.
    c : (nt, ny, nx) array
        Cell-average concentration at ``times`` (0 in solid cells).
    mass : (nt,) array
        Total mass ``sum c h^2`` (per unit depth) at ``times``.
    dt : float
        The largest time step used, s.
    n_steps : int
        Number of Runge–Kutta steps taken.
    limiter : str
    """

    times: np.ndarray
    c: np.ndarray
    mass: np.ndarray
    dt: float
    n_steps: int
    limiter: str


def _phi(r: np.ndarray, limiter: str) -> np.ndarray:
    if limiter == "minmod":
        return np.maximum(0.0, np.minimum(1.0, r))
    ar = np.abs(r)
    return (r + ar) / (1.0 + ar)


class _Operator:
    """The semi-discrete right-hand side dc/dt = R(c) on one grid and flow."""

    def __init__(self, grid, u, v, K, inflow_u, inflow_v, limiter):
        ny, nx = grid.shape
        self.h = grid.spacing
        self.K = K
        self.limiter = limiter
        fluid = ~grid.blocked
        self.fluid = fluid
        # fluid mask padded by two cells of non-fluid in the face direction
        self.Fx = np.pad(fluid, ((0, 0), (2, 2)), constant_values=False)
        self.Fy = np.pad(fluid, ((2, 2), (0, 0)), constant_values=False)
        self.u, self.v = u, v
        Lx, Rx = self.Fx[:, 1:nx + 2], self.Fx[:, 2:nx + 3]
        Ly, Ry = self.Fy[1:ny + 2, :], self.Fy[2:ny + 3, :]
        self.int_x, self.int_y = Lx & Rx, Ly & Ry
        # boundary faces: exactly one side fluid
        self.bx_L, self.bx_R = Lx & ~Rx, ~Lx & Rx   # fluid on the left / on the right
        self.by_L, self.by_R = Ly & ~Ry, ~Ly & Ry
        self.inflow_u, self.inflow_v = inflow_u, inflow_v
        # padded work arrays (two ghost cells each side along the face direction, kept at 0)
        self._Cx = np.zeros((ny, nx + 4))
        self._Cy = np.zeros((ny + 4, nx))
        if limiter != "upwind":
            LLx, RRx = self.Fx[:, 0:nx + 1], self.Fx[:, 3:nx + 4]
            LLy, RRy = self.Fy[0:ny + 1, :], self.Fy[3:ny + 4, :]
            self.tvd_x = (self.int_x & LLx, self.int_x & RRx)
            self.tvd_y = (self.int_y & LLy, self.int_y & RRy)

    def _face_values(self, Cp, vel, tvd, axis):
        """Advective face values on interior faces along one axis."""
        n = Cp.shape[axis] - 4
        sl = [slice(None), slice(None)]

        def take(a, b):
            sl[axis] = slice(a, b)
            return Cp[tuple(sl)]

        LL, L, R, RR = take(0, n + 1), take(1, n + 2), take(2, n + 3), take(3, n + 4)
        pos = vel > 0
        cf = np.where(pos, L, R)
        if self.limiter == "upwind":
            return cf
        okL, okR = tvd
        dRL = R - L
        # gradient ratio on the upwind side: (L - LL) / (R - L) for vel > 0, (RR - R) / (R - L) else
        num = np.where(pos, L - LL, RR - R)
        safe = np.abs(dRL) > 0
        r = np.divide(num, dRL, out=np.zeros_like(dRL), where=safe)
        ok = np.where(pos, okL, okR)
        return cf + np.where(ok, np.where(pos, 0.5, -0.5) * _phi(r, self.limiter) * dRL, 0.0)

    def __call__(self, C: np.ndarray) -> np.ndarray:
        h, K = self.h, self.K
        ny, nx = C.shape
        Cx, Cy = self._Cx, self._Cy
        Cx[:, 2:nx + 2] = C
        Cy[2:ny + 2, :] = C
        u, v = self.u, self.v
        # x-faces (ny, nx + 1)
        cf = self._face_values(Cx, u, getattr(self, "tvd_x", None), 1)
        L, R = Cx[:, 1:nx + 2], Cx[:, 2:nx + 3]
        fx = np.where(self.int_x, h * u * cf - K * (R - L), 0.0)
        # boundary x-faces: outflow carries the fluid cell's value, inflow the inflow value
        fx = np.where(self.bx_L, h * u * np.where(u > 0, L, self.inflow_u), fx)
        fx = np.where(self.bx_R, h * u * np.where(u < 0, R, self.inflow_u), fx)
        cf = self._face_values(Cy, v, getattr(self, "tvd_y", None), 0)
        B, T = Cy[1:ny + 2, :], Cy[2:ny + 3, :]
        fy = np.where(self.int_y, h * v * cf - K * (T - B), 0.0)
        fy = np.where(self.by_L, h * v * np.where(v > 0, B, self.inflow_v), fy)
        fy = np.where(self.by_R, h * v * np.where(v < 0, T, self.inflow_v), fy)
        dC = -(fx[:, 1:] - fx[:, :-1] + fy[1:, :] - fy[:-1, :]) / (h * h)
        return np.where(self.fluid, dC, 0.0)

    def upwind_terms(self):
        """``(A, b)`` with ``dc/dt = A c + b`` for the upwind scheme: ``A`` (n, n) csr (1/s, cells
        ``k = i nx + j``, zero rows and columns in solid cells), ``b`` (n,) the inflow faces'
        release (concentration/s). Built from the faces :meth:`__call__` uses, each face flux
        ``F = a_first c_first + a_second c_second + f_in`` (first = left or lower cell) taken out
        of its first cell and into its second; the adjoint of the scheme is ``A^T``."""
        h, K = self.h, self.K
        ny, nx = self.fluid.shape
        n = ny * nx
        idx = np.arange(n).reshape(ny, nx)
        rows, cols, vals = [], [], []
        b = np.zeros(n)
        for vel, inner, b_first, b_second, inflow, axis in (
                (self.u, self.int_x, self.bx_L, self.bx_R, self.inflow_u, 1),
                (self.v, self.int_y, self.by_L, self.by_R, self.inflow_v, 0)):
            pos, neg = vel > 0, vel < 0
            a1 = np.where(inner, h * vel * pos + K, np.where(b_first, h * vel * pos, 0.0))
            a2 = np.where(inner, h * vel * ~pos - K, np.where(b_second, h * vel * neg, 0.0))
            f_in = (np.where(b_first, h * vel * ~pos * inflow, 0.0)
                    + np.where(b_second, h * vel * ~neg * inflow, 0.0))
            # the cells on each side of every face (-1 beyond the grid)
            pad = [(0, 0), (0, 0)]
            pad[axis] = (1, 1)
            cells = np.pad(idx, pad, constant_values=-1)
            first = cells[:, :-1] if axis == 1 else cells[:-1, :]
            second = cells[:, 1:] if axis == 1 else cells[1:, :]
            for cell, sign in ((first, -1.0), (second, 1.0)):  # out of the first, into the second
                for coef, other in ((a1, first), (a2, second)):
                    ok = (cell >= 0) & (other >= 0) & (coef != 0)
                    rows.append(cell[ok])
                    cols.append(other[ok])
                    vals.append(sign * coef[ok] / (h * h))
                ok = (cell >= 0) & (f_in != 0)
                np.add.at(b, cell[ok], sign * f_in[ok] / (h * h))
        r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        keep = self.fluid.ravel()[r]
        A = sparse.csr_matrix((w[keep], (r[keep], c[keep])), shape=(n, n))
        b[~self.fluid.ravel()] = 0.0
        return A, b

    def stable_dt(self, cfl: float) -> float:
        h, K = self.h, self.K
        u, v = np.abs(self.u), np.abs(self.v)
        rate = h * (u[:, :-1] + u[:, 1:] + v[:-1, :] + v[1:, :]) + 4.0 * K
        rate = rate[self.fluid]
        top = float(rate.max()) if rate.size else 0.0
        return np.inf if top <= 0 else cfl * h * h / top


def transport(
    grid: OccupancyGrid,
    u: np.ndarray,
    v: np.ndarray,
    diffusivity: float,
    times: Sequence[float],
    *,
    c0: np.ndarray | None = None,
    inflow_u: np.ndarray | None = None,
    inflow_v: np.ndarray | None = None,
    limiter: str = "van_leer",
    cfl: float = 0.45,
) -> TransportResult:
    """Integrate the advection–diffusion equation from ``t = 0`` to each of ``times``.

    Parameters
    ----------
    grid : OccupancyGrid (blocked = solid).
    u : (ny, nx + 1) array, v : (ny + 1, nx) array
        Face velocities, m/s (``FlowSolution.u``, ``.v``).
    diffusivity : float
        Isotropic diffusivity ``K``, m^2/s (>= 0).
    times : (nt,) increasing sequence of output times >= 0, s.
    c0 : (ny, nx) array, optional
        Initial concentration (0 by default).
    inflow_u, inflow_v : arrays of the shapes of ``u`` and ``v``, optional
        Concentration carried in where the flow enters through a boundary face (0 by default).
    limiter : {"upwind", "minmod", "van_leer"}
    cfl : float
        Safety factor in (0, 1] of the explicit step (0.5 or less for positivity with TVD).

    Returns
    -------
    TransportResult
    """
    ny, nx = grid.shape
    u, v, iu, iv = _check_flow(grid, u, v, diffusivity, inflow_u, inflow_v)
    if limiter not in LIMITERS:
        raise ConfigError(f"limiter must be one of {LIMITERS}, got {limiter!r}")
    if not 0 < cfl <= 1:
        raise ConfigError(f"cfl must be in (0, 1], got {cfl}")
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size == 0 or times[0] < 0 or np.any(np.diff(times) < 0):
        raise ConfigError(f"times must be a non-empty increasing sequence >= 0, got {times[:5]}...")
    C = np.zeros((ny, nx)) if c0 is None else np.array(c0, dtype=float)
    if C.shape != (ny, nx):
        raise ConfigError(f"c0 must have shape {(ny, nx)}, got {C.shape}")
    C[grid.blocked] = 0.0
    op = _Operator(grid, u, v, float(diffusivity), iu, iv, limiter)
    rhs = op
    if limiter == "upwind":  # linear: step with its matrix, whose transpose is world.adjoint's
        A, b = op.upwind_terms()

        def rhs(C):
            return (A @ C.ravel() + b).reshape(ny, nx)
    dt_max = op.stable_dt(cfl)
    h2 = grid.spacing**2
    out = np.empty((times.size, ny, nx))
    mass = np.empty(times.size)
    t = 0.0
    n_steps = 0
    for k, t_out in enumerate(times):
        span = t_out - t
        if span > 0:
            m = n_steps_for(span, dt_max)
            dt = span / m
            for _ in range(m):
                C1 = C + dt * rhs(C)
                C = 0.5 * (C + C1 + dt * rhs(C1))
            n_steps += m
            t = t_out
        out[k] = C
        mass[k] = float(C.sum() * h2)
    return TransportResult(times, out, mass, float(dt_max), n_steps, limiter)


def _check_flow(grid: OccupancyGrid, u, v, diffusivity: float, inflow_u, inflow_v) -> tuple:
    """``u, v, inflow_u, inflow_v`` as float arrays (inflows 0 by default), after checking their
    shapes and the diffusivity."""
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
    if iu.shape != u.shape or iv.shape != v.shape:
        raise ConfigError("inflow_u, inflow_v must have the shapes of u and v")
    return u, v, iu, iv


def n_steps_for(span: float, dt_max: float) -> int:
    """The number of equal Heun steps :func:`transport` takes over ``span`` s (step <= dt_max)."""
    return 1 if not np.isfinite(dt_max) else int(np.ceil(span / dt_max - 1e-9))


def upwind_operator(grid: OccupancyGrid, u, v, diffusivity: float, inflow_u=None,
                    inflow_v=None) -> _Operator:
    """The semi-discrete operator :func:`transport` steps with ``limiter="upwind"``; its
    ``upwind_terms()`` is ``(A, b)`` of ``dc/dt = A c + b`` and ``stable_dt(cfl)`` its step
    bound. Arguments as for :func:`transport` (``inflow_u, inflow_v``: 0 by default)."""
    u, v, iu, iv = _check_flow(grid, u, v, diffusivity, inflow_u, inflow_v)
    return _Operator(grid, u, v, float(diffusivity), iu, iv, "upwind")


def inlet_inflow(
    problem: FlowProblem, concentration: Mapping[str, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Inflow concentration on the boundary faces of the named inlets of a flow problem.

    Parameters
    ----------
    problem : FlowProblem
    concentration : mapping inlet name -> release concentration (>= 0); unnamed inlets carry 0.

    Returns
    -------
    inflow_u : (ny, nx + 1) array, inflow_v : (ny + 1, nx) array
        For :func:`transport`.
    """
    grid = problem.grid
    ny, nx = grid.shape
    iu = np.zeros((ny, nx + 1))
    iv = np.zeros((ny + 1, nx))
    names = [inlet.name for inlet in problem.inlets]
    for key, value in concentration.items():
        if key not in names:
            raise ConfigError(f"release inlet must be one of {names}, got {key!r}")
        if not (np.isfinite(value) and value >= 0):
            raise ConfigError(f"release concentration of inlet {key!r} must be >= 0, got {value}")
    for k, inlet in enumerate(problem.inlets):
        c_in = float(concentration.get(inlet.name, 0.0))
        side, cells = boundary_segment(grid, inlet.p0, inlet.p1, f"inlets[{k}]")
        if side == "left":
            iu[cells, 0] = c_in
        elif side == "right":
            iu[cells, nx] = c_in
        elif side == "bottom":
            iv[0, cells] = c_in
        else:
            iv[ny, cells] = c_in
    return iu, iv
