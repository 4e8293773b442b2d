"""Estimators of Problem 2's rooms that wrap a plain one: a fit of the last seconds of samples only
(:class:`WindowedEstimator`), and fits of a model on the room's wall started from a search along
it (:class:`WallSearchEstimator`, the Chapter 8 surrogate of :mod:`optsample.models.surrogate`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["WindowedEstimator", "WallSearchEstimator"]


class WindowedEstimator:
    """An estimator that fits only the samples of the last ``window_s`` seconds (a *local* model
    in time and hence in space, Chapter 3's locally averaged plume), delegating to ``base``
    (an :class:`optsample.estimation.Estimator`). ``window_s = 0`` fits every sample, the
    thesis's (6.1). The mission's Fisher information (and J) still covers every sample."""

    def __init__(self, base, window_s: float) -> None:
        self.base = base
        self.window_s = float(window_s)

    def fit(self, q, y, theta0):
        q = np.asarray(q, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.window_s > 0 and len(y):
            keep = q[:, -1] >= q[:, -1].max() - self.window_s
            q, y = q[keep], y[keep]
        return self.base.fit(q, y, theta0)


class WallSearchEstimator:
    """Fits of a model on the room's wall (parameters ``(s, q0, background)``,
    :mod:`optsample.models.surrogate`) started from a search along the wall.

    At every fit the inlet's arc length ``s`` runs over the wall at ``step`` m; at each, ``q0``
    and ``background`` (linear) are solved by least squares (``q0, background >= 0``) on at most
    ``max_samples`` of the samples (evenly strided), and the best of these and of the warm start
    ``theta0`` (by the same cost) starts ``base.fit`` on every sample. Only the samples enter.
    """

    def __init__(self, base, model, step: float, max_samples: int = 600) -> None:
        from optsample.models.surrogate import Boundary

        self.base = base
        self.model = model
        self.wall = Boundary.of(model.options["boundary"])
        n = max(int(math.ceil(self.wall.perimeter / float(step))), 1)
        self.grid = np.arange(n) * (self.wall.perimeter / n)
        self.max_samples = int(max_samples)

    @staticmethod
    def linear(G: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Least squares ``y ~ q0 g + b`` with ``q0, b >= 0`` for every row ``g`` of ``G`` (K, n):
        ``q0`` (K,), ``b`` (K,), the residual sums of squares (K,). The unconstrained solution
        where it is feasible, else the better of the two edges (``q0 = 0`` or ``b = 0``)."""
        n = y.size
        gg, g1, gy = np.einsum("kn,kn->k", G, G), G.sum(axis=1), G @ y
        sy, yy = float(y.sum()), float(y @ y)
        det = gg * n - g1**2
        with np.errstate(divide="ignore", invalid="ignore"):
            q_free = np.where(det > 0, (gy * n - g1 * sy) / det, -1.0)
            b_free = np.where(det > 0, (gg * sy - g1 * gy) / det, -1.0)
            q_edge = np.where(gg > 0, np.maximum(gy / gg, 0.0), 0.0)
        b_edge = max(sy / n, 0.0)

        def rss(q0, b):
            return yy + q0**2 * gg + n * b**2 - 2 * q0 * gy - 2 * b * sy + 2 * q0 * b * g1

        cands = [(q_free, b_free), (q_edge, np.zeros_like(q_edge)),
                 (np.zeros_like(q_edge), np.full_like(q_edge, b_edge))]
        costs = np.array([np.where((q0 >= 0) & (b >= 0), rss(q0, b), np.inf) for q0, b in cands])
        pick = np.argmin(costs, axis=0)
        k = np.arange(len(gg))
        q0 = np.array([c[0] for c in cands])[pick, k]
        b = np.array([c[1] for c in cands])[pick, k]
        return q0, b, costs[pick, k]

    def search(self, q, y) -> np.ndarray:
        """The best ``(s, q0, background)`` on the search grid, ``(3,)``."""
        q = np.asarray(q, dtype=float)
        y = np.asarray(y, dtype=float)
        keep = np.isfinite(y) & np.all(np.isfinite(q), axis=1)
        q, y = q[keep], y[keep]
        from optsample.models.surrogate import wall_jet_profiles

        stride = max(1, int(math.ceil(len(y) / self.max_samples)))
        qs, ys = q[::stride], y[::stride]
        q0, b, rss = self.linear(wall_jet_profiles(self.model, qs[:, :2], self.grid), ys)
        k = int(np.argmin(rss))
        return np.array([self.grid[k], q0[k], b[k]])

    def fit(self, q, y, theta0):
        start = self.search(q, y)
        th0 = self.model.theta_array(theta0)
        q_ = np.asarray(q, dtype=float)
        y_ = np.asarray(y, dtype=float)
        keep = np.isfinite(y_) & np.all(np.isfinite(q_), axis=1)
        if np.sum((self.model.value(q_[keep], th0) - y_[keep]) ** 2) < np.sum(
                (self.model.value(q_[keep], start) - y_[keep]) ** 2):
            start = th0
        return self.base.fit(q, y, start)
