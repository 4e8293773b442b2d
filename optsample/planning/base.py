"""Simple planners of the :class:`optsample.planning.protocol.Planner` protocol (:class:`Hold`,
:class:`Lawnmower`, the static and sweep baselines) and a combinator (:class:`ExploreThenExploit`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError
from optsample.planning.protocol import PlanContext, PlanDecision, Planner

__all__ = ["Hold", "Lawnmower", "ExploreThenExploit", "lawnmower_waypoints"]


@dataclass(eq=False)
class Hold:
    """Zero velocity: the formation stays at its start."""

    name: str = "static"

    def plan(self, ctx: PlanContext) -> PlanDecision:
        return PlanDecision(np.zeros(2), mode="hold")


def lawnmower_waypoints(bounds, spacing: float, start) -> np.ndarray:
    """Boustrophedon waypoints (m, 2) in m covering ``bounds = (x_min, y_min, x_max, y_max)``.

    Lanes run along x, ``spacing`` m apart, from the lane nearest ``start`` (2,) towards the
    farther side in y, each lane first towards the farther x end; then back over the lanes
    already flown, so following the list cyclically sweeps the rectangle back and forth.
    """
    x0, y0, x1, y1 = (float(b) for b in bounds)
    if not (x1 > x0 and y1 > y0):
        raise ConfigError(f"lawnmower bounds must have x_max > x_min and y_max > y_min, got {bounds}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"lawnmower spacing must be > 0, got {spacing}")
    sx, sy = float(start[0]), float(start[1])
    n_lanes = int(np.floor((y1 - y0) / spacing + 1e-9)) + 1
    lanes = y0 + spacing * np.arange(n_lanes)
    if lanes[-1] < y1 - 1e-9 and n_lanes > 1:
        lanes = np.linspace(y0, y1, n_lanes + 1)
    elif n_lanes == 1:
        lanes = np.array([0.5 * (y0 + y1)])
    if abs(sy - lanes[-1]) < abs(sy - lanes[0]):
        lanes = lanes[::-1]
    far_x_first = x1 if abs(sx - x1) > abs(sx - x0) else x0
    near_x = x0 if far_x_first == x1 else x1
    pts = []
    ends = (far_x_first, near_x)
    for k, y in enumerate(lanes):
        a, b = (ends[0], ends[1]) if k % 2 == 0 else (ends[1], ends[0])
        if k == 0:
            pts.append([sx, y])
        pts.append([a, y])
        if k + 1 < len(lanes):
            pts.append([a, lanes[k + 1]])
    return np.array(pts, dtype=float)


@dataclass(eq=False)
class Lawnmower:
    """Constant-speed sweep through :func:`lawnmower_waypoints`, back and forth.

    Parameters
    ----------
    bounds : (x_min, y_min, x_max, y_max) of the rectangle the centre sweeps, m (keep it a
        formation radius inside the region).
    spacing : distance between lanes, m.
    speed : centre speed, m/s, > 0.
    Ts : sampling time, s: a waypoint counts as reached within ``speed * Ts``.
    """

    bounds: tuple[float, float, float, float]
    spacing: float
    speed: float
    Ts: float
    name: str = "lawnmower"
    _waypoints: np.ndarray | None = field(default=None, init=False, repr=False)
    _index: int = field(default=0, init=False, repr=False)
    _direction: int = field(default=1, init=False, repr=False)

    def __post_init__(self) -> None:
        for key in ("spacing", "speed", "Ts"):
            setattr(self, key, positive(f"lawnmower.{key}", getattr(self, key)))
        lawnmower_waypoints(self.bounds, self.spacing, (self.bounds[0], self.bounds[1]))

    def reset(self) -> None:
        self._waypoints = None
        self._index = 0
        self._direction = 1

    def plan(self, ctx: PlanContext) -> PlanDecision:
        if self._waypoints is None:
            self._waypoints = lawnmower_waypoints(self.bounds, self.spacing, ctx.centre)
            self._index, self._direction = 0, 1
        chi = np.asarray(ctx.centre, dtype=float)
        wp = self._waypoints
        reach = self.speed * self.Ts
        for _ in range(len(wp) + 1):
            if np.linalg.norm(wp[self._index] - chi) > reach:
                break
            nxt = self._index + self._direction
            if not 0 <= nxt < len(wp):
                self._direction = -self._direction
                nxt = self._index + self._direction
            self._index = int(np.clip(nxt, 0, len(wp) - 1))
        d = wp[self._index] - chi
        dist = float(np.linalg.norm(d))
        v = np.zeros(2) if dist == 0 else d / dist * min(self.speed, dist / self.Ts)
        return PlanDecision(v, mode="sweep", target=wp[self._index].copy())


@dataclass(eq=False)
class ExploreThenExploit:
    """``explore`` until the mission's fit is first trusted (``ctx.trusted``), then ``exploit``.

    The switch is one-way, so a fit that briefly loses trust does not send the formation back to
    sweeping. The decision's mode is the sub-planner's, ``info["phase"]`` says which one ran.
    Problem 1 needs it: 85 m from the source the samples are pure noise, so the greedy gradient at
    the a-priori source (1, 1) points nowhere useful and the plume must be found first
    (docs/thesis-notes.md).
    """

    explore: Planner
    exploit: Planner
    name: str = "explore-then-exploit"
    _switched_at: int | None = field(default=None, init=False, repr=False)

    def reset(self) -> None:
        self._switched_at = None
        for sub in (self.explore, self.exploit):
            if hasattr(sub, "reset"):
                sub.reset()

    @property
    def switched_at(self) -> int | None:
        """Step at which the exploit planner took over (None if never)."""
        return self._switched_at

    def plan(self, ctx: PlanContext) -> PlanDecision:
        if self._switched_at is None and ctx.trusted:
            self._switched_at = int(ctx.step)
        sub = self.exploit if self._switched_at is not None else self.explore
        d = sub.plan(ctx)
        info = dict(d.info)
        info["phase"] = "exploit" if sub is self.exploit else "explore"
        return PlanDecision(d.velocity, mode=d.mode, target=d.target, info=info)

