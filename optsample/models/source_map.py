"""Where a model's parameters put the source: :class:`SourceMap`."""

from __future__ import annotations

import numpy as np

from optsample.models.surrogate import Boundary, boundary_point

__all__ = ["SourceMap"]


class SourceMap:
    """Where a model's parameters put the source, for the seekers and the trust rule.

    ``x0, y0`` map to themselves; a model on the wall puts the source at ``B(s)`` with
    ``cov(x0, y0) = t cov(s) t^T`` (delta method, ``t = dB/ds``). ``names``: the parameters as the
    seekers see them (``x0, y0`` and the rest).
    """

    def __init__(self, model) -> None:
        self.model = model
        names = tuple(model.param_names)
        self.wall = None
        if "boundary" in (model.options or {}) and "s" in names:
            self.wall = Boundary.of(model.options["boundary"])
            self._is = names.index("s")
            rest = tuple(n for n in names if n != "s")
            self.names = ("x0", "y0") + rest
            self._rest = [names.index(n) for n in rest]
        else:
            self.names = names

    @property
    def identity(self) -> bool:
        """True for a model with ``x0, y0`` of its own."""
        return self.wall is None

    def position(self, theta) -> np.ndarray:
        """The source ``(x0, y0)`` of ``theta``, (2,) m."""
        th = np.asarray(theta, dtype=float).reshape(-1)
        if self.identity:
            return np.array([th[self.names.index("x0")], th[self.names.index("y0")]])
        return boundary_point(self.wall, np.array([th[self._is]]))[0][0]

    def transform(self, theta, covariance) -> tuple[np.ndarray, np.ndarray]:
        """``theta`` and its covariance in :attr:`names`' order: ``(q,)``, ``(q, q)``."""
        th = np.asarray(theta, dtype=float).reshape(-1)
        cov = np.asarray(covariance, dtype=float)
        if self.identity:
            return th, cov
        k = int(self.wall.locate(th[self._is])[1])
        J = np.zeros((len(self.names), len(th)))
        J[:2, self._is] = self.wall.tangents[k]
        for row, i in enumerate(self._rest, start=2):
            J[row, i] = 1.0
        return np.concatenate([self.position(th), th[self._rest]]), J @ cov @ J.T
