"""The two ventilated rooms of the thesis's Problem 2 (Sec. 6.2, Figs. 6.3/7.5 and 7.6).

A room is plain data, a dict that a study's YAML sets: :func:`room_defaults` gives the full
configuration of room 1 or 2, :func:`validate_room` checks it, :func:`room_field` computes (once,
cached on disk by :mod:`optsample.world.cache`) its :class:`~optsample.world.room_field.RoomField`,
and :func:`build_room` accepts a study's short form (``preset``, ``quick``). The room schema, the
short form and the reasons for each default value are in docs/world.md ("The rooms").
"""

from __future__ import annotations

import copy
import functools
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError
from optsample.world.cache import load_or_compute, source_version
from optsample.world.flow import SCHEMES, FlowProblem, Inlet, Outlet, boundary_segment, solve_flow
from optsample.world.occupancy import OccupancyGrid
from optsample.world.region import Region, rectangle_polygon
from optsample.world.room_field import RoomField
from optsample.world.transport import LIMITERS, inlet_inflow, transport

__all__ = ["room_defaults", "validate_room", "room_geometry", "flow_problem", "compute_room",
           "room_field", "resolve_room", "build_room", "BuiltRoom", "NUMERICS_MODULES", "cache_version",
           "QUICK_T_END"]

#: ``t_end`` (s) of a room in its ``quick`` form.
QUICK_T_END = 900.0

#: The modules whose source the cache key hashes (:func:`cache_version`); a test checks that every
#: optsample module they import is listed.
NUMERICS_MODULES = ("optsample.world.rooms", "optsample.world.flow", "optsample.world.transport",
                    "optsample.world.occupancy", "optsample.world.region")


@functools.cache
def cache_version() -> str:
    """``"room-"`` and :func:`~optsample.world.cache.source_version` of :data:`NUMERICS_MODULES`
    (computed once per process): the numerics' version in a room's cache key."""
    return "room-" + source_version(NUMERICS_MODULES)

#: Room 1's configuration; the reason for each value is in docs/world.md ("Room 1").
_ROOM1 = {
    "name": "room1",
    "width": 160.0,   # m
    "height": 160.0,  # m
    "spacing": 4.0,   # m: a 40 x 40 grid, walls 2 cells thick, openings 4 cells wide
    "walls": [
        [52.0, 0.0, 60.0, 104.0],    # first wall, from the floor; 56 m gap above it
        [100.0, 56.0, 108.0, 160.0],  # second wall, from the ceiling; 56 m gap below it
    ],
    "inlets": [
        {"name": "contaminated", "p0": [0.0, 120.0], "p1": [0.0, 136.0], "speed": 0.5,
         "concentration": 1.0},  # release concentration: the unit of the field
    ],
    "outlets": [
        {"name": "outlet", "p0": [160.0, 8.0], "p1": [160.0, 24.0], "pressure": 0.0},
    ],
    "viscosity": 0.5,        # m^2/s, eddy viscosity ~ 0.005 U L
    "diffusivity": 0.5,      # m^2/s, turbulent Schmidt number ~ 1
    "scheme": "hybrid",
    "limiter": "van_leer",
    "t_end": 3600.0,         # s; the mean residence time is about 2800 s
    "snapshot_dt": 30.0,     # s
}


def room_defaults(n: int) -> dict:
    """The full configuration of room ``n`` (1 or 2) as plain data: a new dict each call."""
    if n not in (1, 2):
        raise ConfigError(f"room must be 1 or 2, got {n!r}")
    cfg = copy.deepcopy(_ROOM1)
    if n == 2:
        cfg["name"] = "room2"
        # clean inlet A, twice as fast, and outlet B in the left bay (docs/world.md, "Room 2")
        cfg["inlets"].append({"name": "A", "p0": [0.0, 96.0], "p1": [0.0, 112.0], "speed": 1.0,
                              "concentration": 0.0})
        cfg["outlets"].append({"name": "B", "p0": [12.0, 0.0], "p1": [28.0, 0.0], "pressure": 0.0})
    return cfg


_KEYS = {
    "name": str, "width": float, "height": float, "spacing": float, "walls": list, "inlets": list,
    "outlets": list, "viscosity": float, "diffusivity": float, "scheme": str, "limiter": str,
    "t_end": float, "snapshot_dt": float,
}


def _num(cfg, key, where, *, positive=True, allow_zero=False) -> float:
    x = cfg[key]
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{where}.{key} must be a number, got {x!r}")
    x = float(x)
    if not np.isfinite(x) or (positive and (x < 0 or (x == 0 and not allow_zero))):
        op = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{where}.{key} must be {op}, got {x:g}")
    return x


def _point(p, where) -> tuple[float, float]:
    if not isinstance(p, (list, tuple, np.ndarray)) or len(p) != 2:
        raise ConfigError(f"{where} must be an [x, y] pair in m, got {p!r}")
    return float(p[0]), float(p[1])


def _check_keys(item, keys, where: str, kind: str) -> None:
    """ConfigError unless ``item`` is a mapping with exactly the keys ``keys`` (of a ``kind``)."""
    if not isinstance(item, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {type(item).__name__}")
    for key in item:
        if key not in keys:
            raise ConfigError(f"{where}.{key} is not {kind} key; expected one of {sorted(keys)}")
    for key in keys:
        if key not in item:
            raise ConfigError(f"{where}.{key} is missing")


def validate_room(cfg: Mapping, where: str = "room") -> None:
    """Check a room configuration; raise ConfigError naming the first bad field (geometry that
    only the grid can judge is checked when the room is built: docs/world.md)."""
    _check_keys(cfg, _KEYS, where, "a room")
    for key in ("width", "height", "spacing", "viscosity", "t_end", "snapshot_dt"):
        _num(cfg, key, where)
    _num(cfg, "diffusivity", where, allow_zero=True)
    if cfg["scheme"] not in SCHEMES:
        raise ConfigError(f"{where}.scheme must be one of {SCHEMES}, got {cfg['scheme']!r}")
    if cfg["limiter"] not in LIMITERS:
        raise ConfigError(f"{where}.limiter must be one of {LIMITERS}, got {cfg['limiter']!r}")
    for k, w in enumerate(cfg["walls"]):
        if not isinstance(w, (list, tuple)) or len(w) != 4:
            raise ConfigError(f"{where}.walls[{k}] must be [x_min, y_min, x_max, y_max], got {w!r}")
        if not (float(w[2]) > float(w[0]) and float(w[3]) > float(w[1])):
            raise ConfigError(f"{where}.walls[{k}] must have x_max > x_min and y_max > y_min,"
                              f" got {list(w)}")
    if not cfg["inlets"]:
        raise ConfigError(f"{where}.inlets must list at least one inlet")
    if not cfg["outlets"]:
        raise ConfigError(f"{where}.outlets must list at least one outlet (a closed room with an"
                          " inlet has no steady flow)")
    names = []
    for group, keys in (("inlets", ("name", "p0", "p1", "speed", "concentration")),
                        ("outlets", ("name", "p0", "p1", "pressure"))):
        for k, item in enumerate(cfg[group]):
            w = f"{where}.{group}[{k}]"
            _check_keys(item, keys, w, "an inlet" if group == "inlets" else "an outlet")
            _point(item["p0"], f"{w}.p0")
            _point(item["p1"], f"{w}.p1")
            if group == "inlets":
                _num(item, "speed", w)
                _num(item, "concentration", w, allow_zero=True)
            else:
                _num(item, "pressure", w, positive=False)
            names.append(str(item["name"]))
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: inlet and outlet names must be distinct, got {names}")
    if not any(float(i["concentration"]) > 0 for i in cfg["inlets"]):
        raise ConfigError(f"{where}.inlets: expected one inlet with concentration > 0 (the source)")
    if float(cfg["snapshot_dt"]) > float(cfg["t_end"]):
        raise ConfigError(f"{where}.snapshot_dt must be <= t_end ({cfg['t_end']}), got"
                          f" {cfg['snapshot_dt']}")


def room_geometry(cfg: Mapping):
    """The room's Region and its occupancy grid at ``cfg["spacing"]`` (ConfigError if the grid
    is too coarse for a wall or an opening between walls)."""
    region = Region.rectangle(float(cfg["width"]), float(cfg["height"]),
                              walls=[rectangle_polygon(*map(float, w)) for w in cfg["walls"]])
    grid = region.rasterise(float(cfg["spacing"]), check_openings=True)
    return region, grid


def flow_problem(cfg: Mapping, grid) -> FlowProblem:
    """The :class:`FlowProblem` of a room. Each opening must span at least 2 free cells: a
    one-cell opening has no interior velocity profile (a grid too coarse to resolve it)."""
    inlets = tuple(Inlet(_point(i["p0"], "p0"), _point(i["p1"], "p1"), float(i["speed"]),
                         str(i["name"])) for i in cfg["inlets"])
    outlets = tuple(Outlet(_point(o["p0"], "p0"), _point(o["p1"], "p1"), float(o["pressure"]),
                           str(o["name"])) for o in cfg["outlets"])
    return FlowProblem(grid, float(cfg["viscosity"]), inlets, outlets, scheme=str(cfg["scheme"]),
                       min_opening_cells=2)


def _segment_centre(item) -> np.ndarray:
    return 0.5 * (np.asarray(item["p0"], dtype=float) + np.asarray(item["p1"], dtype=float))


def compute_room(cfg: Mapping) -> dict[str, np.ndarray]:
    """Solve the room's flow and plume; returns the arrays the cache stores.

    Keys: ``times`` (nt,), ``c`` (nt, ny, nx), ``u`` (ny, nx+1), ``v`` (ny+1, nx) face
    velocities, ``velocity`` (ny, nx, 2), and timing / diagnostics scalars.
    """
    validate_room(cfg)
    _, grid = room_geometry(cfg)
    problem = flow_problem(cfg, grid)
    t0 = time.perf_counter()
    flow = solve_flow(problem)
    t1 = time.perf_counter()
    release = {str(i["name"]): float(i["concentration"]) for i in cfg["inlets"]}
    iu, iv = inlet_inflow(problem, release)
    t_end, dts = float(cfg["t_end"]), float(cfg["snapshot_dt"])
    times = np.arange(0.0, t_end + 0.5 * dts, dts)
    times = times[times <= t_end + 1e-9]
    if times[-1] < t_end:
        times = np.r_[times, t_end]
    res = transport(grid, flow.u, flow.v, float(cfg["diffusivity"]), times, inflow_u=iu,
                    inflow_v=iv, limiter=str(cfg["limiter"]))
    t2 = time.perf_counter()
    return {
        "times": times, "c": res.c.astype(np.float32), "u": flow.u, "v": flow.v,
        "velocity": flow.cell_velocity(), "flow_seconds": np.array(t1 - t0),
        "transport_seconds": np.array(t2 - t1), "picard_iterations": np.array(flow.n_iter),
        "divergence": np.array(flow.divergence), "dt": np.array(res.dt),
        "n_steps": np.array(res.n_steps),
    }


def room_field(cfg: Mapping, *, cache_dir=None, use_cache: bool = True) -> RoomField:
    """The :class:`RoomField` of a room configuration, computed once and cached on disk.

    Parameters
    ----------
    cfg : mapping
        A room configuration (docs/world.md, :func:`room_defaults`).
    cache_dir : path, optional
        Cache folder (default :func:`optsample.jitcache.user_cache_dir`).
    use_cache : bool
        False recomputes without touching the cache.
    """
    validate_room(cfg)
    region, grid = room_geometry(cfg)
    # check the openings against the grid before any (cached) computation
    for group in ("inlets", "outlets"):
        for k, item in enumerate(cfg[group]):
            boundary_segment(grid, _point(item["p0"], "p0"), _point(item["p1"], "p1"),
                             f"room.{group}[{k}]", min_cells=2)
    arrays, hit = load_or_compute("room", dict(cfg), lambda: compute_room(cfg),
                                  version=cache_version(), directory=cache_dir, use_cache=use_cache)
    info = {k: float(arrays[k]) for k in ("flow_seconds", "transport_seconds", "picard_iterations",
                                          "divergence", "dt", "n_steps")}
    info["cache_hit"] = bool(hit)
    return RoomField(
        region=region, occupancy=grid, times=arrays["times"], c=arrays["c"].astype(float),
        velocity=arrays["velocity"],
        inlets={str(i["name"]): _segment_centre(i) for i in cfg["inlets"]},
        outlets={str(o["name"]): _segment_centre(o) for o in cfg["outlets"]},
        release={str(i["name"]): float(i["concentration"]) for i in cfg["inlets"]},
        info=info,
    )


def resolve_room(cfg: Mapping, where: str = "room") -> dict:
    """The full room configuration of a study's ``room`` section.

    ``preset`` (1 or 2) starts from :func:`room_defaults`, the other keys override it; without
    ``preset`` every room key must be given. ``quick: true`` caps ``t_end`` at
    :data:`QUICK_T_END`. The result passes :func:`validate_room` (ConfigError otherwise).
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {type(cfg).__name__}")
    cfg = copy.deepcopy(dict(cfg))
    quick = cfg.pop("quick", False)
    if not isinstance(quick, bool):
        raise ConfigError(f"{where}.quick must be true or false, got {quick!r}")
    if "preset" in cfg:
        preset = cfg.pop("preset")
        if isinstance(preset, bool) or preset not in (1, 2):
            raise ConfigError(f"{where}.preset must be 1 or 2, got {preset!r}")
        cfg = room_defaults(int(preset)) | cfg  # validate_room names an unknown key
    elif not cfg:
        raise ConfigError(f"{where} must set preset (1 or 2) or every room key"
                          f" {sorted(_KEYS)}, got an empty section")
    validate_room(cfg, where)
    if quick:
        cfg["t_end"] = min(float(cfg["t_end"]), QUICK_T_END)
        cfg["snapshot_dt"] = min(float(cfg["snapshot_dt"]), cfg["t_end"])
    return cfg


@dataclass(frozen=True, eq=False)
class BuiltRoom:
    """A room ready for missions.

    Attributes
    ----------
    field : RoomField
        The truth the agents sample (Field protocol; ``maximum(t)``, ``inlets``, ``outlets``).
    walls : OccupancyGrid
        The walls on the flow grid (``field.occupancy``); inflate it for no-fly zones.
    config : dict
        The resolved full room configuration (what the cache key hashes).
    """

    field: RoomField
    walls: OccupancyGrid
    config: dict


def build_room(cfg: Mapping, *, cache_dir=None, use_cache: bool = True) -> BuiltRoom:
    """The room of a study's ``room`` section (see :func:`resolve_room`), flow and plume cached."""
    full = resolve_room(cfg)
    field = room_field(full, cache_dir=cache_dir, use_cache=use_cache)
    return BuiltRoom(field=field, walls=field.occupancy, config=full)
