"""Advection–diffusion transport (optsample.world.transport) against analytic and exact oracles."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.world.flow import FlowProblem, Inlet, MovingWall, Outlet, solve_flow
from optsample.world.occupancy import OccupancyGrid
from optsample.world.transport import inlet_inflow, transport

K, WIND, T_SHIFT, X0 = 0.5, (1.0, 0.5), 10.0, (12.0, 12.0)
WIDTH, HEIGHT, T_END = 50.0, 40.0, 10.0


def _puff(X, Y, t):
    """Analytic 2-D Gaussian puff of unit mass released at X0 at t = -T_SHIFT in the uniform wind
    WIND: c = exp(-|x - X0 - V t|^2 / (4 K s)) / (4 pi K s), s = t + T_SHIFT (the free-space
    Green's function of dc/dt + V . grad c = K lap c)."""
    s = t + T_SHIFT
    r2 = (X - X0[0] - WIND[0] * t) ** 2 + (Y - X0[1] - WIND[1] * t) ** 2
    return np.exp(-r2 / (4 * K * s)) / (4 * np.pi * K * s)


def _puff_error(h: float, limiter: str) -> float:
    nx, ny = int(WIDTH / h), int(HEIGHT / h)
    grid = OccupancyGrid((0.0, 0.0), h, np.zeros((ny, nx), dtype=bool))
    xc, yc = grid.cell_centres()
    X, Y = np.meshgrid(xc, yc)
    u = np.full((ny, nx + 1), WIND[0])
    v = np.full((ny + 1, nx), WIND[1])
    res = transport(grid, u, v, K, [T_END], c0=_puff(X, Y, 0.0), limiter=limiter)
    exact = _puff(X, Y, T_END)
    return float(np.sqrt(np.sum((res.c[-1] - exact) ** 2) / np.sum(exact**2)))


def test_gaussian_puff_in_uniform_wind_within_two_percent():
    """Oracle: the analytic 2-D Gaussian puff (_puff) in an open 50 m x 40 m box, uniform wind
    (1, 0.5) m/s, K = 0.5 m^2/s, 10 s of transport. Grid h = 1 m (initial sigma = 3.2 cells),
    van Leer TVD: relative L2 error <= 2% (observed 1.67%)."""
    err = _puff_error(1.0, "van_leer")
    assert err <= 0.02, f"relative L2 error {err:.4f}"


@pytest.mark.parametrize("limiter, low, high", [("van_leer", 1.8, 2.6), ("upwind", 0.6, 1.2)])
def test_gaussian_puff_observed_order(limiter, low, high):
    """Oracle: the observed order of convergence p = log2(e(h) / e(h/2)) against the analytic
    puff on h = 2, 1, 0.5 m. TVD (van Leer) is second order in smooth flow (observed 2.28, 2.20),
    upwind first order (observed 0.70, 0.82, approaching 1 from below)."""
    e = [_puff_error(h, limiter) for h in (2.0, 1.0, 0.5)]
    p = np.log2(np.array(e[:-1]) / np.array(e[1:]))
    assert e[0] > e[1] > e[2]
    assert low <= p[-1] <= high, f"observed orders {p}"


@functools.cache
def _closed_box_flow():
    """Lid-driven flow in a closed 20 m box with a solid block: no opening anywhere (solved once
    for the three limiters)."""
    n, h = 20, 1.0
    blocked = np.zeros((n, n), dtype=bool)
    blocked[6:10, 8:14] = True
    grid = OccupancyGrid((0.0, 0.0), h, blocked)
    problem = FlowProblem(grid, viscosity=0.2, scheme="hybrid",
                          moving_walls=(MovingWall((0.0, n * h), (n * h, n * h), 1.0),))
    return grid, solve_flow(problem)


@pytest.mark.parametrize("limiter", ["upwind", "minmod", "van_leer"])
def test_mass_is_conserved_in_a_closed_box(limiter):
    """Oracle: conservation (property). In a closed box no flux leaves, so the total mass stays
    at its initial value to round-off (1e-12 relative) over 200 s; TVD/upwind schemes with
    cfl <= 0.5 create no new extrema (discrete maximum principle: 0 <= c <= max c0)."""
    grid, flow = _closed_box_flow()
    xc, yc = grid.cell_centres()
    X, Y = np.meshgrid(xc, yc)
    c0 = np.exp(-((X - 5.0) ** 2 + (Y - 14.0) ** 2) / 4.0)
    res = transport(grid, flow.u, flow.v, 0.05, np.linspace(0.0, 200.0, 5), c0=c0,
                    limiter=limiter)
    m0 = float(c0[grid.free].sum())
    assert np.max(np.abs(res.mass - m0)) <= 1e-12 * m0
    assert res.c.min() >= -1e-12
    assert res.c.max() <= c0[grid.free].max() * (1 + 1e-12)
    assert np.all(res.c[:, grid.blocked] == 0)
    # the flow moved the blob (it is not a trivial no-op)
    assert np.abs(res.c[-1] - res.c[0]).max() > 0.1


def test_constant_release_fills_channel_with_inlet_concentration():
    """Oracle: the exact steady state. With one inlet releasing c_in and a divergence-free flow,
    c = c_in everywhere solves the steady equation; the transient stays within [0, c_in]
    (maximum principle) and reaches it; the mass never decreases while filling and ends at
    c_in times the channel's area."""
    ny, nx, h = 6, 30, 1.0
    grid = OccupancyGrid((0.0, 0.0), h, np.zeros((ny, nx), dtype=bool))
    problem = FlowProblem(grid, viscosity=0.5, scheme="hybrid",
                          inlets=(Inlet((0.0, 1.0), (0.0, 5.0), 1.0, name="contaminated"),),
                          outlets=(Outlet((30.0, 0.0), (30.0, 6.0)),))
    flow = solve_flow(problem)
    iu, iv = inlet_inflow(problem, {"contaminated": 2.0})
    assert iu[:, 0].tolist() == [0, 2, 2, 2, 2, 0] and not iv.any()
    res = transport(grid, flow.u, flow.v, 0.1, np.linspace(0.0, 300.0, 7), inflow_u=iu,
                    inflow_v=iv)
    assert res.c.min() >= -1e-12 and res.c.max() <= 2.0 * (1 + 1e-12)
    assert np.all(np.diff(res.mass) >= -1e-9 * res.mass[-1]) and res.mass[1] > 0
    assert np.abs(res.c[-1] - 2.0).max() < 1e-6
    assert abs(res.mass[-1] - 2.0 * ny * nx * h * h) < 1e-6


def test_bad_input_is_config_error():
    """Oracle: the contract (bad input raises ConfigError naming the field)."""
    grid = OccupancyGrid((0.0, 0.0), 1.0, np.zeros((4, 5), dtype=bool))
    u, v = np.zeros((4, 6)), np.zeros((5, 5))
    with pytest.raises(ConfigError, match="limiter"):
        transport(grid, u, v, 0.1, [1.0], limiter="superbee")
    with pytest.raises(ConfigError, match="diffusivity"):
        transport(grid, u, v, -0.1, [1.0])
    with pytest.raises(ConfigError, match="shapes"):
        transport(grid, u[:, :-1], v, 0.1, [1.0])
    with pytest.raises(ConfigError, match="times"):
        transport(grid, u, v, 0.1, [2.0, 1.0])
