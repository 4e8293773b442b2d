"""Steady Navier–Stokes solver (optsample.world.flow) against published and exact oracles."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.world.flow import FlowProblem, Inlet, MovingWall, Outlet, solve_flow
from optsample.world.occupancy import OccupancyGrid

# Ghia, U., Ghia, K. N. & Shin, C. T. (1982), "High-Re solutions for incompressible flow using the
# Navier-Stokes equations and a multigrid method", J. Comput. Phys. 48, 387-411, Table I:
# u-velocity along the vertical line through the geometric centre of the cavity, Re = 100
# (129 x 129 grid), lid speed 1.
GHIA_Y = np.array([1.0000, 0.9766, 0.9688, 0.9609, 0.9531, 0.8516, 0.7344, 0.6172, 0.5000,
                   0.4531, 0.2813, 0.1719, 0.1016, 0.0703, 0.0625, 0.0547, 0.0000])
GHIA_U_RE100 = np.array([1.00000, 0.84123, 0.78871, 0.73722, 0.68717, 0.23151, 0.00332,
                         -0.13641, -0.20581, -0.21090, -0.15662, -0.10150, -0.06434, -0.04775,
                         -0.04192, -0.03717, 0.00000])


@functools.cache
def _cavity(n: int, scheme: str = "central", tol: float = 1e-9):
    grid = OccupancyGrid((0.0, 0.0), 1.0 / n, np.zeros((n, n), dtype=bool))
    problem = FlowProblem(grid, viscosity=1.0 / 100.0, scheme=scheme,
                          moving_walls=(MovingWall((0.0, 1.0), (1.0, 1.0), 1.0, name="lid"),))
    return solve_flow(problem, tol=tol)


def _centreline_u(sol, n: int) -> np.ndarray:
    """u on x = 0.5 at Ghia's y, linear between cell centres and the walls (u = 0, lid u = 1)."""
    uc = sol.u[:, n // 2]  # faces of column n/2 lie on x = 0.5 for even n
    y = (np.arange(n) + 0.5) / n
    return np.interp(GHIA_Y, np.r_[0.0, y, 1.0], np.r_[0.0, uc, 1.0])


@pytest.mark.parametrize("n", [16, 32])
def test_lid_driven_cavity_matches_ghia_re100(n):
    """Oracle: Ghia, Ghia & Shin (1982) Table I, Re = 100, u on the vertical centreline, within
    0.02 at all 17 points. 16 x 16 is the coarsest even grid that passes (max error 0.0188; 14 x 14
    gives 0.024); 32 x 32 gives 0.0020. Also the discrete divergence: < 1e-8 relative."""
    sol = _cavity(n)
    err = np.abs(_centreline_u(sol, n) - GHIA_U_RE100)
    assert err.max() <= 0.02, f"max |u - Ghia| = {err.max():.4f} on {n} x {n}"
    assert sol.divergence < 1e-8
    # the primary vortex turns the flow: negative u below the centre (a property of the cavity)
    assert _centreline_u(sol, n)[9] < -0.15


def test_cavity_converges_at_second_order():
    """Oracle: self-convergence (property): the centreline u at Ghia's points on 16, 32 and 64
    cells gives the observed order log2(|u16 - u32| / |u32 - u64|) >= 1.5 (observed 1.90; the
    scheme is second order). Ghia's table cannot serve here: its own error is about 0.003 (its
    u_min -0.2109 against about -0.214 from later spectral solutions), and the 64 x 64 and
    128 x 128 solutions sit 0.004 and 0.005 from it, converging to those values instead."""
    # The 64 x 64 grid (the cost of this test) stops its Picard iteration at a relative change of
    # 1e-6 (11 iterations instead of 16): an iteration error of order 1e-6 of the lid speed moves
    # |u32 - u64| (about 1e-3) by about 1e-3 relative, the order by about 1e-3 / ln 2 ~ 1.4e-3,
    # far inside the margin 1.9 - 1.5 (the order moves by 5e-7: 1.9046349 against 1.9046354).
    u = {n: _centreline_u(_cavity(n), n) for n in (16, 32)}
    u[64] = _centreline_u(_cavity(64, tol=1e-6), 64)
    d1 = np.abs(u[16] - u[32]).max()
    d2 = np.abs(u[32] - u[64]).max()
    assert np.log2(d1 / d2) >= 1.5, (d1, d2)


def test_channel_flow_is_plane_poiseuille():
    """Oracle: the exact plane Poiseuille profile u(y) = 6 U y (H - y) / H^2 far downstream of a
    uniform inlet (speed U) into a channel with a pressure outlet, within 0.02 U at h = H / 10
    (observed 0.014 U, the half-cell wall treatment's O(h^2) error); the discrete profile is a
    parabola (constant second differences, the property of fully developed flow); mass
    conservation (outflow = inflow) to round-off."""
    ny, nx, h = 10, 80, 0.1
    grid = OccupancyGrid((0.0, 0.0), h, np.zeros((ny, nx), dtype=bool))
    H, L, U = ny * h, nx * h, 1.0
    problem = FlowProblem(grid, viscosity=0.1, scheme="central",
                          inlets=(Inlet((0.0, 0.0), (0.0, H), U),),
                          outlets=(Outlet((L, 0.0), (L, H)),))
    sol = solve_flow(problem)
    y = (np.arange(ny) + 0.5) * h
    exact = 6 * U * y * (H - y) / H**2
    prof = sol.u[:, int(0.7 * nx)]
    d2 = np.diff(prof, 2)
    assert np.ptp(d2) < 1e-6 * U
    assert np.max(np.abs(prof - exact)) < 0.02 * U
    assert abs(sol.u[:, -1].sum() * h - U * H) < 1e-12
    assert sol.divergence < 1e-8


def test_flow_around_wall_is_divergence_free_and_symmetric():
    """Oracle: mirror symmetry (property). A channel symmetric about y = H/2 with a centred baffle
    gives u(y) = u(H - y) and v(y) = -v(H - y); the discrete divergence is < 1e-8 relative."""
    ny, nx, h = 12, 30, 1.0
    blocked = np.zeros((ny, nx), dtype=bool)
    blocked[4:8, 10:12] = True
    grid = OccupancyGrid((0.0, 0.0), h, blocked)
    problem = FlowProblem(grid, viscosity=0.2, scheme="hybrid",
                          inlets=(Inlet((0.0, 0.0), (0.0, ny * h), 0.5),),
                          outlets=(Outlet((nx * h, 0.0), (nx * h, ny * h)),))
    sol = solve_flow(problem)
    assert sol.divergence < 1e-8
    np.testing.assert_allclose(sol.u, sol.u[::-1, :], atol=1e-10)
    np.testing.assert_allclose(sol.v, -sol.v[::-1, :], atol=1e-10)
    c = sol.cell_velocity()
    assert np.all(c[blocked] == 0)


def test_inlet_not_on_boundary_is_config_error():
    """Oracle: the contract (bad input): an inlet inside the domain is a ConfigError naming it."""
    grid = OccupancyGrid((0.0, 0.0), 1.0, np.zeros((10, 10), dtype=bool))
    problem = FlowProblem(grid, viscosity=0.1, inlets=(Inlet((5.0, 2.0), (5.0, 4.0), 1.0),),
                          outlets=(Outlet((10.0, 0.0), (10.0, 10.0)),))
    with pytest.raises(ConfigError, match=r"inlets\[0\] must lie on the outer boundary"):
        solve_flow(problem)


def test_opening_narrower_than_grid_is_config_error():
    """Oracle: the contract (bad input): an inlet that covers no cell centre at this spacing."""
    grid = OccupancyGrid((0.0, 0.0), 1.0, np.zeros((10, 10), dtype=bool))
    problem = FlowProblem(grid, viscosity=0.1, inlets=(Inlet((0.0, 2.1), (0.0, 2.4), 1.0),),
                          outlets=(Outlet((10.0, 0.0), (10.0, 10.0)),))
    with pytest.raises(ConfigError, match="too coarse|refine the grid"):
        solve_flow(problem)


def test_closed_box_with_inlet_and_no_outlet_is_config_error():
    """Oracle: mass conservation (contract): inflow into a closed box has no steady solution."""
    grid = OccupancyGrid((0.0, 0.0), 1.0, np.zeros((8, 8), dtype=bool))
    problem = FlowProblem(grid, viscosity=0.1, inlets=(Inlet((0.0, 2.0), (0.0, 5.0), 1.0),))
    with pytest.raises(ConfigError, match="no outlet"):
        solve_flow(problem)


def test_cavity_reflected_across_the_diagonal():
    """Oracle: reflection symmetry (property) of the Navier–Stokes equations: the cavity whose right
    wall moves in +y is the top-lid cavity reflected across y = x, so u' = v^T and v' = u^T to
    round-off (this exercises the y-momentum assembly against the x-momentum one)."""
    n = 16
    top = _cavity(n)
    grid = OccupancyGrid((0.0, 0.0), 1.0 / n, np.zeros((n, n), dtype=bool))
    right = solve_flow(FlowProblem(grid, viscosity=1.0 / 100.0, scheme="central",
                                   moving_walls=(MovingWall((1.0, 0.0), (1.0, 1.0), 1.0),)))
    np.testing.assert_allclose(right.u, top.v.T, atol=1e-9)
    np.testing.assert_allclose(right.v, top.u.T, atol=1e-9)


def test_pressure_driven_channel_flow_rate():
    """Oracle: plane Poiseuille flow driven by two pressure outlets (kinematic pressures dp and
    0 at the ends of a channel of length L, height H): Q = dp H^3 / (12 nu L_p), within 1% on 20
    cells across (the half-cell wall treatment's O(h^2) error; observed 0.5%). An outlet's pressure
    sits at its ghost cell's centre, h/2 outside the opening, so L_p = L + h. The flow enters
    through the high-pressure opening: both outflow and backflow through an outlet are used."""
    ny, nx, h = 20, 20, 0.05
    H, L, nu, dp = ny * h, nx * h, 0.1, 0.12
    grid = OccupancyGrid((0.0, 0.0), h, np.zeros((ny, nx), dtype=bool))
    problem = FlowProblem(grid, viscosity=nu, scheme="central",
                          outlets=(Outlet((0.0, 0.0), (0.0, H), pressure=dp, name="high"),
                                   Outlet((L, 0.0), (L, H), pressure=0.0, name="low")))
    sol = solve_flow(problem)
    q_exact = dp * H**3 / (12 * nu * (L + h))
    q_in, q_out = sol.u[:, 0].sum() * h, sol.u[:, -1].sum() * h
    assert q_in == pytest.approx(q_out, rel=1e-10)
    assert q_in == pytest.approx(q_exact, rel=0.01)
    assert sol.divergence < 1e-8
