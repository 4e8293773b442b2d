"""Chemotaxis: gradient climbing from the formation's own samples (the Introduction's baseline).

The concentration gradient is estimated by least squares from the samples of the last
``window_s`` seconds: ``y = a + g . (x - chi) + b (t - t_now)`` (a plane in space with a linear
trend in time, so that a plume growing everywhere is not read as a spatial gradient). The centre
moves along ``g / |g|`` at ``speed`` when the gradient is significant (``|g| > min_t_stat`` times its
standard error); otherwise it keeps its last direction (a "run" in a random initial direction,
drawn from ``rng``), and the wall-avoiding step (:func:`~optsample.planning.anemotaxis.avoid_walls`)
turns it at walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.planning.anemotaxis import avoid_walls
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.world.occupancy import OccupancyGrid

__all__ = ["ChemotaxisPlanner", "local_gradient"]


def local_gradient(q: np.ndarray, y: np.ndarray, centre, t_now: float
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Least-squares spatial gradient of the samples ``q`` (n, 3) [x, y, t], ``y`` (n,).

    Model ``y = a + g . (x - centre) + b (t - t_now)``. Returns (g (2,) concentration/m,
    standard errors (2,) from the residual variance (inf when not identifiable), n used).
    """
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    y = np.asarray(y, dtype=float).reshape(-1)
    n = len(y)
    c = np.asarray(centre, dtype=float)
    A = np.column_stack([np.ones(n), q[:, 0] - c[0], q[:, 1] - c[1], q[:, 2] - t_now])
    if n == 0 or np.ptp(q[:, 2]) == 0:  # one sampling time: no time trend to separate
        A = A[:, :3]
    k = A.shape[1]
    if n <= k:
        return np.zeros(2), np.full(2, np.inf), n
    coef, _, rank, _ = np.linalg.lstsq(A, y, rcond=None)
    if rank < k:
        return np.zeros(2), np.full(2, np.inf), n
    resid = y - A @ coef
    s2 = float(resid @ resid) / (n - k)
    cov = s2 * np.linalg.inv(A.T @ A)
    se = np.sqrt(np.maximum(np.diag(cov)[1:3], 0.0))
    return coef[1:3], se, n


@dataclass(eq=False)
class ChemotaxisPlanner:
    """Gradient climbing on the formation's samples (see the module docstring).

    Parameters
    ----------
    no_fly : OccupancyGrid, walls inflated by the formation's size.
    speed : float, m/s.
    Ts : float, sampling time in s.
    window_s : float, s; samples newer than ``t - window_s`` enter the gradient.
    min_t_stat : float, |g| must exceed this many standard errors to be followed.
    rng : numpy Generator for the initial run direction.
    lookahead_m, turn_step_deg : see :func:`~optsample.planning.anemotaxis.avoid_walls`.
    """

    no_fly: OccupancyGrid
    speed: float
    Ts: float
    window_s: float
    rng: np.random.Generator
    min_t_stat: float = 3.0
    lookahead_m: float = 1.0
    turn_step_deg: float = 15.0
    name: str = "chemotaxis"
    _dir: np.ndarray | None = field(default=None, init=False, repr=False)
    _sign: float = field(default=1.0, init=False, repr=False)

    def __post_init__(self) -> None:
        self.speed = _positive("chemotaxis.speed", self.speed)
        self.Ts = _positive("Ts", self.Ts)
        self.window_s = _positive("chemotaxis.window_s", self.window_s)
        if not (math.isfinite(self.min_t_stat) and self.min_t_stat >= 0):
            raise ConfigError(f"chemotaxis.min_t_stat must be >= 0, got {self.min_t_stat!r}")
        if not isinstance(self.rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy Generator, got {type(self.rng).__name__}")

    def reset(self) -> None:
        """Forget the run direction (a new one is drawn at the first step)."""
        self._dir = None
        self._sign = 1.0

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """One chemotaxis step (the :class:`~optsample.planning.protocol.Planner` protocol)."""
        q = np.asarray(ctx.q, dtype=float).reshape(-1, 3)
        recent = q[:, 2] >= ctx.t - self.window_s
        g, se, n_used = local_gradient(q[recent], np.asarray(ctx.y)[recent], ctx.centre, ctx.t)
        gn = float(np.hypot(*g))
        se_n = float(np.hypot(*se))
        climbing = bool(np.isfinite(se_n) and gn > self.min_t_stat * se_n and gn > 0)
        if climbing:
            self._dir = g / gn
        elif self._dir is None:
            a = float(self.rng.uniform(0.0, 2.0 * math.pi))
            self._dir = np.array([math.cos(a), math.sin(a)])
        v, turn = avoid_walls(self.no_fly, ctx.centre, self.speed * self._dir, self.Ts,
                              lookahead_m=self.lookahead_m, turn_step_deg=self.turn_step_deg,
                              prefer_sign=self._sign)
        if math.isfinite(turn) and turn != 0.0:
            self._sign = math.copysign(1.0, turn)
            if not climbing:  # a run that hits a wall carries on along the deflected direction
                self._dir = v / float(np.hypot(*v))
        mode = ("chemotaxis" if climbing else "run") if np.any(v != 0) else "hold"
        return PlanDecision(velocity=v, mode=mode, target=None,
                            info={"gradient": g.tolist(), "gradient_se": se.tolist(),
                                  "n_used": n_used, "turn_deg": turn})
