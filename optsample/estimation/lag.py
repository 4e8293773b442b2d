"""The sensor's first-order lag as a linear operator on the plume model's values (lag-aware fit).

Along each agent's samples, ``y_0 = u_0``, ``y_k = y_{k-1} + a_k (u_k - y_{k-1})`` with
``a_k = 1 - exp(-(t_k - t_{k-1}) / tau)``: ``y = L u``, ``L`` block lower triangular.
:class:`LagOperator` applies ``L`` as a filter (:meth:`LagOperator.apply`) without forming it
(:meth:`LagOperator.matrix` gives the dense ``L`` for checks). The lag-aware residual, Jacobian,
FIM and the treatment of dropped and censored readings: docs/estimation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.kernels import ValueJacobian

__all__ = ["LagOperator", "LagContext", "lag_operator", "lagged_fisher_information"]


@dataclass(frozen=True, eq=False)
class LagOperator:
    """The lag filter ``y = L u`` over ``n`` samples (rows in the order of the fit's data).

    Attributes
    ----------
    prev : (n,) int array
        Index of the same agent's previous sample, -1 for an agent's first one.
    a : (n,) float array
        The step's gain ``a_k = 1 - exp(-dt / tau)`` (1 at an agent's first sample).
    tau : float
        The time constant, s.
    """

    prev: np.ndarray
    a: np.ndarray
    tau: float

    def __post_init__(self) -> None:
        # each agent's sequence (rows in order), cut into runs of equal gain: a run is one
        # first-order filter (scipy.signal.lfilter, in C) started from the previous output
        n = self.prev.size
        head = np.flatnonzero(self.prev < 0)
        nxt = np.full(n, -1, dtype=int)
        has = self.prev >= 0
        nxt[self.prev[has]] = np.flatnonzero(has)
        runs = []
        for h in head:
            seq = [int(h)]
            while nxt[seq[-1]] >= 0:
                seq.append(int(nxt[seq[-1]]))
            seq = np.array(seq)
            a = self.a[seq[1:]]
            cut = np.flatnonzero(np.diff(a) != 0) + 1 if a.size else np.zeros(0, dtype=int)
            for part in np.split(np.arange(1, seq.size), cut):
                if part.size:
                    runs.append((seq[part], int(seq[part[0] - 1]), float(self.a[seq[part[0]]])))
        object.__setattr__(self, "_heads", head)
        object.__setattr__(self, "_runs", runs)

    @property
    def n(self) -> int:
        return int(self.prev.size)

    def apply(self, u: np.ndarray) -> np.ndarray:
        """``L u`` for ``u`` (n,) or (n, k): the lagged values, same shape."""
        u = np.asarray(u, dtype=float)
        if u.shape[0] != self.n:
            raise ConfigError(f"the lag operator has {self.n} samples, got an array of shape {u.shape}")
        if self.n == 0:
            return u.copy()
        from scipy.signal import lfilter  # imported here: scipy.signal takes ~1 s to import

        y = np.empty_like(u)
        y[self._heads] = u[self._heads]  # an agent's first sample: the lag starts at its input
        for rows, before, a in self._runs:  # y_k = (1 - a) y_{k-1} + a u_k from y[before]
            zi = ((1.0 - a) * y[before])[None, ...]
            y[rows] = lfilter([a], [1.0, -(1.0 - a)], u[rows], axis=0, zi=zi)[0]
        return y

    def matrix(self) -> np.ndarray:
        """The dense ``L`` (n, n) (for checks; a fit uses :meth:`apply`)."""
        return self.apply(np.eye(self.n))


def lag_operator(agent, t, tau: float) -> LagOperator:
    """The lag operator of samples taken by agents ``agent`` (n,) at times ``t`` (n,) s, lag time
    constant ``tau`` s (> 0). Each agent's samples must have increasing times in row order (a
    mission's rows are in time order); an agent's first sample starts its lag at its input."""
    agent = np.asarray(agent).reshape(-1)
    t = np.asarray(t, dtype=float).reshape(-1)
    if agent.size != t.size:
        raise ConfigError(f"agent and t must have one entry per sample, got {agent.size} and {t.size}")
    tau = float(tau)
    if not (math.isfinite(tau) and tau > 0):
        raise ConfigError(f"the lag's time constant must be a number > 0 s, got {tau!r}")
    n = agent.size
    prev = np.full(n, -1, dtype=int)
    a = np.ones(n)
    last: dict = {}
    for i in range(n):
        j = last.get(agent[i].item())
        if j is not None:
            dt = t[i] - t[j]
            if not dt > 0:
                raise ConfigError(f"agent {agent[i]}'s samples must move forward in time, got t = "
                                  f"{t[i]} after {t[j]}")
            prev[i] = j
            a[i] = 1.0 - math.exp(-dt / tau)  # as the sensor's own step
        last[agent[i].item()] = i
    return LagOperator(prev=prev, a=a, tau=tau)


class LagContext:
    """One lag-aware fit's evaluation of the stacked least-squares terms at ``z`` (the layout of
    the plain fit's per-sample terms, so its solver is used unchanged): ``[0.5 r^T r;
    vec((dr/dz)^T (dr/dz)); (dr/dz)^T r; sum (sw * prediction)^2]`` with ``r = sw (y - (L C)[rows])``.

    Parameters
    ----------
    model : PlumeModel
    q_all : (N, q_dim) every sample of the sequence (dropped ones included).
    lag : LagOperator over the N samples.
    rows : (N,) bool, the samples with a residual (n of them).
    y, sw : (n,) readings and 1 / sigma of those rows.
    s : (p,) parameter scale; wind : (wind_dim,) m/s.
    """

    __slots__ = ("model", "q_all", "lag", "rows", "y", "sw", "s", "wind", "_vj")

    def __init__(self, model, q_all, lag, rows, y, sw, s, wind):
        self.model, self.q_all, self.lag, self.rows = model, q_all, lag, rows
        self._vj = ValueJacobian(model, q_all, wind)
        self.y, self.sw, self.s, self.wind = y, sw, s, wind

    def predict(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """The lagged prediction ``(L C)[rows]`` (n,) and its sensitivities ``(L J)[rows]`` (n, p)."""
        c, jac = self._vj(theta)
        both = self.lag.apply(np.column_stack([c, jac]))[self.rows]
        return both[:, 0], both[:, 1:]

    def evaluate(self, z) -> np.ndarray:
        """The stacked terms at ``z`` (p,) scaled parameters."""
        pred, jac = self.predict(z * self.s)
        r = self.sw * (self.y - pred)
        g = -(self.sw[:, None] * jac) * self.s[None, :]  # dr/dz, (n, p)
        return np.concatenate([[0.5 * float(r @ r)], (g.T @ g).ravel(), g.T @ r,
                               [float(np.sum((self.sw * pred) ** 2))]])


def lagged_fisher_information(model, q_all, theta, lag: LagOperator, rows, *, noise_std: float,
                              wind=None) -> np.ndarray:
    """The Fisher information (6.2) of the lagged readings: ``(L J)[rows]^T (L J)[rows] /
    sigma^2`` (p, p), ``J = dC/dtheta`` at every sample ``q_all`` (N, q_dim) (dropped ones advance
    the lag), ``rows`` (N,) bool the readings that carry information, ``noise_std`` > 0."""
    q_all = model._q_array(q_all)
    rows = np.asarray(rows, dtype=bool).reshape(-1)
    if rows.size != lag.n or q_all.shape[0] != lag.n:
        raise ConfigError(f"q_all and rows must have {lag.n} entries (the lag operator's), got "
                          f"{q_all.shape[0]} and {rows.size}")
    sig = float(noise_std)
    if not (math.isfinite(sig) and sig > 0):
        raise ConfigError(f"noise_std must be a number > 0, got {noise_std!r}")
    p = model.n_params
    if not rows.any():
        return np.zeros((p, p))
    jac = lag.apply(ValueJacobian(model, q_all, wind)(model.check_theta(theta))[1])[rows] / sig
    F = jac.T @ jac
    return 0.5 * (F + F.T)
