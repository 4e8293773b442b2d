"""Analytic truth fields: the thesis's Problem 1 plume, written in plain numpy.

An independent implementation of eq. (3.7), not a call into ``optsample.models``, so that the
model Problem 1 fits and its truth agree by test, not by construction (docs/design.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError

__all__ = ["ImpulsePlumeField"]


@dataclass(frozen=True)
class ImpulsePlumeField:
    """The 2-D advection–diffusion impulse response (3.7) as a truth field with a uniform wind.

    Parameters
    ----------
    Dxx, Dyy, Dxy : float
        Dispersion tensor, m^2/s; must be positive definite.
    C0 : float
        Released amount (kg/m^3 in the thesis's units).
    x0, y0 : float
        Release position, m.
    t0 : float
        Release time, s.
    velocity : (2,) tuple
        Uniform wind ``(Vx, Vy)``, m/s.
    normalisation : {"thesis", "physical"}
        The thesis's prefactor ``sqrt((4 pi)^3 dt^3 det D)`` or the physical ``4 pi dt sqrt(det D)``.
    """

    Dxx: float
    Dyy: float
    Dxy: float
    C0: float
    x0: float
    y0: float
    t0: float
    velocity: tuple[float, float] = (0.0, 0.0)
    normalisation: str = "thesis"

    def __post_init__(self) -> None:
        det = self.Dxx * self.Dyy - self.Dxy**2
        if not (self.Dxx > 0 and det > 0):
            raise ConfigError(
                f"truth dispersion tensor must be positive definite, got Dxx={self.Dxx:g}, "
                f"Dyy={self.Dyy:g}, Dxy={self.Dxy:g} (det D = {det:g})")
        if self.normalisation not in ("thesis", "physical"):
            raise ConfigError(f"normalisation must be 'thesis' or 'physical', "
                              f"got {self.normalisation!r}")
        object.__setattr__(self, "velocity", (float(self.velocity[0]), float(self.velocity[1])))

    def concentration(self, xy: np.ndarray, t: float | np.ndarray) -> np.ndarray:
        """Concentration ``(n,)`` at points ``xy`` ``(n, 2)`` (m) and time(s) ``t`` (s)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        n = xy.shape[0]
        dt = np.asarray(t, dtype=float) - self.t0
        if dt.ndim == 0:  # one time for every point (a mission's step): no masks
            if not dt > 1e-6:
                return np.zeros(n)
            return self._released(xy[:, 0], xy[:, 1], np.full(n, dt))
        dt = np.broadcast_to(dt, (n,))
        live = dt > 1e-6
        out = np.zeros(n)
        if live.any():
            out[live] = self._released(xy[live, 0], xy[live, 1], dt[live])
        return out

    def _released(self, x: np.ndarray, y: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The impulse solution at points (x, y) (m) a time d > 0 (s) after the release."""
        det = self.Dxx * self.Dyy - self.Dxy**2
        rx = x - self.x0 - self.velocity[0] * d
        ry = y - self.y0 - self.velocity[1] * d
        quad = (self.Dyy * rx**2 - 2 * self.Dxy * rx * ry + self.Dxx * ry**2) / det
        if self.normalisation == "thesis":
            norm = np.sqrt((4 * math.pi) ** 3 * d**3 * det)
        else:
            norm = 4 * math.pi * d * math.sqrt(det)
        return self.C0 / norm * np.exp(-quad / (4 * d))

    def wind(self, xy: np.ndarray, t: float) -> np.ndarray:
        """Wind ``(n, 2)`` m/s at ``xy``: uniform."""
        n = np.atleast_2d(np.asarray(xy)).shape[0]
        out = np.empty((n, 2))
        out[:] = self.velocity
        return out

    def maximum(self, t: float) -> np.ndarray:
        """Where the concentration peaks at time ``t``: the advected release point, ``(2,)`` m."""
        dt = max(t - self.t0, 0.0)
        return np.array([self.x0 + self.velocity[0] * dt, self.y0 + self.velocity[1] * dt])
