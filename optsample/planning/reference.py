"""Low-pass reference trajectory through a path's waypoints (thesis (6.9)-(6.11)).

Each segment filters a step from ``p0`` to ``p1`` through ``H(s) = 1 / (tau s + 1)`` (6.9):

    q_d(t)    = (p1 - p0) (1 - exp(-(t - t0) / tau)) + p0                    (6.10)
    qdot_d(t) = (p1 - p0) / tau * exp(-(t - t0) / tau)                       (6.11, corrected)

(the thesis's (6.11) lost the minus sign in the exponent, docs/thesis-notes.md).

Advance rule: when the reference comes within ``advance_radius`` of the current waypoint ``p1``,
a new segment starts from the reference's current position (so ``q_d`` is continuous; its velocity
jumps) towards the next waypoint. Since ``|q_d - p1| = |p1 - p0| exp(-(t - t0)/tau)``, the switch
happens at ``t0 + tau ln(|p1 - p0| / advance_radius)``, so the whole reference is a closed-form
function of time, precomputed here. After the last waypoint the reference converges to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from optsample.errors import ConfigError

__all__ = ["LowPassReference"]


@dataclass(frozen=True, eq=False)
class LowPassReference:
    """Reference q_d(t) through waypoints by the first-order low-pass filter (6.9)-(6.11).

    Parameters
    ----------
    waypoints : (m, 2) array in m; the first is the start position ``q_d(t_start)``.
    tau : float, filter time constant in s.
    advance_radius : float, m; move on to the next waypoint once ``|q_d - p1| <= advance_radius``.
    t_start : float, s.
    """

    waypoints: np.ndarray
    tau: float
    advance_radius: float
    t_start: float = 0.0
    segment_t0: np.ndarray = field(init=False, repr=False)
    segment_p0: np.ndarray = field(init=False, repr=False)
    segment_p1: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) < 1 or not np.isfinite(w).all():
            raise ConfigError(f"waypoints must be a finite (m >= 1, 2) array, got shape {w.shape}")
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ConfigError(f"tau must be > 0, got {self.tau}")
        if not (np.isfinite(self.advance_radius) and self.advance_radius > 0):
            raise ConfigError(f"advance_radius must be > 0, got {self.advance_radius}")
        if len(w) == 1:
            w = np.vstack([w, w])
        t0s, p0s, p1s = [], [], []
        t, q = float(self.t_start), w[0]
        for k in range(1, len(w)):
            p1 = w[k]
            t0s.append(t)
            p0s.append(q)
            p1s.append(p1)
            dist = float(np.hypot(*(p1 - q)))
            if k == len(w) - 1:
                break
            dt = self.tau * math.log(dist / self.advance_radius) if dist > self.advance_radius else 0.0
            q = p1 + (q - p1) * math.exp(-dt / self.tau)
            t += dt
        for name, arr in (("segment_t0", t0s), ("segment_p0", p0s), ("segment_p1", p1s)):
            a = np.array(arr, dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        w.setflags(write=False)
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "tau", float(self.tau))
        object.__setattr__(self, "advance_radius", float(self.advance_radius))

    @property
    def t_last_segment(self) -> float:
        """Time (s) at which the last segment (towards the final waypoint) starts."""
        return float(self.segment_t0[-1])

    def segment_index(self, t: float) -> int:
        """Index of the segment active at time t (0 before ``t_start``)."""
        return max(int(np.searchsorted(self.segment_t0, t, side="right")) - 1, 0)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, qdot_d) at time t: two (2,) arrays in m and m/s, (6.10) and corrected (6.11).

        Before ``t_start`` the reference rests at the first waypoint with zero velocity.
        """
        if t < self.t_start:
            return self.segment_p0[0].copy(), np.zeros(2)
        k = self.segment_index(t)
        p0, p1, t0 = self.segment_p0[k], self.segment_p1[k], self.segment_t0[k]
        e = math.exp(-(t - t0) / self.tau)
        return (p1 - p0) * (1.0 - e) + p0, (p1 - p0) / self.tau * e

    def position(self, t: float) -> np.ndarray:
        """q_d(t), (2,) m."""
        return self.evaluate(t)[0]

    def velocity(self, t: float) -> np.ndarray:
        """qdot_d(t), (2,) m/s."""
        return self.evaluate(t)[1]
