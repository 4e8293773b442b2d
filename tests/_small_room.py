"""Shared by the adjoint and flow-STE tests: a small ventilated room and its flow."""

from __future__ import annotations

import numpy as np

from optsample.world.flow import FlowProblem, Inlet, Outlet, solve_flow
from optsample.world.occupancy import OccupancyGrid


def small_room():
    """``(grid, problem, flow)``: 16 x 8 cells of 0.5 m, a wall stub, inlets "contaminated"
    (left, 0.2 m/s) and "A" (floor, 0.1 m/s), an outlet on the right; hybrid scheme,
    viscosity 0.05 m^2/s."""
    ny, nx, h = 8, 16, 0.5
    blocked = np.zeros((ny, nx), bool)
    blocked[3:8, 7] = True
    grid = OccupancyGrid((0.0, 0.0), h, blocked)
    problem = FlowProblem(grid, viscosity=0.05, scheme="hybrid",
                          inlets=(Inlet((0.0, 1.0), (0.0, 3.0), 0.2, name="contaminated"),
                                  Inlet((1.0, 0.0), (2.5, 0.0), 0.1, name="A")),
                          outlets=(Outlet((8.0, 2.0), (8.0, 4.0)),))
    return grid, problem, solve_flow(problem)
