"""Benchmark section ``problem2``: the ventilated rooms' flow solve and transport, the lid-driven
cavity's flow solve by grid size, and A* against scipy's Dijkstra
(:mod:`optsample.bench.problem2_astar`); docs/performance.md.
"""

from __future__ import annotations

import numpy as np

from optsample.bench import median_time
from optsample.bench.problem2_astar import run as run_astar
from optsample.world.flow import FlowProblem, MovingWall, _System, solve_flow
from optsample.world.occupancy import OccupancyGrid
from optsample.world.rooms import flow_problem, room_defaults, room_geometry
from optsample.world.transport import inlet_inflow, transport

__all__ = ["run", "run_astar"]


def _room(n: int, quick: bool, repeat: int) -> dict:
    cfg = room_defaults(n)
    _, grid = room_geometry(cfg)
    problem = flow_problem(cfg, grid)
    holder = {}

    def flow():
        holder["flow"] = solve_flow(problem)

    t_flow, _ = median_time(flow, repeat=repeat, warmup=0)
    sol = holder["flow"]
    release = {str(i["name"]): float(i["concentration"]) for i in cfg["inlets"]}
    iu, iv = inlet_inflow(problem, release)
    t_end = 600.0 if quick else float(cfg["t_end"])
    times = np.arange(0.0, t_end + 1e-9, float(cfg["snapshot_dt"]))

    def plume():
        holder["plume"] = transport(grid, sol.u, sol.v, float(cfg["diffusivity"]), times,
                                    inflow_u=iu, inflow_v=iv, limiter=str(cfg["limiter"]))

    t_tr, _ = median_time(plume, repeat=repeat, warmup=0)
    res = holder["plume"]
    ny, nx = grid.shape
    n_unknowns = int(_System(problem).n)  # velocities, pressures and gauges of the coupled solve
    return {
        f"room{n}_grid": f"{ny}x{nx} cells of {grid.spacing:g} m",
        f"room{n}_flow_s": t_flow,
        f"room{n}_flow_unknowns": n_unknowns,
        f"room{n}_picard_iterations": int(sol.n_iter),
        f"room{n}_divergence_rel": float(sol.divergence),
        f"room{n}_transport_s": t_tr,
        f"room{n}_transport_t_end_s": t_end,
        f"room{n}_transport_steps": int(res.n_steps),
        f"room{n}_transport_dt_s": float(res.dt),
    }


def _cavity(n: int, repeat: int) -> dict:
    grid = OccupancyGrid((0.0, 0.0), 1.0 / n, np.zeros((n, n), dtype=bool))
    problem = FlowProblem(grid, viscosity=0.01,
                          moving_walls=(MovingWall((0.0, 1.0), (1.0, 1.0), 1.0),))
    t, _ = median_time(lambda: solve_flow(problem), repeat=repeat, warmup=0)
    return {f"cavity_flow_s_n{n}": t}


def run(quick: bool = False) -> dict:
    """``optsample bench --section problem2``: the rooms' flow and transport, the cavity, and A*."""
    repeat = 1 if quick else 3
    out: dict = {}
    for n in (1, 2):
        out.update(_room(n, quick, repeat))
    for n in ((16, 32) if quick else (16, 32, 64)):
        out.update(_cavity(n, repeat))
    out.update(run_astar(quick))
    return out
