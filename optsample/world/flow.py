"""Steady incompressible laminar Navier–Stokes on a staggered (MAC) finite-volume grid.

Computes the ventilated rooms of Sec. 6.2 / 7.2 (the thesis took them from Comsol):
``(u . grad) u = -grad p + nu lap u``, ``div u = 0`` on the cells of an
:class:`~optsample.world.occupancy.OccupancyGrid`, solved by :func:`solve_flow` (Picard steps, each
a sparse direct solve of the saddle-point system) for a :class:`FlowProblem` with no-slip walls,
:class:`Inlet`, :class:`Outlet` and :class:`MovingWall` segments on the outer edge. ``u`` has shape
``(ny, nx + 1)`` (vertical faces), ``v`` ``(ny + 1, nx)`` (horizontal faces). The boundary
conditions, the convection schemes (:data:`SCHEMES`) and the verification against Ghia et al.
(1982) are in docs/world.md ("The flow").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy import ndimage

from optsample.errors import ConfigError, SolverError
from optsample.world.occupancy import OccupancyGrid

__all__ = ["Inlet", "Outlet", "MovingWall", "FlowProblem", "FlowSolution", "solve_flow",
           "boundary_segment", "SCHEMES"]

SCHEMES = ("central", "upwind", "hybrid")

# Cell type codes on the padded grid (one ring of ghost cells around the domain).
_FLUID, _SOLID, _INLET, _OUTLET = 0, 1, 2, 3
# Neighbour kinds in the momentum stencil.
_REG, _ZG, _WALL = 0, 1, 2


@dataclass(frozen=True)
class Inlet:
    """A velocity inlet on the outer edge of the grid.

    Parameters
    ----------
    p0, p1 : (2,) tuples, m, end points (x, y) of a segment on one side of the grid's outer edge.
    speed : float, m/s, the inward normal speed (> 0).
    name : str, a label (e.g. ``"contaminated"``, ``"A"``).
    """

    p0: tuple[float, float]
    p1: tuple[float, float]
    speed: float
    name: str = "inlet"


@dataclass(frozen=True)
class Outlet:
    """A pressure outlet (fixed kinematic pressure ``pressure`` in m^2/s^2) on the outer edge.

    The pressure is imposed at the centre of the ghost cell beyond the opening, half a cell
    outside the domain; the velocity has a zero normal gradient there. Flow may leave or enter.
    """

    p0: tuple[float, float]
    p1: tuple[float, float]
    pressure: float = 0.0
    name: str = "outlet"


@dataclass(frozen=True)
class MovingWall:
    """A segment of the outer edge moving tangentially at ``velocity`` m/s.

    The sign follows the axis along the side: +x for the bottom and top sides, +y for the left and
    right sides (the lid of the classical cavity is ``MovingWall((0, 1), (1, 1), 1.0)``).
    """

    p0: tuple[float, float]
    p1: tuple[float, float]
    velocity: float
    name: str = "wall"


def boundary_segment(
    grid: OccupancyGrid, p0: Sequence[float], p1: Sequence[float], name: str, *, min_cells: int = 1
) -> tuple[str, np.ndarray]:
    """The side of the grid's outer edge a segment lies on and the boundary cells it covers.

    Parameters
    ----------
    grid : OccupancyGrid
    p0, p1 : (2,) m
        End points of the segment.
    name : str
        Field name used in error messages (e.g. ``"room.inlets[0]"``).
    min_cells : int
        The least number of free boundary cells the segment must open onto; fewer means the grid
        is too coarse to resolve the opening.

    Returns
    -------
    side : {"left", "right", "bottom", "top"}
    cells : (m,) int
        Indices along the side (rows for left/right, columns for bottom/top) of the free boundary
        cells whose edge centre lies on the segment.
    """
    a = np.asarray(p0, dtype=float).reshape(-1)
    b = np.asarray(p1, dtype=float).reshape(-1)
    if a.shape != (2,) or b.shape != (2,) or not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ConfigError(f"{name} end points must be two finite (x, y) pairs, got {p0}, {p1}")
    x0, x1, y0, y1 = grid.extent
    h = grid.spacing
    tol = 1e-6 * max(x1 - x0, y1 - y0)
    on = {
        "left": abs(a[0] - x0) < tol and abs(b[0] - x0) < tol,
        "right": abs(a[0] - x1) < tol and abs(b[0] - x1) < tol,
        "bottom": abs(a[1] - y0) < tol and abs(b[1] - y0) < tol,
        "top": abs(a[1] - y1) < tol and abs(b[1] - y1) < tol,
    }
    sides = [s for s, ok in on.items() if ok]
    if not sides:
        raise ConfigError(
            f"{name} must lie on the outer boundary of the domain (x = {x0:g} or {x1:g}, or"
            f" y = {y0:g} or {y1:g}), got the segment {a.tolist()} -> {b.tolist()}"
        )
    side = sides[0]
    xc, yc = grid.cell_centres()
    if side in ("left", "right"):
        lo, hi = sorted((a[1], b[1]))
        centres, free = yc, ~grid.blocked[:, 0 if side == "left" else -1]
    else:
        lo, hi = sorted((a[0], b[0]))
        centres, free = xc, ~grid.blocked[0 if side == "bottom" else -1, :]
    if hi - lo <= 0:
        raise ConfigError(f"{name} must have a positive length, got {a.tolist()} -> {b.tolist()}")
    cells = np.flatnonzero((centres > lo) & (centres < hi) & free)
    if cells.size < min_cells:
        raise ConfigError(
            f"{name} ({hi - lo:g} m on the {side} side) opens onto {cells.size} free cell(s) at"
            f" spacing {h:g} m; expected at least {min_cells}: refine the grid or widen the opening"
        )
    return side, cells


@dataclass(frozen=True, eq=False)
class FlowProblem:
    """A steady laminar flow problem on an occupancy grid.

    Parameters
    ----------
    grid : OccupancyGrid
        Solid cells (``blocked``) and the cell size ``spacing`` (m).
    viscosity : float
        Kinematic viscosity ``nu``, m^2/s.
    inlets, outlets, moving_walls : sequences of :class:`Inlet`, :class:`Outlet`,
        :class:`MovingWall`, all on the outer edge of the grid.
    scheme : {"central", "upwind", "hybrid"}
        Convection scheme.
    min_opening_cells : int
        The least number of cells an inlet or outlet must span (ConfigError otherwise).
    """

    grid: OccupancyGrid
    viscosity: float
    inlets: tuple[Inlet, ...] = ()
    outlets: tuple[Outlet, ...] = ()
    moving_walls: tuple[MovingWall, ...] = ()
    scheme: str = "central"
    min_opening_cells: int = 1

    def __post_init__(self) -> None:
        if not (np.isfinite(self.viscosity) and self.viscosity > 0):
            raise ConfigError(f"viscosity must be > 0 m^2/s, got {self.viscosity}")
        if self.scheme not in SCHEMES:
            raise ConfigError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        for k, inlet in enumerate(self.inlets):
            if not (np.isfinite(inlet.speed) and inlet.speed > 0):
                raise ConfigError(f"inlets[{k}].speed must be > 0 m/s, got {inlet.speed}")
        for name in ("inlets", "outlets", "moving_walls"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def padded_types(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cell types, boundary velocity (bu, bv) and outlet pressure on the padded grid.

        Returns four ``(ny + 2, nx + 2)`` arrays: type codes (fluid, solid, inlet, outlet), the
        velocity of each non-fluid cell's boundary (wall or inlet velocity, m/s) in x and in y,
        and the pressure of outlet ghost cells.
        """
        g = self.grid
        ny, nx = g.shape
        T = np.full((ny + 2, nx + 2), _SOLID, dtype=np.int8)
        T[1:-1, 1:-1] = np.where(g.blocked, _SOLID, _FLUID)
        bu = np.zeros(T.shape)
        bv = np.zeros(T.shape)
        pout = np.zeros(T.shape)

        def ring(side: str, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if side == "left":
                return cells + 1, np.zeros_like(cells)
            if side == "right":
                return cells + 1, np.full_like(cells, nx + 1)
            if side == "bottom":
                return np.zeros_like(cells), cells + 1
            return np.full_like(cells, ny + 1), cells + 1

        inward = {"left": (1.0, 0.0), "right": (-1.0, 0.0), "bottom": (0.0, 1.0), "top": (0.0, -1.0)}
        taken = np.zeros(T.shape, dtype=bool)
        groups = (("moving_walls", self.moving_walls), ("inlets", self.inlets),
                  ("outlets", self.outlets))
        for label, items in groups:
            for k, item in enumerate(items):
                min_cells = 1 if label == "moving_walls" else self.min_opening_cells
                side, cells = boundary_segment(g, item.p0, item.p1, f"{label}[{k}]",
                                               min_cells=min_cells)
                I, J = ring(side, cells)
                if taken[I, J].any():
                    raise ConfigError(f"{label}[{k}] ({item.name}) overlaps another boundary segment")
                taken[I, J] = True
                if label == "moving_walls":
                    if side in ("left", "right"):
                        bv[I, J] = item.velocity
                    else:
                        bu[I, J] = item.velocity
                elif label == "inlets":
                    T[I, J] = _INLET
                    bu[I, J] = inward[side][0] * item.speed
                    bv[I, J] = inward[side][1] * item.speed
                else:
                    T[I, J] = _OUTLET
                    pout[I, J] = item.pressure
        return T, bu, bv, pout


@dataclass(frozen=True, eq=False)
class FlowSolution:
    """A converged steady flow.

    Attributes
    ----------
    problem : FlowProblem
    u : (ny, nx + 1) array
        x-velocity on vertical faces, m/s (0 in solids).
    v : (ny + 1, nx) array
        y-velocity on horizontal faces, m/s.
    p : (ny, nx) array
        Kinematic pressure at cell centres, m^2/s^2 (NaN in solids).
    n_iter : int
        Picard iterations.
    residual : float
        Final relative change of the velocity between iterations.
    divergence : float
        ``max |net outflow of a cell| / (max |velocity| * spacing)`` (dimensionless).
    """

    problem: FlowProblem
    u: np.ndarray
    v: np.ndarray
    p: np.ndarray
    n_iter: int
    residual: float
    divergence: float

    def cell_velocity(self) -> np.ndarray:
        """Velocity at cell centres, the mean of the two faces: ``(ny, nx, 2)`` m/s (0 in solids)."""
        uc = 0.5 * (self.u[:, :-1] + self.u[:, 1:])
        vc = 0.5 * (self.v[:-1, :] + self.v[1:, :])
        out = np.stack([uc, vc], axis=-1)
        out[self.problem.grid.blocked] = 0.0
        return out

    def cell_divergence(self) -> np.ndarray:
        """Net volume outflow of each cell per unit depth, m^2/s: ``(ny, nx)`` (0 in solids)."""
        h = self.problem.grid.spacing
        d = h * (self.u[:, 1:] - self.u[:, :-1] + self.v[1:, :] - self.v[:-1, :])
        return np.where(self.problem.grid.blocked, 0.0, d)


def _face_status(T: np.ndarray, bu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Status of the x-faces of the padded grid, shape ``(NY, NX - 1)``.

    Returns (unknown mask, fixed mask, fixed value). A face is unknown between two fluid cells or
    between a fluid cell and an outlet ghost; fixed (no-penetration or inlet) between a fluid cell
    and a solid or inlet cell; inactive otherwise.
    """
    L, R = T[:, :-1], T[:, 1:]
    unk = ((L == _FLUID) & (R == _FLUID)) | ((L == _FLUID) & (R == _OUTLET)) | (
        (L == _OUTLET) & (R == _FLUID))
    wallish_R = (R == _SOLID) | (R == _INLET)
    wallish_L = (L == _SOLID) | (L == _INLET)
    fix_R = (L == _FLUID) & wallish_R
    fix_L = wallish_L & (R == _FLUID)
    val = np.where(fix_R, bu[:, 1:], 0.0) + np.where(fix_L, bu[:, :-1], 0.0)
    # the normal velocity of a (tangentially moving) solid wall is zero
    val = np.where(fix_R & (R == _SOLID), 0.0, val)
    val = np.where(fix_L & (L == _SOLID), 0.0, val)
    return unk, fix_R | fix_L, val


def _weights(F: np.ndarray, D: float, scheme: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interpolation weights (on P, on the neighbour) and the effective conductance ``D`` (m^2/s)."""
    if scheme == "central":
        return np.full_like(F, 0.5), np.full_like(F, 0.5), D
    up = (F > 0).astype(float)
    if scheme == "upwind":
        return up, 1.0 - up, D
    high = np.abs(F) > 2.0 * D
    wP = np.where(high, up, 0.5)
    return wP, 1.0 - wP, np.where(high, 0.0, D)


class _Triplets:
    """Sparse-matrix triplets (rows, cols, vals) and right-hand-side pairs (rhs rows, rhs vals)."""

    def __init__(self) -> None:
        self.rows, self.cols, self.vals, self.rhs_rows, self.rhs_vals = [], [], [], [], []

    def add(self, rows, cols, vals) -> None:
        self.rows.append(rows)
        self.cols.append(cols)
        self.vals.append(vals)

    def add_rhs(self, rows, vals) -> None:
        self.rhs_rows.append(rows)
        self.rhs_vals.append(vals)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """rows, cols, vals, rhs_rows, rhs_vals, each concatenated."""
        return tuple(np.concatenate(x) for x in (self.rows, self.cols, self.vals, self.rhs_rows,
                                                 self.rhs_vals))


class _Momentum:
    """The x-momentum rows (in the x-face layout; transpose the inputs for y).

    T, bu, pout : (NY, NX) padded cell arrays; U : (NY, NX - 1) x-face values (fixed values and the
    current iterate); V : (NY - 1, NX) y-face values; uidx : (NY, NX - 1) global unknown index of
    x-faces (-1 if not unknown); fixed : (NY, NX - 1) fixed x-faces; pidx : (NY, NX) global
    pressure index (-1 if not fluid).
    """

    def __init__(self, T, bu, pout, U, V, uidx, fixed, pidx, h, nu, scheme) -> None:
        self.T, self.bu, self.pout, self.U, self.V = T, bu, pout, U, V
        self.uidx, self.pidx, self.h, self.nu, self.scheme = uidx, pidx, h, nu, scheme
        self.I, self.K = np.nonzero(uidx >= 0)
        self.row = uidx[self.I, self.K]
        self.uP = U[self.I, self.K]
        self.aP = np.zeros(self.I.size)
        self.active = (uidx >= 0) | fixed
        self.out = _Triplets()

    def triplets(self) -> tuple[np.ndarray, ...]:
        """rows, cols, vals, rhs_rows, rhs_vals of every x-momentum row."""
        self._along()
        self._across()
        self.out.add(self.row, self.row, self.aP)
        self._pressure_gradient()
        return self.out.arrays()

    def _neighbour(self, mask, F, nI, nK) -> None:
        """Convection and diffusion between the faces of ``mask`` and their neighbours."""
        wP, wN, De = _weights(F, self.nu, self.scheme)
        self.aP[mask] += F * wP + De
        cN = F * wN - De
        nidx = self.uidx[nI, nK]
        m_unk = nidx >= 0
        sel = np.flatnonzero(mask)
        self.out.add(self.row[sel[m_unk]], nidx[m_unk], cN[m_unk])
        self.out.add_rhs(self.row[sel[~m_unk]], -cN[~m_unk] * self.U[nI[~m_unk], nK[~m_unk]])

    def _along(self) -> None:
        """East / west: the neighbours along the flow direction of this component."""
        I, K, h, uP = self.I, self.K, self.h, self.uP
        n_faces = self.U.shape[1]
        for dk, sign in ((1, 1.0), (-1, -1.0)):
            nK = K + dk
            nKc = np.clip(nK, 0, n_faces - 1)
            m = (nK >= 0) & (nK < n_faces) & self.active[I, nKc]
            F_reg = sign * h * 0.5 * (uP + self.U[I, nKc])
            if m.any():
                self._neighbour(m, F_reg[m], I[m], nKc[m])
            zg = ~m  # outlet face: zero normal gradient, outflow at the face's own velocity
            self.aP[zg] += sign * h * uP[zg]

    def _across(self) -> None:
        """North / south: the tangential neighbours, or a wall half a cell away."""
        I, K, h, T, nu = self.I, self.K, self.h, self.T, self.nu
        for di, sign in ((1, 1.0), (-1, -1.0)):
            nI = I + di
            vrow = I if di == 1 else I - 1
            F = sign * h * 0.5 * (self.V[vrow, K] + self.V[vrow, K + 1])
            active = self.active[nI, K]
            if active.any():
                self._neighbour(active, F[active], nI[active], K[active])
            zg = ~active & (T[nI, K] == _OUTLET) & (T[nI, K + 1] == _OUTLET)
            self.aP[zg] += F[zg]
            wall = ~active & ~zg
            # wall half a cell away: flux = F u_w - 2 nu (u_w - u_P)
            uw = 0.5 * (self.bu[nI, K] + self.bu[nI, K + 1])
            self.aP[wall] += 2.0 * nu
            self.out.add_rhs(self.row[wall], (2.0 * nu - F[wall]) * uw[wall])

    def _pressure_gradient(self) -> None:
        """The term h (p_R - p_L); an outlet ghost's fixed pressure goes to the right-hand side."""
        I, K, h = self.I, self.K, self.h
        for dk, sign in ((0, -1.0), (1, 1.0)):
            pc = self.pidx[I, K + dk]
            fl = pc >= 0
            self.out.add(self.row[fl], pc[fl], np.full(fl.sum(), sign * h))
            self.out.add_rhs(self.row[~fl], -sign * h * self.pout[I[~fl], K[~fl] + dk])


class _System:
    """Index maps and the Picard loop of one flow problem."""

    def __init__(self, problem: FlowProblem) -> None:
        self.problem = problem
        self.h = problem.grid.spacing
        T, bu, bv, pout = problem.padded_types()
        self.T, self.bu, self.bv, self.pout = T, bu, bv, pout
        u_unk, u_fix, u_val = _face_status(T, bu)
        vt_unk, vt_fix, vt_val = _face_status(T.T, bv.T)
        self.u_unk, self.u_fix, self.u_val = u_unk, u_fix, u_val
        self.v_unk, self.v_fix, self.v_val = vt_unk.T, vt_fix.T, vt_val.T
        nu_, nv_ = int(u_unk.sum()), int(self.v_unk.sum())
        fluid = T == _FLUID
        n_p = int(fluid.sum())
        if n_p == 0:
            raise ConfigError("the flow domain has no fluid cell")
        self.uidx = np.full(u_unk.shape, -1)
        self.uidx[u_unk] = np.arange(nu_)
        self.vidx = np.full(self.v_unk.shape, -1)
        self.vidx[self.v_unk] = nu_ + np.arange(nv_)
        self.pidx = np.full(T.shape, -1)
        self.pidx[fluid] = nu_ + nv_ + np.arange(n_p)
        self.n_u, self.n_v, self.n_p = nu_, nv_, n_p
        # a fluid component without an outlet gets a pressure gauge in one cell's continuity row
        # (docs/world.md, "The flow"); with no net inflow its multiplier is 0
        labels, n_comp = ndimage.label(fluid)
        outlet_adj = ndimage.binary_dilation(T == _OUTLET, structure=ndimage.generate_binary_structure(2, 1))
        self.gauges = []
        for c in range(1, n_comp + 1):
            comp = labels == c
            if (comp & outlet_adj).any():
                continue
            net = self._net_inflow(comp)
            scale = max(1e-30, float(np.abs(bu).max() + np.abs(bv).max())) * self.h
            if abs(net) > 1e-9 * scale * max(1, comp.sum()):
                raise ConfigError(
                    f"a closed part of the flow domain (no outlet) receives a net inflow of {net:g}"
                    " m^2/s; expected an outlet in every part that has an inlet")
            self.gauges.append(self.pidx[comp])  # all members; the first is pinned
        self.n = nu_ + nv_ + n_p + len(self.gauges)
        self._cont = self.continuity()

    def _net_inflow(self, comp: np.ndarray) -> float:
        """Inflow (m^2/s) through the fixed faces of the cells in ``comp``: (west - east) +
        (south - north) face velocities times ``h``."""
        h = self.h
        U = np.where(self.u_fix, self.u_val, 0.0)
        V = np.where(self.v_fix, self.v_val, 0.0)
        net = h * (U[comp[:, 1:]].sum() - U[comp[:, :-1]].sum())
        net += h * (V[comp[1:, :]].sum() - V[comp[:-1, :]].sum())
        return float(net)

    def fields(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        U = np.where(self.u_fix, self.u_val, 0.0)
        V = np.where(self.v_fix, self.v_val, 0.0)
        U[self.u_unk] = x[: self.n_u]
        V[self.v_unk] = x[self.n_u: self.n_u + self.n_v]
        return U, V

    def continuity(self):
        """Rows of -h * div (symmetric with the gradient block) and their right-hand side."""
        h = self.h
        fluid = self.T == _FLUID
        I, J = np.nonzero(fluid)
        prow = self.pidx[I, J]
        out = _Triplets()
        faces = ((self.uidx, self.u_fix, self.u_val, I, J, -1.0),      # east face: -h u
                 (self.uidx, self.u_fix, self.u_val, I, J - 1, 1.0),   # west face: +h u
                 (self.vidx, self.v_fix, self.v_val, I, J, -1.0),
                 (self.vidx, self.v_fix, self.v_val, I - 1, J, 1.0))
        for idx, fix, val, fi, fj, s in faces:
            ix = idx[fi, fj]
            m = ix >= 0
            out.add(prow[m], ix[m], np.full(m.sum(), s * h))
            f = fix[fi, fj]
            out.add_rhs(prow[f], -s * h * val[fi, fj][f])
        for g, members in enumerate(self.gauges):
            lam = np.full(1, self.n_u + self.n_v + self.n_p + g)
            ref = members[:1]
            out.add(ref, lam, np.ones(1))
            out.add(lam, ref, np.ones(1))
        return out.arrays()

    def matrix(self, U: np.ndarray, V: np.ndarray):
        pb = self.problem
        h, nu = self.h, pb.viscosity
        parts = [
            _Momentum(self.T, self.bu, self.pout, U, V, self.uidx, self.u_fix, self.pidx, h, nu,
                      pb.scheme).triplets(),
            _Momentum(self.T.T, self.bv.T, self.pout.T, V.T, U.T, self.vidx.T, self.v_fix.T,
                      self.pidx.T, h, nu, pb.scheme).triplets(),
            self._cont,
        ]
        r = np.concatenate([q[0] for q in parts])
        c = np.concatenate([q[1] for q in parts])
        v = np.concatenate([q[2] for q in parts])
        A = sp.csc_matrix((v, (r, c)), shape=(self.n, self.n))
        b = np.zeros(self.n)
        for q in parts:
            np.add.at(b, q[3], q[4])
        return A, b


def solve_flow(problem: FlowProblem, *, tol: float = 1e-9, max_iter: int = 300) -> FlowSolution:
    """Solve the steady Navier–Stokes equations of ``problem`` by Picard iteration from rest.

    Parameters
    ----------
    problem : FlowProblem
    tol : float
        Stop when ``max |vel_k+1 - vel_k| <= tol * max |vel_k+1|``.
    max_iter : int
        Raise :class:`~optsample.errors.SolverError` if not converged by then.

    Returns
    -------
    FlowSolution
    """
    s = _System(problem)
    x = np.zeros(s.n)
    ref = max(1e-300, float(np.abs(s.u_val).max(initial=0) + np.abs(s.v_val).max(initial=0)),
              float(np.abs(s.bu).max() + np.abs(s.bv).max()))
    change = np.inf
    it = 0
    nvel = s.n_u + s.n_v
    for it in range(1, max_iter + 1):
        U, V = s.fields(x)
        A, b = s.matrix(U, V)
        try:
            x_new = spla.spsolve(A, b)
        except RuntimeError as exc:  # singular factor
            raise SolverError(f"flow: sparse solve failed at Picard iteration {it}: {exc}") from exc
        if not np.isfinite(x_new).all():
            raise SolverError(f"flow: non-finite solution at Picard iteration {it}")
        scale = max(ref, float(np.abs(x_new[:nvel]).max(initial=0)))
        change = float(np.abs(x_new[:nvel] - x[:nvel]).max(initial=0)) / scale
        x = x_new
        if change <= tol:
            break
    else:
        raise SolverError(
            f"flow: Picard iteration did not converge in {max_iter} iterations (relative change"
            f" {change:.3g} > tol {tol:g}); lower the Reynolds number, refine the grid or use"
            " scheme 'hybrid'")
    U, V = s.fields(x)
    u, v = U[1:-1, :].copy(), V[:, 1:-1].copy()
    for members in s.gauges:  # report closed components' pressure with mean zero
        x[members] -= x[members].mean()
    p = np.full(problem.grid.shape, np.nan)
    fl = s.pidx[1:-1, 1:-1] >= 0
    p[fl] = x[s.pidx[1:-1, 1:-1][fl]]
    sol = FlowSolution(problem, u, v, p, it, change, 0.0)
    vmax = max(float(np.abs(u).max()), float(np.abs(v).max()), 1e-300)
    div = float(np.abs(sol.cell_divergence()).max()) / (vmax * problem.grid.spacing)
    return replace(sol, divergence=div)
