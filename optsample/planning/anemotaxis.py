"""Anemotaxis: move the formation against the wind, around walls (thesis Sec. 6.2, [14]).

Also the wall-avoiding step shared by the Problem 2 planners (:func:`free_segment`,
:func:`avoid_walls`): a commanded centre velocity is turned, in steps, towards the nearest direction
whose straight step stays in free space of the no-fly grid (walls inflated by the formation's
size, Sec. 6.2). A formation pushed into a wall therefore slides along it instead of entering it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.world.occupancy import OccupancyGrid

__all__ = ["AnemotaxisPlanner", "avoid_walls", "free_segment", "segment_cells", "check_free_start",
           "anemotaxis_mode"]


def segment_cells(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Every cell ``[i, j]`` the closed segment from ``a`` to ``b`` ((2,) m each) touches, edges and
    corners included: the closed cells of its bounding box that do not have all four corners
    strictly on one side of its line (the separating-axis test). (k, 2) int; cells may lie off
    the grid."""
    h = grid.spacing
    p = (np.asarray(a, dtype=float) - grid.origin) / h  # (x, y) in cell units
    q = (np.asarray(b, dtype=float) - grid.origin) / h
    # within round-off of a grid line is on it (so edge and corner contacts are not lost)
    p = np.where(np.abs(p - np.round(p)) < 1e-9, np.round(p), p)
    q = np.where(np.abs(q - np.round(q)) < 1e-9, np.round(q), q)
    lo = np.ceil(np.minimum(p, q)).astype(int) - 1  # closed cells [c, c + 1] meeting the box
    hi = np.floor(np.maximum(p, q)).astype(int)
    cx, cy = (g.ravel() for g in np.meshgrid(np.arange(lo[0], hi[0] + 1),
                                             np.arange(lo[1], hi[1] + 1), indexing="ij"))
    d = q - p
    # each corner's signed distance (cells) from the segment's line, within 1e-9 of it is on it
    dist = np.stack([d[0] * (cy + oy - p[1]) - d[1] * (cx + ox - p[0])
                     for ox in (0, 1) for oy in (0, 1)]) / max(float(np.hypot(*d)), 1e-300)
    touched = ~(np.all(dist > 1e-9, axis=0) | np.all(dist < -1e-9, axis=0))
    return np.column_stack([cy[touched], cx[touched]])  # (row i, col j)


def free_segment(no_fly: OccupancyGrid, a: np.ndarray, b: np.ndarray) -> bool:
    """True when the straight segment from ``a`` to ``b`` ((2,) m each) touches only free cells of
    ``no_fly`` (exact traversal, :func:`segment_cells`; off the grid counts as blocked)."""
    cells = segment_cells(no_fly, a, b)
    inside = no_fly.in_grid(cells)
    if not inside.all():
        return False
    return bool(not no_fly.blocked[cells[:, 0], cells[:, 1]].any())


def anemotaxis_mode(velocity: np.ndarray, info: dict) -> str:
    """The mode name of an anemotaxis step: "blocked" (upwind runs into a wall), "explore" (no
    wind felt yet), "anemotaxis", or "hold"."""
    if info.get("blocked"):
        return "blocked"
    if not np.any(np.asarray(velocity) != 0):
        return "hold"
    return "explore" if info.get("exploring") else "anemotaxis"


def check_free_start(no_fly: OccupancyGrid, walls: OccupancyGrid | None, start, name: str = "start"
                     ) -> np.ndarray:
    """Validate a mission start (2,) m: it must lie on the grid, outside the walls and outside the
    no-fly zone. Raises ConfigError naming the point and which test it failed."""
    s = np.asarray(start, dtype=float).reshape(-1)
    if s.shape != (2,) or not np.isfinite(s).all():
        raise ConfigError(f"{name} must be a finite (x, y) position in m, got {start!r}")
    x0, x1, y0, y1 = no_fly.extent
    if not (x0 <= s[0] < x1 and y0 <= s[1] < y1):
        raise ConfigError(f"{name} {s.tolist()} is outside the region [{x0}, {x1}] x [{y0}, {y1}] m")
    if walls is not None and not walls.is_free(s)[0]:
        raise ConfigError(f"{name} {s.tolist()} is inside a wall; expected a point in free space")
    if not no_fly.is_free(s)[0]:
        raise ConfigError(
            f"{name} {s.tolist()} is in the no-fly zone (within the formation's size of a wall);"
            " expected a point farther from the walls")
    return s


def avoid_walls(no_fly: OccupancyGrid, centre, velocity, Ts: float, *, lookahead_m: float = 0.0,
                turn_step_deg: float = 15.0, prefer_sign: float = 1.0) -> tuple[np.ndarray, float]:
    """The velocity closest in direction to ``velocity`` whose step keeps the centre in free space.

    Parameters
    ----------
    no_fly : grid of blocked cells (walls grown by the formation's size).
    centre : (2,) current virtual-centre position, m.
    velocity : (2,) desired velocity, m/s.
    Ts : sampling time: the step over which the velocity is held, s.
    lookahead_m : the checked segment is ``|v| Ts + lookahead_m`` long in the candidate direction
        (a margin so that the formation turns before it is flush against the no-fly edge).
    turn_step_deg : candidate directions are the desired one turned by +-k * this, k = 1, 2, ...
    prefer_sign : +1 or -1, which way to try first at each k (keeps a sliding formation from
        dithering between the two sides of an obstacle).

    Returns
    -------
    (velocity (2,) m/s, turn in degrees). The velocity has the desired speed; zero velocity (and
    turn NaN) when no direction is free. A centre that is already in a blocked cell is sent
    towards the nearest free cell centre.
    """
    c = np.asarray(centre, dtype=float)
    v = np.asarray(velocity, dtype=float)
    speed = float(np.hypot(*v))
    if speed == 0.0:
        return np.zeros(2), 0.0
    if not no_fly.is_free(c)[0]:
        target = no_fly.project_to_free(c)[0]
        d = target - c
        dist = float(np.hypot(*d))
        if dist == 0.0:
            return np.zeros(2), math.nan
        return d / dist * min(speed, dist / Ts), math.nan
    base = math.atan2(v[1], v[0])
    step = math.radians(turn_step_deg)
    n_turn = int(math.floor(math.pi / step + 1e-9))
    sign = 1.0 if prefer_sign >= 0 else -1.0
    turns = [0.0]
    for k in range(1, n_turn + 1):
        turns += [sign * k * step, -sign * k * step]
    # nothing free with the look-ahead: accept the shortest free step without it
    for reach in (speed * Ts + lookahead_m, speed * Ts):
        for turn in turns:
            u = np.array([math.cos(base + turn), math.sin(base + turn)])
            if free_segment(no_fly, c, c + u * reach):
                return u * speed, math.degrees(turn)
    return np.zeros(2), math.nan


@dataclass(eq=False)
class AnemotaxisPlanner:
    """Pure anemotaxis: the centre moves against the mean wind measured at the agents.

    ``v = -speed * w / |w|`` with ``w`` the mean of ``ctx.wind_at_agents``, turned by
    :func:`avoid_walls` where that would enter the no-fly zone. Below ``wind_floor`` (m/s, an
    anemometer's resolution) the wind's direction is not known: the last direction is kept; with
    none yet the formation runs straight in a direction drawn from ``rng`` (turned at walls) until
    it feels a wind, or holds when ``rng`` is None.

    Parameters
    ----------
    no_fly : OccupancyGrid, walls inflated by the formation's size (Sec. 6.2).
    speed : float, m/s.
    Ts : float, sampling time in s (the step the velocity is held for).
    wind_floor : float, m/s.
    lookahead_m : float, see :func:`avoid_walls`.
    turn_step_deg : float, see :func:`avoid_walls`.
    rng : numpy Generator or None, for the exploring run's direction.
    max_turn_deg : float. A wall may turn the step by at most this much away from upwind; a
        formation that would have to turn more (upwind runs into a wall, as at an inlet) holds
        (mode "blocked"): sliding along the wall would no longer take it upwind.
    """

    no_fly: OccupancyGrid
    speed: float
    Ts: float
    wind_floor: float = 1e-4
    lookahead_m: float = 1.0
    turn_step_deg: float = 15.0
    max_turn_deg: float = 75.0
    rng: np.random.Generator | None = None
    name: str = "anemotaxis"
    _last_dir: np.ndarray | None = field(default=None, init=False, repr=False)
    _run_dir: np.ndarray | None = field(default=None, init=False, repr=False)
    _sign: float = field(default=1.0, init=False, repr=False)

    def __post_init__(self) -> None:
        self.speed = _positive("anemotaxis.speed", self.speed)
        self.Ts = _positive("Ts", self.Ts)
        if not (math.isfinite(self.wind_floor) and self.wind_floor >= 0):
            raise ConfigError(f"anemotaxis.wind_floor must be >= 0, got {self.wind_floor!r}")
        if not (math.isfinite(self.lookahead_m) and self.lookahead_m >= 0):
            raise ConfigError(f"lookahead_m must be >= 0, got {self.lookahead_m!r}")
        self.turn_step_deg = _positive("turn_step_deg", self.turn_step_deg)
        self.max_turn_deg = _positive("anemotaxis.max_turn_deg", self.max_turn_deg)

    def reset(self) -> None:
        """Forget the last direction (called by ``mission`` at the start of every mission)."""
        self._last_dir = None
        self._run_dir = None
        self._sign = 1.0

    def upwind_velocity(self, centre, wind_at_agents) -> tuple[np.ndarray, dict]:
        """(velocity (2,) m/s, info) of one anemotaxis step from ``centre`` with the measured
        winds ``wind_at_agents`` (n, 2) m/s."""
        w = np.asarray(wind_at_agents, dtype=float).reshape(-1, 2).mean(axis=0)
        wn = float(np.hypot(*w))
        if wn > self.wind_floor:
            self._last_dir = -w / wn
        exploring = self._last_dir is None
        info = {"wind_speed": wn, "turn_deg": 0.0, "blocked": False, "exploring": False}
        if exploring:
            if self.rng is None:
                return np.zeros(2), info
            if self._run_dir is None:
                a = float(self.rng.uniform(0.0, 2.0 * math.pi))
                self._run_dir = np.array([math.cos(a), math.sin(a)])
        direction = self._run_dir if exploring else self._last_dir
        v, turn = avoid_walls(self.no_fly, centre, self.speed * direction, self.Ts,
                              lookahead_m=self.lookahead_m, turn_step_deg=self.turn_step_deg,
                              prefer_sign=self._sign)
        if math.isfinite(turn) and turn != 0.0:
            self._sign = math.copysign(1.0, turn)
        info["turn_deg"] = turn
        if exploring:  # an exploring run carries on along the wall-deflected direction
            sp = float(np.hypot(*v))
            if sp > 0:
                self._run_dir = v / sp
            return v, {**info, "exploring": True}
        blocked = not math.isfinite(turn) or abs(turn) > self.max_turn_deg + 1e-9
        if blocked and self.no_fly.is_free(np.asarray(centre, dtype=float))[0]:
            v = np.zeros(2)
        return v, {**info, "blocked": bool(blocked)}

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """One anemotaxis step (the :class:`~optsample.planning.protocol.Planner` protocol)."""
        v, info = self.upwind_velocity(ctx.centre, ctx.wind_at_agents)
        return PlanDecision(velocity=v, mode=anemotaxis_mode(v, info), target=None, info=info)
