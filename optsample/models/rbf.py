"""Gaussian radial basis functions on a uniform grid of centres, eqs. (8.9)-(8.12).

``f(lambda) = phi(lambda)^T Theta`` (8.9) with Gaussian bases (8.10) on a tensor grid of centres,
each coordinate measured in its own centre spacing (one width ``sigma`` for all), fitted by linear
least squares (8.11)-(8.12). ``phi`` is a Kronecker product of one factor per coordinate, which
keeps gridded fits and CasADi expressions cheap. Coefficients in C order (as ``np.kron``).
Main names: :class:`GaussianGrid`, :func:`fit_lstsq`, :func:`fit_gridded`; see ``docs/models.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from optsample.checks import positive
from optsample.errors import ConfigError

__all__ = ["GaussianGrid", "RbfFit", "fit_lstsq", "fit_gridded"]


@dataclass(frozen=True)
class GaussianGrid:
    """Centres on a uniform grid and one Gaussian width, eq. (8.10).

    Attributes
    ----------
    lo, hi : tuples of float, one per coordinate
        First and last centre of each coordinate.
    n : tuple of int
        Centres per coordinate (``n_i >= 2``), ``m = prod(n)``.
    sigma : float
        Width of every Gaussian in units of the centre spacing (> 0).
    normalised : bool
        False: ``Gamma_j = 1``. True: ``Gamma`` the sum of all the Gaussians at ``lambda`` (a
        partition of unity, each factor normalised by its own sum; ``docs/models.md``).
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    n: tuple[int, ...]
    sigma: float
    normalised: bool = False

    def __post_init__(self) -> None:
        lo, hi, n = tuple(map(float, self.lo)), tuple(map(float, self.hi)), tuple(map(int, self.n))
        if not (len(lo) == len(hi) == len(n) >= 1):
            raise ConfigError(f"RBF grid: lo, hi and n must have one entry per coordinate, got "
                              f"{len(lo)}, {len(hi)}, {len(n)}")
        for i in range(len(n)):
            if n[i] < 2 or not hi[i] > lo[i]:
                raise ConfigError(f"RBF grid coordinate {i}: expected n >= 2 and hi > lo, got "
                                  f"n={n[i]}, lo={lo[i]}, hi={hi[i]}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "sigma", positive("RBF grid sigma (centre spacings)", self.sigma))

    @property
    def dim(self) -> int:
        """Number of coordinates."""
        return len(self.n)

    @property
    def size(self) -> int:
        """Number of bases ``m``."""
        return int(np.prod(self.n))

    @property
    def spacing(self) -> np.ndarray:
        """Centre spacing of each coordinate, ``(dim,)``."""
        return (np.array(self.hi) - np.array(self.lo)) / (np.array(self.n) - 1)

    def centres(self) -> np.ndarray:
        """All centres ``kappa_j``, ``(m, dim)``, C order."""
        axes = [np.linspace(self.lo[i], self.hi[i], self.n[i]) for i in range(self.dim)]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.column_stack([g.ravel() for g in mesh])

    def factor(self, i: int, values):
        """Factor vectors of coordinate ``i``: ``exp(-(u_i - k)^2 / sigma^2)``, k = 0..n_i-1.

        ``values`` a numpy array ``(N,)`` gives ``(N, n_i)``; a CasADi scalar gives an
        ``(n_i, 1)`` column of the same type.
        """
        h = float(self.spacing[i])
        k = np.arange(self.n[i], dtype=float)
        s2 = self.sigma**2
        if isinstance(values, (ca.SX, ca.MX, ca.DM)):
            u = (values - self.lo[i]) / h
            g = ca.exp(-((u - ca.DM(k)) ** 2) / s2)
            return g / ca.sum1(g) if self.normalised else g
        u = (np.asarray(values, dtype=float).reshape(-1, 1) - self.lo[i]) / h
        g = np.exp(-((u - k) ** 2) / s2)
        return g / g.sum(axis=1, keepdims=True) if self.normalised else g

    def design_matrix(self, lam: np.ndarray) -> np.ndarray:
        """The regressors ``Phi`` of (8.12): ``(N, m)`` rows ``phi(lambda_k)^T``; ``lam`` ``(N, dim)``."""
        lam = np.asarray(lam, dtype=float)
        if lam.ndim != 2 or lam.shape[1] != self.dim:
            raise ConfigError(f"lambda must be an (N, {self.dim}) array, got shape {lam.shape}")
        out = np.ones((lam.shape[0], 1))
        for i in range(self.dim):
            g = self.factor(i, lam[:, i])
            out = (out[:, :, None] * g[:, None, :]).reshape(lam.shape[0], -1)
        return out

    def contract(self, theta: np.ndarray, fixed: dict[int, float]) -> np.ndarray:
        """Sum the coordinates in ``fixed`` (index -> value) out of ``theta``, numerically.

        Returns the coefficient tensor of the remaining coordinates, shape ``n`` without the fixed
        entries: ``f(lambda) = sum_k T[k] prod_i g_i(lambda_i)[k_i]`` over the remaining ones.
        """
        t = np.asarray(theta, dtype=float).reshape(self.n)
        for i in sorted(fixed, reverse=True):
            g = self.factor(i, np.array([fixed[i]]))[0]
            t = np.tensordot(t, g, axes=([i], [0]))
        return t


@dataclass(frozen=True, eq=False)
class RbfFit:
    """A least-squares RBF fit, eqs. (8.11)-(8.12).

    Attributes
    ----------
    grid : GaussianGrid
    theta : (m,) array
        ``Theta_hat = (Phi^T Phi + alpha I)^-1 Phi^T Y``.
    ridge : float
        ``alpha`` relative to the mean diagonal of ``Phi^T Phi`` (0: the plain (8.12)).
    condition : float
        2-norm condition number of ``Phi^T Phi`` before the ridge (``inf`` when singular).
    condition_ridged : float
        The same of ``Phi^T Phi + alpha I``, the matrix actually solved.
    n_data : int
        Rows of ``Phi``.
    """

    grid: GaussianGrid
    theta: np.ndarray
    ridge: float
    condition: float
    condition_ridged: float
    n_data: int


def _solve(grid: GaussianGrid, a: np.ndarray, b: np.ndarray, ridge: float, n_data: int) -> RbfFit:
    if not (math.isfinite(ridge) and ridge >= 0):
        raise ConfigError(f"ridge must be >= 0, got {ridge}")
    ev = np.linalg.eigvalsh(a)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
    alpha = ridge * float(np.trace(a)) / a.shape[0]
    theta = scipy.linalg.solve(a + alpha * np.eye(a.shape[0]), b, assume_a="pos")
    lo = ev[0] + alpha
    cond_r = float((ev[-1] + alpha) / lo) if lo > 0 else math.inf
    return RbfFit(grid=grid, theta=theta, ridge=float(ridge), condition=cond,
                  condition_ridged=cond_r, n_data=n_data)


def fit_lstsq(grid: GaussianGrid, lam: np.ndarray, y: np.ndarray, *, ridge: float = 0.0,
              weights: np.ndarray | None = None) -> RbfFit:
    """Least-squares coefficients from scattered data, eqs. (8.11)-(8.12).

    Parameters
    ----------
    grid : GaussianGrid
    lam : (N, dim) array
        Regressor points ``lambda_k``.
    y : (N,) array
        Observations ``Pi_1(lambda_k)``.
    ridge : float
        Tikhonov term ``alpha = ridge * trace(Phi^T Phi) / m`` added to the normal equations.
    weights : (N,) array, optional
        Row weights ``w_k`` (minimise ``sum w_k^2 |y_k - phi_k^T Theta|^2``).
    """
    phi = grid.design_matrix(lam)
    y = np.asarray(y, dtype=float).reshape(-1)
    if y.size != phi.shape[0]:
        raise ConfigError(f"y must have {phi.shape[0]} entries, got {y.size}")
    if weights is not None:
        w = np.asarray(weights, dtype=float).reshape(-1)
        phi, y = phi * w[:, None], y * w
    return _solve(grid, phi.T @ phi, phi.T @ y, ridge, phi.shape[0])


def fit_gridded(grid: GaussianGrid, axes: Sequence[np.ndarray], fields: Sequence[np.ndarray],
                params: np.ndarray, *, ridge: float = 0.0,
                weights: Sequence[float] | None = None) -> RbfFit:
    """Least-squares coefficients (8.12) for runs sampled on one common grid of the first coordinates.

    The same normal equations as :func:`fit_lstsq` on all the points, assembled per run as
    Kronecker products without forming ``Phi``.

    Parameters
    ----------
    grid : GaussianGrid
    axes : sequence of 1-D arrays
        Sample values of the first ``len(axes)`` coordinates (shared by all runs).
    fields : sequence of arrays of shape ``tuple(len(a) for a in axes)``
        Observations of each run on that grid (``fields[r][i, j] at axes[0][i], axes[1][j]``).
    params : (n_runs, dim - len(axes)) array
        The run's values of the remaining coordinates.
    ridge : float
        See :func:`fit_lstsq`.
    weights : (n_runs,) sequence, optional
        A weight per run (every row of run ``r`` weighted by ``weights[r]``).
    """
    p = len(axes)
    params = np.asarray(params, dtype=float).reshape(len(fields), grid.dim - p)
    gs = [grid.factor(i, np.asarray(axes[i], dtype=float)) for i in range(p)]
    w = np.ones(len(fields)) if weights is None else np.asarray(weights, dtype=float)
    # sum over runs of w_r^2 (kron of the run's factors) outer itself
    rest = []
    for r in range(len(fields)):
        v = np.ones(1)
        for i in range(p, grid.dim):
            v = np.kron(v, grid.factor(i, params[r, i - p : i - p + 1])[0])
        rest.append(v)
    rest = np.array(rest)
    gram_rest = (rest * (w**2)[:, None]).T @ rest
    a = np.ones((1, 1))
    for g in gs:
        a = np.kron(a, g.T @ g)
    a = np.kron(a, gram_rest)
    b = np.zeros(grid.size)
    m_space = int(np.prod([g.shape[1] for g in gs]))
    for r, f in enumerate(fields):
        t = np.asarray(f, dtype=float)
        for g in gs:  # contract each sampled coordinate with its factor matrix
            t = np.tensordot(t, g, axes=([0], [0]))
        b += w[r] ** 2 * np.kron(t.reshape(m_space), rest[r])
    n_data = len(fields) * int(np.prod([len(x) for x in axes]))
    return _solve(grid, a, b, ridge, n_data)
