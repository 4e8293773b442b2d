"""Source seeking in a walled room: A* to the estimated source, switching to anemotaxis
(thesis Sec. 6.2, Fig. 6.2).

After each fit the target is the estimated source position ``(x0, y0)`` moved into free space of
the no-fly grid (the walls inflated by the formation's size), within the piece of free space the
formation is in; :func:`~optsample.planning.astar.astar` plans a path to it; the virtual centre
follows the low-pass reference (6.9)-(6.11) through the path's corners. With switching on, an
estimate is trusted only while ``J = log det FIM >= J_min`` (6.4, in scaled parameters, as the
mission computes it); otherwise the formation moves upwind (anemotaxis) around walls.

Two details the thesis leaves open, chosen here:

* The reference's speed is bounded: the path's pieces are cut to at most
  ``speed * tau - advance_radius`` m, so the filtered step (6.10) never asks for more than ``speed``
  (its initial slope is ``|p1 - p0| / tau``, (6.11)). The centre then follows the reference exactly
  (``v = (q_d(t + Ts) - chi) / Ts``) and stays on the path's straight pieces, which A* keeps in free
  cells; the advance rule cuts each corner by at most ``advance_radius``.
* A new reference starts at each accepted fit (a new target), and when switching back from
  anemotaxis, always from the centre's current position, so the reference is continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.planning.anemotaxis import (
    AnemotaxisPlanner,
    anemotaxis_mode,
    avoid_walls,
)
from optsample.planning.astar import astar_world
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.planning.reference import LowPassReference
from optsample.world.occupancy import OccupancyGrid

__all__ = ["SourceSeeker", "FreeSpace", "densify"]


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """The no-fly grid's free space split into its 4-connected pieces (the pieces A* can join:
    it never cuts a corner, so a diagonal step always has a 4-connected detour).

    Parameters
    ----------
    no_fly : OccupancyGrid.
    """

    no_fly: OccupancyGrid
    labels: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        labels, _ = ndimage.label(self.no_fly.free)
        labels.setflags(write=False)
        object.__setattr__(self, "labels", labels)

    def label_at(self, xy) -> int:
        """Piece containing the point (2,) m (0 when blocked or off the grid)."""
        cell = self.no_fly.world_to_cell(np.asarray(xy, dtype=float))[0]
        if not self.no_fly.in_grid(cell)[0]:
            return 0
        return int(self.labels[cell[0], cell[1]])

    def nearest_cell_in_piece(self, xy, label: int) -> np.ndarray:
        """The cell ``[i, j]`` of piece ``label`` whose centre is nearest the point (2,) m
        (Euclidean distance transform in cells)."""
        if label <= 0:
            raise ConfigError(f"label must be a free piece >= 1, got {label}")
        cell = self.no_fly.world_to_cell(np.asarray(xy, dtype=float))[0]
        ny, nx = self.no_fly.shape
        i, j = min(max(int(cell[0]), 0), ny - 1), min(max(int(cell[1]), 0), nx - 1)
        outside = self.labels != label
        if not outside[i, j]:
            return np.array([i, j])
        _, idx = ndimage.distance_transform_edt(outside, return_indices=True)
        return np.array([int(idx[0][i, j]), int(idx[1][i, j])])

    def project(self, xy, towards) -> np.ndarray:
        """``xy`` (2,) m moved into the free piece containing ``towards`` (2,) m: unchanged when it
        is already in that piece, else the centre of that piece's nearest cell."""
        lab = self.label_at(towards)
        if lab == 0:
            lab = self.label_at(self.no_fly.project_to_free(np.asarray(towards, float))[0])
        p = np.asarray(xy, dtype=float)
        if np.isfinite(p).all() and self.label_at(p) == lab:
            return p.copy()
        if not np.isfinite(p).all():
            p = np.asarray(towards, dtype=float)
        return self.no_fly.cell_to_world(self.nearest_cell_in_piece(p, lab))[0]


def densify(waypoints: np.ndarray, max_piece: float) -> np.ndarray:
    """Waypoints (m, 2) with points inserted so that no piece is longer than ``max_piece`` m
    (each original piece cut into equal parts; the original points are kept)."""
    w = np.asarray(waypoints, dtype=float)
    out = [w[0]]
    for a, b in zip(w[:-1], w[1:]):
        n = max(int(math.ceil(float(np.hypot(*(b - a))) / max_piece - 1e-12)), 1)
        for k in range(1, n + 1):
            out.append(a + (b - a) * k / n)
    return np.array(out)


@dataclass(eq=False)
class SourceSeeker:
    """The switching source-seeking strategy of Sec. 6.2 (a :class:`~optsample.planning.protocol.Planner`).

    Parameters
    ----------
    no_fly : OccupancyGrid, walls inflated by the formation's size (the no-fly zones).
    param_names : the model's parameter names; ``x0`` and ``y0`` give the target.
    speed : float, the reference's top speed, m/s.
    Ts : float, sampling time in s.
    tau : float, low-pass time constant (6.9), s.
    advance_radius : float, m, see :class:`~optsample.planning.reference.LowPassReference`.
    j_min : float or None. Switching threshold on log det FIM (scaled, as in ``ctx.logdet_fim``);
        None: estimation only, the target is always the current estimate (the thesis's
        "parameter estimation strategy only", Fig. 7.5a).
    anemotaxis : the planner used while ``J < J_min`` (built with the same grid and speed if None).
    arrive_radius : float, m. Within it of the target the centre holds (mode "arrived").
    name : str.
    """

    no_fly: OccupancyGrid
    param_names: tuple[str, ...]
    speed: float
    Ts: float
    tau: float
    advance_radius: float
    j_min: float | None = None
    anemotaxis: AnemotaxisPlanner | None = None
    arrive_radius: float = 0.5
    name: str = "seek"
    _space: FreeSpace = field(init=False, repr=False)
    _ref: LowPassReference | None = field(default=None, init=False, repr=False)
    _ref_target: np.ndarray | None = field(default=None, init=False, repr=False)
    _estimate_seen: object = field(default=None, init=False, repr=False)
    _mode: str = field(default="", init=False, repr=False)
    n_switches: int = field(default=0, init=False)
    n_replans: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        names = tuple(self.param_names)
        for p in ("x0", "y0"):
            if p not in names:
                raise ConfigError(f"the model must have a parameter {p!r} (the source position);"
                                  f" its parameters are {list(names)}")
        self.param_names = names
        self._ix, self._iy = names.index("x0"), names.index("y0")
        self.speed = _positive("seek.speed", self.speed)
        self.Ts = _positive("Ts", self.Ts)
        self.tau = _positive("seek.tau", self.tau)
        self.advance_radius = _positive("seek.advance_radius", self.advance_radius)
        if self.speed * self.tau <= 2.0 * self.advance_radius:
            raise ConfigError(
                f"seek.speed * seek.tau must exceed 2 * seek.advance_radius (the reference could"
                f" not move), got {self.speed} * {self.tau} <= 2 * {self.advance_radius}")
        if self.j_min is not None and not math.isfinite(float(self.j_min)):
            raise ConfigError(f"seek.j_min must be a finite number or None, got {self.j_min!r}")
        self.arrive_radius = _positive("seek.arrive_radius", self.arrive_radius)
        if self.anemotaxis is None:
            self.anemotaxis = AnemotaxisPlanner(self.no_fly, self.speed, self.Ts)
        self._space = FreeSpace(self.no_fly)

    @property
    def max_piece(self) -> float:
        """Longest piece of the reference's path, m: the filtered step then starts at most at
        ``speed`` (6.11)."""
        return self.speed * self.tau - self.advance_radius

    def reset(self) -> None:
        """Start a new mission: no reference, no switches."""
        self._ref = None
        self._ref_target = None
        self._estimate_seen = None
        self._mode = ""
        self.n_switches = 0
        self.n_replans = 0
        self.anemotaxis.reset()

    # ------------------------------------------------------------------ pieces
    def target_of(self, theta: np.ndarray, centre) -> np.ndarray:
        """The estimated source ``(x0, y0)`` of ``theta`` moved into the free piece of ``centre``."""
        th = np.asarray(theta, dtype=float).reshape(-1)
        return self._space.project(np.array([th[self._ix], th[self._iy]]), centre)

    def path_to(self, centre, target) -> np.ndarray:
        """World waypoints (k, 2) m from ``centre`` to ``target`` along the A* path's corners,
        densified to :attr:`max_piece`. The first is ``centre`` itself, the last ``target``."""
        grid = self.no_fly
        c = np.asarray(centre, dtype=float)
        tgt = np.asarray(target, dtype=float)
        path = astar_world(grid, c, tgt)
        if not path.found:  # the target is projected into the centre's piece: not expected
            return np.array([c, c])
        corners = grid.cell_to_world(path.corners())
        # centre -> start cell's centre and goal cell's centre -> target stay inside one free
        # cell each; the corners between are joined by straight runs of free cells
        pts = [c] + list(corners)
        if grid.is_free(tgt)[0] and np.array_equal(grid.world_to_cell(tgt)[0], path.goal):
            pts.append(tgt)
        w = np.array(pts)
        keep = np.concatenate([[True], np.any(np.abs(np.diff(w, axis=0)) > 1e-12, axis=1)])
        w = w[keep]
        if len(w) == 1:
            w = np.vstack([w, w])
        return densify(w, self.max_piece)

    def _replan(self, t: float, centre, target) -> None:
        self._ref = LowPassReference(self.path_to(centre, target), tau=self.tau,
                                     advance_radius=self.advance_radius, t_start=t)
        self._ref_target = np.asarray(target, dtype=float).copy()
        self.n_replans += 1

    # ------------------------------------------------------------------ protocol
    def trusted(self, ctx: PlanContext) -> bool:
        """Is the estimate trusted: estimation only, or ``log det FIM >= J_min`` (Sec. 6.2)."""
        if self.j_min is None:
            return True
        return bool(np.isfinite(ctx.logdet_fim) and ctx.logdet_fim >= self.j_min)

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """Seek the estimated source along A* paths, or move upwind while ``J < J_min``."""
        chi = np.asarray(ctx.centre, dtype=float)
        info: dict = {"logdet_fim": float(ctx.logdet_fim)}
        if not self.trusted(ctx):
            self._set_mode("anemotaxis")
            self._ref = None
            v, a_info = self.anemotaxis.upwind_velocity(chi, ctx.wind_at_agents)
            info.update(a_info)
            return PlanDecision(velocity=v, mode=anemotaxis_mode(v, a_info), target=None,
                                info=info)
        self._set_mode("seek")
        new_fit = ctx.estimate is not None and ctx.estimate is not self._estimate_seen
        target = self.target_of(ctx.theta_hat, chi)
        if self._ref is None or new_fit:
            self._estimate_seen = ctx.estimate
            if self._ref_target is None or self._ref is None or np.hypot(
                    *(target - self._ref_target)) > 1e-9:
                self._replan(ctx.t, chi, target)
        info["n_replans"] = self.n_replans
        if np.hypot(*(self._ref_target - chi)) <= self.arrive_radius:
            return PlanDecision(velocity=np.zeros(2), mode="arrived", target=self._ref_target,
                                info=info)
        q_next = self._ref.position(ctx.t + self.Ts)
        v = (q_next - chi) / self.Ts
        sp = float(np.hypot(*v))
        if sp > self.speed:
            v = v * (self.speed / sp)
        # a safety net only: the reference's straight pieces lie in free cells already
        v_safe, turn = avoid_walls(self.no_fly, chi, v, self.Ts, lookahead_m=0.0)
        info["turn_deg"] = turn
        return PlanDecision(velocity=v_safe, mode="seek", target=self._ref_target.copy(),
                            info=info)

    def _set_mode(self, mode: str) -> None:
        if self._mode and mode != self._mode:
            self.n_switches += 1
        self._mode = mode
