"""Bayesian source-term estimation on Problem 1's analytic plume (beyond the thesis).

What the robots are assumed to know
    The impulse response (3.7) they also fit, advected by the wind they measure (the mean over
    the agents); the region; the study's a-priori dispersion, amount and release-time window;
    their sensors' data sheet. Not the source, the release time, the amount nor the true D.

Model
    A reading at ``(x, y, t)`` is ``y = C0 s(x, y, t; x0, y0, t0) + e``, ``s`` the plume (3.7)
    with ``C0 = 1`` (linear in the amount), ``e ~ N(0, noise_std^2 + (rel_error C0 s)^2)``; the
    second term is the model's own error (the dispersion held at its a-priori value, the grids'
    spacing in ``t0`` and ``C0``). Censoring at the detection limit and gross outliers as in
    :func:`optsample.planning.ste.log_likelihood`; missing readings (NaN) say nothing.
Posterior
    On a grid, uniform prior: the source ``(x0, y0)`` at the centres of the region's cells of
    ``cell_spacing``, the release time ``t0`` on a grid over the a-priori window, the amount
    ``C0`` log-spaced around its a-priori value (log-uniform). The dispersion tensor is *fixed* at
    the study's a-priori values, not gridded: the search needs the plume's spread only roughly
    (it grows as ``sqrt(D)``), each value would multiply the 10^5-10^6 hypotheses, and the fit
    beside the planner estimates D; its error is in ``rel_error``. Bayes' rule at every sample;
    each reading's log-likelihood is taken relative to that of a zero prediction, so hypotheses
    whose predicted readings are all below ``negligible`` noise stds are left unchanged (an
    error below ``negligible * |y| / noise_std`` a reading).
Move
    As the rooms' STE (:class:`~optsample.planning.ste.PosteriorSeeker`), the readings predicted
    one move later.

See docs/sensors-and-baselines.md ("Bayesian STE in Problem 1").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optsample.checks import positive as _positive
from optsample.errors import ConfigError
from optsample.planning.infotaxis import mean_wind
from optsample.planning.protocol import PlanContext
from optsample.planning.ste import PosteriorSeeker, log_likelihood
from optsample.world.occupancy import OccupancyGrid

__all__ = ["impulse_shape", "PlumeSTEPlanner"]

_LOG_4PI = math.log(4.0 * math.pi)
_DT_MIN = 1e-6  # as the model's: samples this close to the release see nothing


def impulse_shape(rx: np.ndarray, ry: np.ndarray, age: np.ndarray, dispersion,
                  normalisation: str = "thesis") -> np.ndarray:
    """The impulse response (3.7) with ``C0 = 1`` at offsets ``rx, ry`` m from the advected
    release point (``x - x0 - Vx age``, ``y - y0 - Vy age``) and ``age = t - t0`` s, all
    broadcast together; zero where ``age <= 1e-6`` s (not released). ``dispersion``: ``(Dxx,
    Dyy, Dxy)`` m^2/s; ``normalisation``: the thesis's ``sqrt((4 pi)^3 age^3 det D)`` or the
    physical ``4 pi age sqrt(det D)`` (as :func:`optsample.models.impulse.advection_diffusion_2d`,
    which the tests check it against)."""
    dxx, dyy, dxy = (float(v) for v in dispersion)
    det = dxx * dyy - dxy * dxy
    age = np.asarray(age, dtype=float)
    live = age > _DT_MIN
    a = np.where(live, age, 1.0)
    quad = (dyy * rx * rx - 2.0 * dxy * rx * ry + dxx * ry * ry) / det
    if normalisation == "thesis":
        log_norm = 0.5 * (3.0 * _LOG_4PI + 3.0 * np.log(a) + math.log(det))
    else:
        log_norm = _LOG_4PI + np.log(a) + 0.5 * math.log(det)
    return np.where(live, np.exp(-log_norm - quad / (4.0 * a)), 0.0)


@dataclass(eq=False)
class PlumeSTEPlanner(PosteriorSeeker):
    """Bayesian STE on the analytic plume (module docstring).

    Parameters
    ----------
    no_fly : OccupancyGrid
        Where the formation's centre may go (the region less a margin).
    source_xy : (n_sources, 2) array
        Candidate source positions, m.
    t0 : (n_t0,) array
        Candidate release times, s.
    amounts : (n_amounts,) array
        Candidate amounts ``C0`` (the model's units), > 0.
    dispersion : (3,) array
        ``(Dxx, Dyy, Dxy)`` m^2/s, positive definite (the study's a-priori values).
    noise_std : float
        The sensors' noise standard deviation.
    speed : float, m/s.  dt : float, sampling time, s.
    rng : numpy Generator (the Monte-Carlo draws).
    normalisation : {"thesis", "physical"}, of (3.7).
    advect : bool
        True: the plume drifts with the measured wind (``advection-diffusion-2d``); False: no
        drift (``diffusion-2d``).
    step : float, m, one move (default: two no-fly cells).
    rel_error : float, relative model error (default 0.3).
    detection_limit : float or None.
    outlier_prob : float in [0, 1), outlier_density : float > 0 (see
        :func:`~optsample.planning.ste.log_likelihood`).
    n_draws : int, posterior draws for the information gain (default 256).
    commit_std : float, m (default 3).
    arrive_radius : float, m (default 0.25 step).
    negligible : float >= 0, noise stds below which a prediction counts as zero (default 1e-6).
    name : str
    """

    no_fly: OccupancyGrid
    source_xy: np.ndarray
    t0: np.ndarray
    amounts: np.ndarray
    dispersion: np.ndarray
    noise_std: float
    speed: float
    dt: float
    rng: np.random.Generator
    normalisation: str = "thesis"
    advect: bool = True
    step: float | None = None
    rel_error: float = 0.3
    detection_limit: float | None = None
    outlier_prob: float = 0.0
    outlier_density: float = 1.0
    n_draws: int = 256
    commit_std: float = 3.0
    arrive_radius: float | None = None
    negligible: float = 1e-6
    name: str = "ste"

    def __post_init__(self) -> None:
        if not isinstance(self.no_fly, OccupancyGrid):
            raise ConfigError(f"ste.no_fly must be an OccupancyGrid, got {type(self.no_fly).__name__}")
        xy = np.asarray(self.source_xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0 or not np.isfinite(xy).all():
            raise ConfigError(f"ste.source_xy must be (n, 2) finite positions with n >= 1, got "
                              f"shape {xy.shape}")
        self.source_xy = xy
        t0 = np.asarray(self.t0, dtype=float)
        if t0.ndim != 1 or t0.size == 0 or not np.isfinite(t0).all():
            raise ConfigError(f"ste.t0 must be a non-empty 1-D array of finite release times, got "
                              f"{self.t0!r}")
        self.t0 = t0
        a = np.asarray(self.amounts, dtype=float)
        if a.ndim != 1 or a.size == 0 or not (np.isfinite(a).all() and (a > 0).all()):
            raise ConfigError(f"ste.amounts must be a non-empty 1-D array of positive amounts, got "
                              f"{self.amounts!r}")
        self.amounts = a
        d = np.asarray(self.dispersion, dtype=float).reshape(-1)
        if d.size != 3 or not (np.isfinite(d).all() and d[0] > 0 and d[0] * d[1] - d[2] ** 2 > 0):
            raise ConfigError(f"ste.dispersion must be (Dxx, Dyy, Dxy) positive definite, got "
                              f"{self.dispersion!r}")
        self.dispersion = d
        if self.normalisation not in ("thesis", "physical"):
            raise ConfigError(f"ste.normalisation must be 'thesis' or 'physical', got "
                              f"{self.normalisation!r}")
        self._check_settings()
        if not (math.isfinite(self.negligible) and self.negligible >= 0):
            raise ConfigError(f"ste.negligible must be >= 0, got {self.negligible!r}")
        self.commit_std = _positive("ste.commit_std", self.commit_std)
        self.reset()

    def reset(self) -> None:
        """Uniform prior over (source, t0, amount); no move."""
        self._reset((len(self.source_xy), len(self.t0), len(self.amounts)))

    # ------------------------------------------------------------------ belief
    def shape(self, sensor_xy, t, wind) -> np.ndarray:
        """The plume with ``C0 = 1`` at sensors (k, 2) m at time(s) ``t`` (scalar or (k,)) s for
        every (source, t0): (k, n_sources, n_t0)."""
        s = np.atleast_2d(np.asarray(sensor_xy, dtype=float))
        tk = np.broadcast_to(np.asarray(t, dtype=float), (len(s),))
        age = tk[:, None, None] - self.t0[None, None, :]
        w = np.asarray(wind, dtype=float).reshape(2) if self.advect else np.zeros(2)
        rx = s[:, 0, None, None] - self.source_xy[None, :, 0, None] - w[0] * age
        ry = s[:, 1, None, None] - self.source_xy[None, :, 1, None] - w[1] * age
        return impulse_shape(rx, ry, age, self.dispersion, self.normalisation)

    def observe(self, sensor_xy, readings, t: float, wind=(0.0, 0.0)) -> None:
        """Bayes update with the readings (k,) of sensors at ``sensor_xy`` (k, 2) at time ``t``
        with the measured ``wind`` (2,) m/s."""
        y = np.asarray(readings, dtype=float).reshape(-1)
        ok = np.isfinite(y)
        if not ok.any():
            return
        y = y[ok]
        S = self.shape(np.atleast_2d(np.asarray(sensor_xy, dtype=float))[ok], t, wind)
        active = S.max(axis=0) * self.amounts.max() > self.negligible * self.noise_std
        if not active.any():
            return
        mean = S[:, active][:, :, None] * self.amounts[None, None, :]  # (k, n_active, n_amounts)
        settings = (self.noise_std, self.rel_error, self.detection_limit, self.outlier_prob,
                    self.outlier_density)
        inc = log_likelihood(y, mean, *settings) - log_likelihood(y, np.zeros((len(y), 1)), *settings)
        self.log_post[active] += inc
        self.log_post -= self.log_post.max()

    def release_summary(self) -> dict:
        """The estimate (the most probable position), the posterior mean of ``t0`` and the
        posterior geometric mean of ``C0`` (marginals), and the position's spread (m)."""
        p = self.posterior()
        x0, y0 = self.estimate()
        return {"x0": float(x0), "y0": float(y0), "t0": float(p.sum(axis=(0, 2)) @ self.t0),
                "C0": float(np.exp(p.sum(axis=(0, 1)) @ np.log(self.amounts))),
                "spread_m": self.spread()}

    def _predict(self, sens, draws, t: float, ctx) -> np.ndarray:
        wind = np.zeros(2) if ctx is None or not self.advect else mean_wind(ctx)
        src, ti, ai = draws
        age = t - self.t0[ti]  # (M,)
        rx = sens[:, None, :, 0] - self.source_xy[src, 0][None, :, None] - wind[0] * age[None, :, None]
        ry = sens[:, None, :, 1] - self.source_xy[src, 1][None, :, None] - wind[1] * age[None, :, None]
        return self.amounts[ai][None, :, None] * impulse_shape(rx, ry, age[None, :, None],
                                                               self.dispersion, self.normalisation)

    def _update(self, ctx: PlanContext) -> None:
        self.observe(np.asarray(ctx.sensor_xy, dtype=float).reshape(-1, 2),
                     ctx.concentration_at_agents, ctx.t, mean_wind(ctx) if self.advect else (0.0, 0.0))
