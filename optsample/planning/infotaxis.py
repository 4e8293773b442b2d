"""Infotaxis (Vergassola, Villermaux & Shraiman, Nature 445, 2007): move where the belief about
the source's position is expected to shrink most. A baseline from the field, not the thesis.

Belief
    A probability per candidate source cell: the free cells of a grid (a room's walls grid, or a
    rectangle rasterised over an open region), uniform at the start.
Observation model
    Hits are Poisson events; a sensor at ``r`` counts hits from a source at ``r0`` at the mean
    rate (2-D, eq. (S4) of the paper's supplement, written for a wind vector ``V``)

        R(r | r0) = rate / ln(lambda / a) * exp(V . (r - r0) / (2 D)) * K0(|r - r0| / lambda),
        lambda = sqrt(D tau / (1 + |V|^2 tau / (4 D))),

    with ``D`` an effective diffusivity, ``tau`` a particle lifetime, ``a`` the sensor's size (the
    distance is floored at ``a``) and ``V`` the mean wind the agents measure (its mean over the
    agents at the step, used as the plume's mean wind everywhere). A sample lasting ``dt`` s is a
    binary detection: the reading exceeds ``threshold``, with ``P(detect | r0) = 1 - exp(-R dt)``;
    agents are conditionally independent given the source; a missing reading (NaN) says nothing.
Unknown emission rate
    The paper takes the emission rate as known. With ``rates`` given, the belief is over (cell,
    rate) pairs, uniform over a grid of rates (the hit rate is linear in the rate), and the entropy
    the moves minimise is that of the position's marginal.
Not finding
    The search ends when an agent comes within ``found_radius`` of the source, so the belief of the
    cells within ``found_radius`` of every agent is set to zero at each step.
Move
    Among the formation's reachable king moves (:func:`king_moves`), the one that minimises the
    expected entropy after one sample at the new place,

        E[S'] = (1 - P_found) sum_o p(o | not found) S(b | o, not found)   (the found branch has S = 0),

    summed over all ``2^n_agents`` detection patterns ``o``; the centre then follows the move's
    waypoints at ``speed`` (:class:`MoveSearch`).

The model's constants (``rate``, ``D``, ``tau``, ``a``, ``threshold``) are settings of the
strategy, chosen once and kept. See docs/sensors-and-baselines.md.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import special

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.planning.anemotaxis import avoid_walls
from optsample.planning.astar import astar
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.world.occupancy import OccupancyGrid

__all__ = ["HitModel", "InfotaxisPlanner", "bayes_update", "entropy", "expected_entropy", "marginal",
           "outcome_probabilities", "king_moves", "follow", "mean_wind"]

#: The 8 king moves on the grid, in units of ``step``.
_DIRS = np.array([[dx, dy] for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy], dtype=float)


@dataclass(frozen=True)
class HitModel:
    """Vergassola et al.'s 2-D mean hit rate (module docstring).

    Parameters
    ----------
    rate : float, hits/s (the emission's strength as the sensor sees it), > 0.
    diffusivity : float, m^2/s, > 0.
    lifetime : float, s, > 0 (tau).
    sensor_radius : float, m, > 0 (a).
    """

    rate: float
    diffusivity: float
    lifetime: float
    sensor_radius: float

    def __post_init__(self) -> None:
        for name in ("rate", "diffusivity", "lifetime", "sensor_radius"):
            object.__setattr__(self, name, _positive(f"infotaxis.{name}", getattr(self, name)))

    def correlation_length(self, wind) -> float:
        """lambda (m) for the mean wind (2,) m/s."""
        D, tau = self.diffusivity, self.lifetime
        v2 = float(np.dot(wind, wind))
        return math.sqrt(D * tau / (1.0 + v2 * tau / (4.0 * D)))

    def hit_rate(self, sensor_xy, source_xy, wind) -> np.ndarray:
        """Mean hit rate (hits/s) of sensors ``(n, 2)`` for sources ``(m, 2)``: ``(n, m)``."""
        s = np.atleast_2d(np.asarray(sensor_xy, dtype=float))
        c = np.atleast_2d(np.asarray(source_xy, dtype=float))
        w = np.asarray(wind, dtype=float).reshape(2)
        lam = self.correlation_length(w)
        d = s[:, None, :] - c[None, :, :]  # from source to sensor
        r = np.maximum(np.hypot(d[..., 0], d[..., 1]), self.sensor_radius)
        x = r / lam
        # K0(x) = k0e(x) exp(-x); exp(V.d / 2D - x) <= 1 since 1 / lambda >= |V| / (2 D)
        log_r = (np.log(special.k0e(x)) - x + (d @ w) / (2.0 * self.diffusivity)
                 + math.log(self.rate) - math.log(max(math.log(lam / self.sensor_radius), 1e-12)))
        return np.exp(log_r)

    def detection_probability(self, sensor_xy, source_xy, wind, dt: float) -> np.ndarray:
        """``P(at least one hit in dt s)`` = 1 - exp(-R dt), ``(n, m)``."""
        return -np.expm1(-self.hit_rate(sensor_xy, source_xy, wind) * dt)


def entropy(b: np.ndarray) -> float:
    """Shannon entropy ``-sum b log b`` (nats) of a probability vector (zeros count 0)."""
    b = np.asarray(b, dtype=float)
    nz = b[b > 0]
    return float(-(nz * np.log(nz)).sum())


def bayes_update(b: np.ndarray, p_detect: np.ndarray, detected: np.ndarray) -> np.ndarray:
    """Posterior over source cells after one sample of ``n`` agents.

    Parameters
    ----------
    b : (m,) prior probabilities.
    p_detect : (n, m) P(detection of agent k | source in cell j).
    detected : (n,) array of 1 (detection), 0 (none) or NaN (no reading: no information).

    Returns
    -------
    (m,) posterior; the prior unchanged when the likelihood vanishes everywhere.
    """
    b = np.asarray(b, dtype=float)
    d = np.asarray(detected, dtype=float).reshape(-1)
    lik = np.ones_like(b)
    for k, dk in enumerate(d):
        if np.isnan(dk):
            continue
        lik = lik * (p_detect[k] if dk > 0.5 else 1.0 - p_detect[k])
    post = b * lik
    tot = post.sum()
    return b.copy() if not tot > 0 else post / tot


def outcome_probabilities(p_detect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All ``2^n`` detection patterns of ``n`` agents and ``P(pattern | cell j)``.

    Returns ``patterns`` (2^n, n) of 0/1 and ``lik`` (2^n, m)."""
    n = p_detect.shape[0]
    patterns = np.array(list(itertools.product((0, 1), repeat=n)), dtype=float).reshape(-1, n)
    lik = np.ones((patterns.shape[0], p_detect.shape[1]))
    for k in range(n):
        lik *= np.where(patterns[:, k:k + 1] > 0.5, p_detect[k][None, :], 1.0 - p_detect[k][None, :])
    return patterns, lik


def marginal(b: np.ndarray, n_rates: int = 1) -> np.ndarray:
    """The source-position marginal (m,) of a belief over (cell, rate) flattened with the rate
    fastest, (m * n_rates,); ``n_rates`` 1: ``b`` itself."""
    b = np.asarray(b, dtype=float)
    return b if n_rates == 1 else b.reshape(-1, n_rates).sum(axis=1)


def expected_entropy(b: np.ndarray, p_detect: np.ndarray, found: np.ndarray, n_rates: int = 1) -> float:
    """Expected entropy of the source position after one sample at a new place (module docstring).

    Parameters
    ----------
    b : (m * n_rates,) current belief over (cell, rate), the rate fastest.
    p_detect : (n, m * n_rates) detection probabilities of the agents at the new place.
    found : (m,) bool, cells within ``found_radius`` of an agent there (finding ends the search).
    n_rates : int, rates per cell (1: a known emission rate, the paper's setting).

    Returns
    -------
    float, nats: the entropy of the position marginal, expected over the outcomes.
    """
    b = np.asarray(b, dtype=float)
    f = np.repeat(np.asarray(found, dtype=bool), n_rates)
    rest = np.where(f, 0.0, b)  # joint P(source in j, not found)
    _, lik = outcome_probabilities(p_detect)
    joint = lik * rest[None, :]  # P(o, j, not found)
    po = joint.sum(axis=1)  # P(o, not found)
    out = 0.0
    for k in np.flatnonzero(po > 0):
        out += po[k] * entropy(marginal(joint[k] / po[k], n_rates))
    return float(out)


def king_moves(no_fly: OccupancyGrid, centre, step: float) -> list[tuple[np.ndarray, list]]:
    """The formation centre's reachable moves: ``centre`` moved by ``step`` m along x, y or both
    (the 8 king moves), to a free cell of ``no_fly``. Returns (target (2,) m, waypoints) pairs. A
    move whose straight segment stays in free cells (tested every quarter cell) goes straight;
    otherwise along the A* path's corners, kept when that path is at most 1.5 times the move's
    length plus a cell."""
    grid = no_fly
    c = np.asarray(centre, dtype=float)
    targets = c[None, :] + step * _DIRS
    ok = grid.is_free(targets)
    n_pts = int(math.ceil(4.0 * step * math.sqrt(2.0) / grid.spacing)) + 1
    frac = np.linspace(0.0, 1.0, n_pts)
    pts = c[None, None, :] + frac[None, :, None] * (step * _DIRS)[:, None, :]
    straight = grid.is_free(pts.reshape(-1, 2)).reshape(len(_DIRS), n_pts).all(axis=1)
    out = []
    start = None
    for d, tgt, free, line in zip(_DIRS, targets, ok, straight):
        if not free:
            continue
        if line:
            out.append((tgt, [tgt]))
            continue
        if start is None:
            start = tuple(grid.world_to_cell(c)[0])
        goal = tuple(grid.world_to_cell(tgt)[0])
        path = astar(grid.blocked, start, goal, spacing=grid.spacing, snap=True)
        if not path.found or path.cost > 1.5 * step * float(np.hypot(*d)) + grid.spacing:
            continue
        corners = list(grid.cell_to_world(path.corners()))[1:-1] if len(path.cells) > 2 else []
        out.append((tgt, corners + [tgt]))
    return out


def mean_wind(ctx: PlanContext) -> np.ndarray:
    """The mean (2,) m/s of the wind the agents measure at the step (``ctx.wind_at_agents``,
    missing readings left out; zero when none): the plume's mean wind everywhere."""
    w = np.asarray(ctx.wind_at_agents, dtype=float).reshape(-1, 2)
    w = w[np.isfinite(w).all(axis=1)]
    return w.mean(axis=0) if len(w) else np.zeros(2)


def follow(no_fly: OccupancyGrid, centre, path: list, speed: float, dt: float,
           arrive_radius: float) -> np.ndarray:
    """Velocity (2,) m/s towards the first waypoint of ``path`` (a list of (2,) points, consumed
    in place as they are reached within ``arrive_radius``), at most ``speed`` and no farther
    than the waypoint in one step ``dt``, turned off walls by :func:`avoid_walls`."""
    chi = np.asarray(centre, dtype=float)
    while len(path) > 1 and np.hypot(*(path[0] - chi)) <= arrive_radius:
        path.pop(0)
    if not path:
        return np.zeros(2)
    d = path[0] - chi
    dist = float(np.hypot(*d))
    v = np.zeros(2) if dist == 0 else d * min(speed, dist / dt) / dist
    return avoid_walls(no_fly, chi, v, dt, lookahead_m=0.0)[0]


@dataclass(eq=False)
class MoveSearch:
    """The state of a search by moves (:func:`king_moves`) and its step: a move chosen on
    arrival (within ``arrive_radius``) or when it is given up, then followed (:func:`follow`).
    A subclass has the fields ``no_fly``, ``step``, ``speed``, ``dt`` and ``arrive_radius``."""

    _target: np.ndarray | None = field(default=None, init=False, repr=False)
    _path: list = field(default_factory=list, init=False, repr=False)
    _on_move: int = field(default=0, init=False, repr=False)
    n_moves: int = field(default=0, init=False)

    def _check_moves(self, prefix: str) -> None:
        """The moving settings (ConfigError naming the field); ``step`` defaults to two no-fly
        cells, ``arrive_radius`` to a quarter step."""
        self.speed = _positive(f"{prefix}.speed", self.speed)
        self.dt = _positive("dt", self.dt)
        self.step = _positive(f"{prefix}.step", 2.0 * self.no_fly.spacing if self.step is None
                              else self.step)
        self.arrive_radius = _positive(f"{prefix}.arrive_radius", 0.25 * self.step
                                       if self.arrive_radius is None else self.arrive_radius)

    def _reset_moves(self) -> None:
        self._target = None
        self._path = []
        self._on_move = 0
        self.n_moves = 0

    def _move(self, chi: np.ndarray, choose, mode: str, estimate: np.ndarray, info: dict, *,
              score: tuple[str, object], new: bool = False) -> PlanDecision:
        """One step towards the current move's target, choosing the next move first when this one
        is done, given up or ``new``: ``choose()`` returns (target or None, waypoints, scores),
        ``info[score[0]]`` is ``score[1](scores)``."""
        self._on_move += 1
        # a move not done in three times its travel time (held by a wall) is given up
        stalled = self._on_move > 3 * (1.5 * self.step / (self.speed * self.dt)) + 3
        if new or self._target is None or stalled or \
                np.hypot(*(self._target - chi)) <= self.arrive_radius:
            tgt, path, scores = choose()
            self._target, self._path, self._on_move = tgt, path, 0
            if tgt is not None:
                self.n_moves += 1
                info[score[0]] = float(score[1](scores))
        if self._target is None:
            return PlanDecision(velocity=np.zeros(2), mode="hold", target=estimate, info=info)
        if not self._path:
            self._path = [self._target]
        v = follow(self.no_fly, chi, self._path, self.speed, self.dt, self.arrive_radius)
        info["n_moves"] = self.n_moves
        return PlanDecision(velocity=v, mode=mode, target=estimate, info=info)


@dataclass(eq=False)
class InfotaxisPlanner(MoveSearch):
    """Infotaxis (module docstring).

    Parameters
    ----------
    cells : OccupancyGrid
        Candidate source cells: its free cells (a room's walls grid, or an open region rasterised).
    no_fly : OccupancyGrid
        Where the formation's centre may go (walls inflated by the formation's size).
    hits : HitModel
    threshold : float
        A reading above it is a detection (concentration units).
    speed : float, m/s.  dt : float, sampling time in s (also the detection window).
    step : float, m, length of one move (default: two no-fly cells).
    found_radius : float, m (default: the sensor radius of ``hits``).
    arrive_radius : float, m, a move is done within it of its target (default 0.25 step).
    rates : (n_rates,) array or None
        Emission rates (hits/s, the ``rate`` of the hit model) the source may have: the belief is
        over (cell, rate) with a uniform prior, the entropy that of the position's marginal
        (module docstring, "Unknown emission rate"). None: the hit model's own ``rate``, known.
    name : str
    """

    cells: OccupancyGrid
    no_fly: OccupancyGrid
    hits: HitModel
    threshold: float
    speed: float
    dt: float
    step: float | None = None
    found_radius: float | None = None
    arrive_radius: float | None = None
    rates: np.ndarray | None = None
    name: str = "infotaxis"
    belief: np.ndarray = field(init=False, repr=False)
    _xy: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.cells, OccupancyGrid) or not isinstance(self.no_fly, OccupancyGrid):
            raise ConfigError("infotaxis.cells and infotaxis.no_fly must be OccupancyGrids")
        if not isinstance(self.hits, HitModel):
            raise ConfigError(f"infotaxis.hits must be a HitModel, got {type(self.hits).__name__}")
        if not math.isfinite(float(self.threshold)):
            raise ConfigError(f"infotaxis.threshold must be a finite number, got {self.threshold!r}")
        self._check_moves("infotaxis")
        self.found_radius = _positive("infotaxis.found_radius", self.hits.sensor_radius
                                      if self.found_radius is None else self.found_radius)
        free = np.argwhere(self.cells.free)
        if free.size == 0:
            raise ConfigError("infotaxis.cells has no free cell (no candidate source)")
        self._xy = self.cells.cell_to_world(free)
        r = np.atleast_1d(np.asarray([self.hits.rate] if self.rates is None else self.rates,
                                     dtype=float))
        if r.ndim != 1 or r.size == 0 or not (np.isfinite(r).all() and (r > 0).all()):
            raise ConfigError(f"infotaxis.rates must be positive finite numbers, got {self.rates!r}")
        self.rates = r
        self.reset()

    @property
    def cell_xy(self) -> np.ndarray:
        """(m, 2) centres of the candidate source cells, m."""
        return self._xy

    def reset(self) -> None:
        """Uniform belief, no move."""
        n = len(self._xy) * len(self.rates)
        self.belief = np.full(n, 1.0 / n)
        self._reset_moves()

    # ------------------------------------------------------------------ belief
    def observe(self, sensor_xy, readings, wind) -> None:
        """Bayes update with one sample of the agents, then the not-found update."""
        s = np.atleast_2d(np.asarray(sensor_xy, dtype=float))
        r = np.asarray(readings, dtype=float).reshape(-1)
        det = np.where(np.isfinite(r), (r > self.threshold).astype(float), np.nan)
        p = self.detection_probability(s, wind)
        b = bayes_update(self.belief, p, det)
        b = np.where(np.repeat(self._near_each(s).any(axis=0), len(self.rates)), 0.0, b)
        tot = b.sum()
        self.belief = b / tot if tot > 0 else np.full_like(b, 1.0 / b.size)

    def detection_probability(self, sensor_xy, wind) -> np.ndarray:
        """P(detection) of sensors (n, 2) for every (cell, rate) hypothesis, (n, m * n_rates):
        the hit rate is linear in the emission rate."""
        shape = self.hits.hit_rate(sensor_xy, self._xy, wind) / self.hits.rate  # (n, m)
        lam = shape[:, :, None] * (self.rates * self.dt)[None, None, :]
        return -np.expm1(-lam).reshape(shape.shape[0], -1)

    def position_belief(self) -> np.ndarray:
        """(m,) the belief's marginal over the candidate cells."""
        return marginal(self.belief, len(self.rates))

    def _near_each(self, sensor_xy) -> np.ndarray:
        """(n, m) bool: candidate cell j within ``found_radius`` of sensor i."""
        d = sensor_xy[:, None, :] - self._xy[None, :, :]
        return (d[..., 0] ** 2 + d[..., 1] ** 2) <= self.found_radius ** 2

    def estimate(self) -> np.ndarray:
        """The most probable source cell's centre (2,) m."""
        return self._xy[int(np.argmax(self.position_belief()))].copy()

    # ------------------------------------------------------------------ moves
    def choose(self, centre, offsets, wind) -> tuple[np.ndarray | None, list, np.ndarray]:
        """The move minimising the expected entropy; returns (target, waypoints, scores)."""
        moves = king_moves(self.no_fly, centre, self.step)
        if not moves:
            return None, [], np.zeros(0)
        n_ag = len(offsets)
        sens = np.concatenate([tgt[None, :] + offsets for tgt, _ in moves])  # one batched call
        p_all = self.detection_probability(sens, wind)
        near = self._near_each(sens)
        scores = np.empty(len(moves))
        for k in range(len(moves)):
            sl = slice(k * n_ag, (k + 1) * n_ag)
            scores[k] = expected_entropy(self.belief, p_all[sl], near[sl].any(axis=0),
                                         len(self.rates))
        best = int(np.argmin(scores))
        return moves[best][0], moves[best][1], scores

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """Update the belief with the latest sample, choose a move on arrival, steer to it."""
        chi = np.asarray(ctx.centre, dtype=float)
        sxy = np.asarray(ctx.sensor_xy, dtype=float).reshape(-1, 2)
        wind = mean_wind(ctx)
        self.observe(sxy, ctx.concentration_at_agents, wind)
        info = {"entropy": entropy(self.position_belief()), "estimate": self.estimate().tolist()}
        return self._move(chi, lambda: self.choose(chi, sxy - chi[None, :], wind), "infotaxis",
                          self.estimate(), info, score=("expected_entropy", np.min))
