"""Bayesian source-term estimation on the room's computed flow (beyond the thesis).

What the robots are assumed to know
    The room and its ventilation (they compute the flow, :func:`optsample.world.flow.solve_flow`,
    and the transport's sensitivities, :mod:`optsample.world.adjoint`), that the release started
    at ``t = 0`` and their sensors' noise; not the source nor its strength
    (docs/sensors-and-baselines.md).

Model
    A reading at cell ``r`` at time ``t`` is ``y = q G_j(r, t) + e``: linear in the source term
    ``q`` of source ``j`` (:class:`~optsample.world.adjoint.TransientSourceReceptor` or the
    steady :class:`~optsample.world.adjoint.SourceReceptor` gives ``G`` for every candidate from
    one backward solve per receptor cell), with ``e ~ N(0, noise_std^2 + (rel_error q G)^2)``
    (the second term allows for the model's own error: the upwind scheme, interpolation between
    cells). A reading at or below ``detection_limit`` is censored: its likelihood is
    ``P(y <= limit)``. With ``outlier_prob`` a reading may be a gross error (a mixture with a
    uniform density over the readings' range). Missing readings (NaN) say nothing.
Posterior
    On a grid: every candidate source times a grid of rates (log-spaced, per candidate), uniform
    prior; updated by Bayes at every sample. The estimate is the most probable source's position.
Move
    Among the formation's reachable king moves (:func:`~optsample.planning.infotaxis.king_moves`),
    the one with the largest expected information gain of the agents' readings at the new place
    (the mutual information between those readings and (source, rate)), estimated by Monte Carlo
    from ``n_draws`` posterior draws with common random numbers across moves:
    ``I ~ mean_i [log p(y_i | h_i) - log mean_j p(y_i | h_j)]``, ``h_i`` drawn from the
    posterior, ``y_i`` from ``p(y | h_i)`` (censoring is ignored in this estimate).
    Once the posterior's position spread (the standard deviation of the source position) is below
    ``commit_std`` m, the formation goes to the estimate along A* paths.

See docs/sensors-and-baselines.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import special

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.planning.astar import astar_world
from optsample.planning.infotaxis import MoveSearch, follow, king_moves
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.world.occupancy import OccupancyGrid

__all__ = ["FlowSTEPlanner", "PosteriorSeeker", "information_gains", "log_likelihood",
           "mutual_information"]

_LOG_2PI = math.log(2.0 * math.pi)


def log_likelihood(y: np.ndarray, mean: np.ndarray, noise_std: float, rel_error: float,
                   detection_limit: float | None = None, outlier_prob: float = 0.0,
                   outlier_density: float = 1.0) -> np.ndarray:
    """Log-likelihood of readings ``y`` (k,) under predicted means ``mean`` (k, ...): summed over
    the readings, shape ``mean.shape[1:]``. Gaussian with variance ``noise_std^2 + (rel_error
    mean)^2``; censored (``y <= detection_limit``) readings contribute ``log P(y <= limit)``.
    With ``outlier_prob > 0`` an uncensored reading is a gross error with that probability, of
    density ``outlier_density`` (1 / the readings' range): the likelihood is the mixture."""
    y = np.asarray(y, dtype=float).reshape((-1,) + (1,) * (mean.ndim - 1))
    var = noise_std ** 2 + (rel_error * mean) ** 2
    ll_g = -0.5 * (_LOG_2PI + np.log(var) + (y - mean) ** 2 / var)
    if outlier_prob > 0:
        ll_g = np.logaddexp(math.log1p(-outlier_prob) + ll_g,
                            math.log(outlier_prob) + math.log(outlier_density))
    cen = np.zeros(y.shape, dtype=bool) if detection_limit is None else y <= detection_limit
    if cen.any():
        ll_c = special.log_ndtr((detection_limit - mean) / np.sqrt(var))
        ll_g = np.where(cen, ll_c, ll_g)
    return ll_g.sum(axis=0)


def mutual_information(mu: np.ndarray, sd: np.ndarray, z: np.ndarray) -> float:
    """Monte-Carlo mutual information (nats) between readings and hypotheses drawn from the
    posterior (module docstring): ``mu``, ``sd`` (M, k) predicted means and standard deviations of
    ``k`` readings under ``M`` posterior draws, ``z`` (M, k) standard normal draws."""
    y = mu + sd * z  # y_i ~ p(y | h_i)
    # log p(y_i | h_j) for all i, j: (M, M)
    d = (y[:, None, :] - mu[None, :, :]) / sd[None, :, :]
    lp = -0.5 * (d * d).sum(axis=2) - np.log(sd).sum(axis=1)[None, :]
    own = np.diagonal(lp)
    mix = special.logsumexp(lp, axis=1) - math.log(len(mu))
    return float(np.mean(own - mix))


def information_gains(mu_moves: np.ndarray, noise_std: float, rel_error: float,
                      z: np.ndarray) -> np.ndarray:
    """Expected information gain (nats) of each move: ``mu_moves`` (n_moves, M, k) predicted
    means of the ``k`` readings at each move under ``M`` posterior draws, ``z`` (M, k) standard
    normal draws shared by the moves (common random numbers); the readings' standard deviation
    is ``sqrt(noise_std^2 + (rel_error mu)^2)`` (:func:`mutual_information`)."""
    gains = np.empty(len(mu_moves))
    for k, mu in enumerate(mu_moves):
        sd = np.sqrt(noise_std ** 2 + (rel_error * mu) ** 2)
        gains[k] = mutual_information(mu, sd, z)
    return gains


@dataclass(eq=False)
class PosteriorSeeker(MoveSearch):
    """What the STE planners share (the base of dataclass planners): summaries of a grid
    posterior ``log_post`` whose first axis is the candidate source (at ``source_xy``
    (n_sources, 2) m), the checks of the sensing and moving settings, the choice of the move of
    largest information gain, and the :meth:`plan` loop of the module docstring.

    A subclass has the fields ``no_fly``, ``source_xy``, ``noise_std``, ``speed``, ``dt``,
    ``rng``, ``step``, ``rel_error``, ``outlier_prob``, ``outlier_density``, ``n_draws``,
    ``commit_std``, ``arrive_radius``, and the methods ``_update(ctx)`` (the Bayes update with
    the context's readings) and ``_predict(sensors, draws, t, ctx)`` (the readings' means
    (n_moves, n_draws, k) at sensors (n_moves, k, 2) m at time ``t`` s under the posterior
    draws, :meth:`_draws`).
    """

    log_post: np.ndarray = field(init=False, repr=False)
    _mode: str = field(default="ste", init=False, repr=False)

    def _check_settings(self) -> None:
        """The sensing and Monte-Carlo settings (ConfigError naming the field and the value)."""
        self.noise_std = _positive("ste.noise_std", self.noise_std)
        self._check_moves("ste")
        if not isinstance(self.rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy Generator, got {type(self.rng).__name__}")
        if not (math.isfinite(self.rel_error) and self.rel_error >= 0):
            raise ConfigError(f"ste.rel_error must be >= 0, got {self.rel_error!r}")
        if not (math.isfinite(self.outlier_prob) and 0 <= self.outlier_prob < 1):
            raise ConfigError(f"ste.outlier_prob must be in [0, 1), got {self.outlier_prob!r}")
        self.outlier_density = _positive("ste.outlier_density", self.outlier_density)
        if not (isinstance(self.n_draws, int) and self.n_draws >= 2):
            raise ConfigError(f"ste.n_draws must be an integer >= 2, got {self.n_draws!r}")

    def _reset(self, shape: tuple[int, ...]) -> None:
        """A uniform prior of ``shape``; no move."""
        self.log_post = np.zeros(shape)
        self._mode = "ste"
        self._reset_moves()

    def posterior(self) -> np.ndarray:
        """The posterior probabilities, ``log_post``'s shape."""
        p = np.exp(self.log_post - self.log_post.max())
        return p / p.sum()

    def source_posterior(self) -> np.ndarray:
        """(n_sources,) marginal posterior of the source."""
        p = self.posterior()
        return p.reshape(p.shape[0], -1).sum(axis=1)

    def estimate(self) -> np.ndarray:
        """Position (2,) m of the most probable source."""
        return self.source_xy[int(np.argmax(self.source_posterior()))].copy()

    def spread(self) -> float:
        """Standard deviation (m) of the source position under the posterior."""
        p = self.source_posterior()
        m = p @ self.source_xy
        d = self.source_xy - m
        return float(math.sqrt(max(float(p @ (d * d).sum(axis=1)), 0.0)))

    def _draws(self, n: int) -> tuple[np.ndarray, ...]:
        """``n`` posterior draws as index arrays, one per axis of ``log_post``."""
        p = self.posterior()
        idx = self.rng.choice(p.size, size=n, p=p.ravel())
        return np.unravel_index(idx, p.shape)

    def _path_to(self, centre, goal_xy) -> list:
        path = astar_world(self.no_fly, centre, goal_xy)
        return list(self.no_fly.cell_to_world(path.corners()))[1:] if path.found else []

    def choose(self, centre, offsets, t_next: float, ctx: PlanContext | None = None
               ) -> tuple[np.ndarray | None, list, np.ndarray]:
        """The move with the largest expected information gain; (target, waypoints, gains)."""
        moves = king_moves(self.no_fly, centre, self.step)
        if not moves:
            return None, [], np.zeros(0)
        draws = self._draws(self.n_draws)
        z = self.rng.standard_normal((self.n_draws, len(offsets)))  # common random numbers
        sens = np.stack([tgt[None, :] + offsets for tgt, _ in moves])  # (n_moves, k, 2)
        gains = information_gains(self._predict(sens, draws, float(t_next), ctx), self.noise_std,
                                  self.rel_error, z)
        best = int(np.argmax(gains))
        return moves[best][0], moves[best][1], gains

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """Update the posterior with the latest readings; move for information, or to the
        estimate once the posterior is concentrated."""
        chi = np.asarray(ctx.centre, dtype=float)
        sxy = np.asarray(ctx.sensor_xy, dtype=float).reshape(-1, 2)
        self._update(ctx)
        est = self.estimate()
        spread = self.spread()
        info = {"spread": spread, "estimate": est.tolist()}
        if spread <= self.commit_std:
            if self._mode != "seek" or self._target is None or np.hypot(*(self._target - est)) > 1e-9:
                self._mode, self._target = "seek", est
                self._path = self._path_to(chi, est)
            v = follow(self.no_fly, chi, self._path, self.speed, self.dt, self.arrive_radius)
            return PlanDecision(velocity=v, mode="seek", target=est, info=info)
        new = self._mode != "ste"
        self._mode = "ste"
        t_next = ctx.t + self.step / self.speed
        return self._move(chi, lambda: self.choose(chi, sxy - chi[None, :], t_next, ctx), "ste",
                          est, info, score=("information_gain", np.max), new=new)


@dataclass(eq=False)
class FlowSTEPlanner(PosteriorSeeker):
    """Bayesian source-term estimation on the room's flow (module docstring).

    Parameters
    ----------
    no_fly : OccupancyGrid
        Where the formation's centre may go (walls inflated by the formation's size).
    receptor : TransientSourceReceptor or SourceReceptor
        Sensitivities on the computed flow; its grid is the walls grid (cells of the readings).
    source_xy : (n_sources, 2) array
        Positions of the candidate sources, m (``receptor.source_xy(...)``).
    rates : (n_rates,) or (n_sources, n_rates) array
        The grid of source terms per candidate (point sources in concentration m^2/s, openings in
        release concentration), > 0.
    noise_std : float
        The sensors' noise standard deviation.
    speed : float, m/s.  dt : float, sampling time, s.
    rng : numpy Generator (the Monte-Carlo draws).
    step : float, m, one move (default: two no-fly cells).
    rel_error : float, relative model error (default 0.2).
    detection_limit : float or None.
    outlier_prob : float in [0, 1), outlier_density : float > 0 (see :func:`log_likelihood`).
    n_draws : int, posterior draws for the information gain (default 128).
    commit_std : float or None, m (default: two walls-grid cells).
    arrive_radius : float, m (default 0.25 step).
    name : str
    """

    no_fly: OccupancyGrid
    receptor: object
    source_xy: np.ndarray
    rates: np.ndarray
    noise_std: float
    speed: float
    dt: float
    rng: np.random.Generator
    step: float | None = None
    rel_error: float = 0.2
    detection_limit: float | None = None
    outlier_prob: float = 0.0
    outlier_density: float = 1.0
    n_draws: int = 128
    commit_std: float | None = None
    arrive_radius: float | None = None
    name: str = "ste"

    def __post_init__(self) -> None:
        if not hasattr(self.receptor, "rows") or not hasattr(self.receptor, "grid"):
            raise ConfigError("ste.receptor must be a SourceReceptor or TransientSourceReceptor")
        n_src = int(self.receptor.n_sources)
        xy = np.asarray(self.source_xy, dtype=float)
        if xy.shape != (n_src, 2) or not np.isfinite(xy).all():
            raise ConfigError(f"ste.source_xy must be ({n_src}, 2) finite positions, got shape "
                              f"{xy.shape}")
        self.source_xy = xy
        r = np.asarray(self.rates, dtype=float)
        r = np.broadcast_to(r, (n_src, r.shape[-1])) if r.ndim == 1 else r
        if r.shape[0] != n_src or not (np.isfinite(r).all() and (r > 0).all()):
            raise ConfigError(f"ste.rates must be positive, (n_rates,) or ({n_src}, n_rates), got "
                              f"shape {np.shape(self.rates)}")
        self.rates = np.ascontiguousarray(r)
        self._check_settings()
        self.commit_std = _positive("ste.commit_std", 2.0 * self.receptor.grid.spacing
                                    if self.commit_std is None else self.commit_std)
        self.reset()

    def reset(self) -> None:
        """Uniform prior over (source, rate); no move."""
        self._reset(self.rates.shape)

    # ------------------------------------------------------------------ belief
    def _cells(self, xy) -> np.ndarray:
        """Fluid cells of the receptor grid containing the points (n, 2) (nearest fluid cell for
        points in walls)."""
        g = self.receptor.grid
        c = g.world_to_cell(np.atleast_2d(np.asarray(xy, dtype=float)))
        bad = ~g.in_grid(c)
        bad[~bad] = g.blocked[c[~bad, 0], c[~bad, 1]]
        if bad.any():
            c[bad] = g.nearest_free_cell(c[bad])
        return c

    def observe(self, sensor_xy, readings, t: float) -> None:
        """Bayes update with the readings (n,) of sensors at ``sensor_xy`` (n, 2) at time ``t``."""
        y = np.asarray(readings, dtype=float).reshape(-1)
        ok = np.isfinite(y)
        if not ok.any():
            return
        s = np.atleast_2d(np.asarray(sensor_xy, dtype=float))[ok]
        G = self.receptor.rows(self._cells(s), np.full(len(s), float(t)))  # (k, n_src)
        mean = G[:, :, None] * self.rates[None, :, :]
        self.log_post = self.log_post + log_likelihood(y[ok], mean, self.noise_std, self.rel_error,
                                                       self.detection_limit, self.outlier_prob,
                                                       self.outlier_density)
        self.log_post -= self.log_post.max()

    def _predict(self, sens, draws, t: float, ctx) -> np.ndarray:
        src, rate_i = draws
        n_moves, n_ag = sens.shape[:2]
        flat = sens.reshape(-1, 2)
        G = self.receptor.rows(self._cells(flat), np.full(len(flat), t))
        mu = G[:, src] * self.rates[src, rate_i][None, :]
        return mu.reshape(n_moves, n_ag, -1).transpose(0, 2, 1)

    def _update(self, ctx: PlanContext) -> None:
        self.observe(np.asarray(ctx.sensor_xy, dtype=float).reshape(-1, 2),
                     ctx.concentration_at_agents, ctx.t)
