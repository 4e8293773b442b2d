"""The canonical inlet jet of the Chapter 8 surrogate's training set, computed and cached.

An inlet of width ``d`` and speed ``V`` in a closed box scaled with ``d`` (``BOX_LENGTH``,
``BOX_HALF_WIDTH``, ``OUTLET_WIDTH``, ``CELLS_PER_D``), sampled at ``t = TAU d / V``, so the field
in units of ``d`` depends only on ``V d / nu``, ``nu / D`` and ``t V / d`` (eq. (8.8) plus the
time). Cached like the rooms (:mod:`optsample.world.cache`), keyed by the configuration and
:func:`cache_version`. Why a stated time, not the steady state: docs/world.md, docs/surrogate.md.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np

from optsample.world.cache import load_or_compute, source_version
from optsample.world.flow import FlowProblem, Inlet, Outlet, solve_flow
from optsample.world.region import Region
from optsample.world.transport import inlet_inflow, transport

__all__ = ["BOX_LENGTH", "BOX_HALF_WIDTH", "OUTLET_WIDTH", "CELLS_PER_D", "TAU", "NUMERICS_MODULES",
           "cache_version", "jet_config", "compute_jet", "jet_field", "JetRun"]

#: Box length along the jet, in inlet widths.
BOX_LENGTH = 20.0
#: Half the box's width across the jet, in inlet widths.
BOX_HALF_WIDTH = 8.0
#: Width of the outlet in the middle of the far wall, in inlet widths.
OUTLET_WIDTH = 4.0
#: Flow cells across the inlet (the rooms' 16 m inlets on 4 m cells have 4).
CELLS_PER_D = 4
#: Stated dimensionless time ``t V / d`` of the training field.
TAU = 25.0
#: The modules whose source the cache key hashes (:func:`cache_version`); a test checks that every
#: optsample module they import is listed.
NUMERICS_MODULES = ("optsample.world.jet", "optsample.world.flow", "optsample.world.transport",
                    "optsample.world.occupancy", "optsample.world.region")


@functools.cache
def cache_version() -> str:
    """``"jet-"`` and :func:`~optsample.world.cache.source_version` of :data:`NUMERICS_MODULES`
    (computed once per process): the numerics' version in a jet's cache key."""
    return "jet-" + source_version(NUMERICS_MODULES)


def jet_config(speed: float, width: float, diffusivity: float, viscosity: float, *,
               cells_per_d: int = CELLS_PER_D, tau: float = TAU, box_length: float = BOX_LENGTH,
               box_half_width: float = BOX_HALF_WIDTH) -> dict:
    """The plain-data configuration of one canonical jet (what its cache key hashes).

    Parameters
    ----------
    speed : float, m/s, the inlet speed ``V``.  width : float, m, the inlet width ``d``.
    diffusivity : float, m^2/s, isotropic ``D``.  viscosity : float, m^2/s, kinematic ``nu``.
    cells_per_d : int, flow cells across the inlet (>= 2).
    tau : float, the stated dimensionless time ``t V / d`` of the field.
    box_length, box_half_width : float
        The box in inlet widths (smaller boxes make the quick training sets of the tests).
    """
    return {"speed": float(speed), "width": float(width), "diffusivity": float(diffusivity),
            "viscosity": float(viscosity), "cells_per_d": int(cells_per_d), "tau": float(tau),
            "box_length": float(box_length), "box_half_width": float(box_half_width),
            "outlet_width": OUTLET_WIDTH, "scheme": "hybrid", "limiter": "van_leer"}


def _problem(cfg) -> FlowProblem:
    d = cfg["width"]
    h = d / cfg["cells_per_d"]
    length, half = cfg["box_length"] * d, cfg["box_half_width"] * d
    grid = Region.rectangle(length, 2 * half, origin=(0.0, -half)).rasterise(h, check_openings=False)
    inlet = Inlet((0.0, -0.5 * d), (0.0, 0.5 * d), cfg["speed"], "jet")
    w = 0.5 * cfg["outlet_width"] * d
    outlet = Outlet((length, -w), (length, w), 0.0, "outlet")
    return FlowProblem(grid, cfg["viscosity"], (inlet,), (outlet,), scheme=cfg["scheme"],
                       min_opening_cells=2)


def compute_jet(cfg, *, cache_dir=None, use_cache: bool = True) -> dict[str, np.ndarray]:
    """Solve one canonical jet's flow and plume; the arrays the cache stores.

    Keys: ``c`` (ny, nx) the concentration (release concentration 1) at ``t = tau d / V``,
    ``x``, ``y`` (nx,), (ny,) cell-centre coordinates in m (inlet centre at the origin, jet along +x),
    ``velocity`` (ny, nx, 2) m/s, and timing scalars.
    """
    problem = _problem(cfg)
    t0 = time.perf_counter()
    # the flow does not depend on the diffusivity: the runs of one (V, d) share one cached flow
    flow_cfg = {k: v for k, v in cfg.items() if k not in ("diffusivity", "tau", "limiter")}
    arrays, _ = load_or_compute("jetflow", flow_cfg, lambda: _flow_arrays(problem),
                                version=cache_version(), directory=cache_dir,
                                use_cache=use_cache)
    t1 = time.perf_counter()
    iu, iv = inlet_inflow(problem, {"jet": 1.0})
    t_out = cfg["tau"] * cfg["width"] / cfg["speed"]
    res = transport(problem.grid, arrays["u"], arrays["v"], cfg["diffusivity"], [t_out], inflow_u=iu,
                    inflow_v=iv, limiter=cfg["limiter"])
    t2 = time.perf_counter()
    x, y = problem.grid.cell_centres()
    return {"c": res.c[-1], "x": x, "y": y, "velocity": arrays["velocity"], "flow_seconds": np.array(t1 - t0),
            "transport_seconds": np.array(t2 - t1), "picard_iterations": arrays["picard_iterations"]}


def _flow_arrays(problem: FlowProblem) -> dict[str, np.ndarray]:
    flow = solve_flow(problem)
    return {"u": flow.u, "v": flow.v, "velocity": flow.cell_velocity(),
            "picard_iterations": np.array(flow.n_iter)}


@dataclass(frozen=True, eq=False)
class JetRun:
    """One computed canonical jet.

    Attributes
    ----------
    config : dict
        :func:`jet_config`.
    c : (ny, nx) array
        Concentration (release concentration 1) at the stated time.
    x, y : (nx,), (ny,) arrays
        Cell centres, m, inlet centre at the origin, jet along +x.
    velocity : (ny, nx, 2) array
        Cell-centre velocity, m/s.
    info : dict
        ``flow_seconds``, ``transport_seconds``, ``picard_iterations``, ``cache_hit``.
    """

    config: dict
    c: np.ndarray
    x: np.ndarray
    y: np.ndarray
    velocity: np.ndarray
    info: dict


def jet_field(cfg, *, cache_dir=None, use_cache: bool = True) -> JetRun:
    """The canonical jet of ``cfg`` (:func:`jet_config`), computed once and cached on disk."""
    arrays, hit = load_or_compute("jet", dict(cfg), lambda: compute_jet(cfg, cache_dir=cache_dir,
                                                                  use_cache=use_cache),
                                  version=cache_version(), directory=cache_dir,
                                  use_cache=use_cache)
    info = {k: float(arrays[k]) for k in ("flow_seconds", "transport_seconds", "picard_iterations")}
    info["cache_hit"] = bool(hit)
    return JetRun(config=dict(cfg), c=np.asarray(arrays["c"], dtype=float), x=arrays["x"],
                  y=arrays["y"], velocity=arrays["velocity"], info=info)
