"""Candidate information matrices ``M_i`` of a static design, eq. (6.2), in scaled parameters.

:func:`point_information` (sample points), :func:`sensor_information` (fixed sensors sampling at
every time), ``(m, p, p)`` or, for ``S`` parameter samples (ED), ``(S, m, p, p)`` with one common
scale ``s`` (:func:`optsample.estimation.parameter_scale`). Why scaled: ``docs/static_designs.md``.
"""

from __future__ import annotations

import numpy as np

from optsample.errors import ConfigError
from optsample.estimation import parameter_scale
from optsample.estimation.fisher import noise_weights

__all__ = ["point_information", "sensor_information", "grid_points", "reachable"]


def _thetas(model, theta) -> np.ndarray:
    th = np.asarray(theta, dtype=float) if not isinstance(theta, dict) else model.theta_array(theta)
    if th.ndim == 1:
        th = th[None, :]
    if th.ndim != 2 or th.shape[1] != model.n_params:
        raise ConfigError(f"theta must be ({model.n_params},) or (S, {model.n_params}) "
                          f"(parameter samples), got shape {np.shape(theta)}")
    return np.array([model.check_theta(t) for t in th])


def point_information(model, q, theta, *, noise_std, wind=None, scale=None) -> np.ndarray:
    """Elementary information matrices of candidate sample points, eq. (6.2).

    Parameters
    ----------
    model : PlumeModel
    q : (m, q_dim) array
        Candidate sample points ``[x, y, t]`` (m, m, s).
    theta : (p,) array or dict, or (S, p) array
        Parameters of a local design, or ``S`` parameter samples (ED design).
    noise_std : float
        Measurement noise standard deviation (> 0).
    wind : (2,) array, optional
        Known wind (m/s).
    scale : (p,) array, optional
        Parameter scale ``s``; default :func:`~optsample.estimation.parameter_scale` at the
        (first) ``theta``.

    Returns
    -------
    (m, p, p) array, or (S, m, p, p) when ``theta`` is (S, p)
        ``s J_i^T J_i s / sigma^2`` per candidate (rank one).
    """
    return _information(model, model._q_array(q), 1, theta, noise_std, wind, scale)


def sensor_information(model, xy, times, theta, *, noise_std, wind=None, scale=None) -> np.ndarray:
    """Information matrices of fixed sensors, each sampling at every one of ``times``.

    Parameters
    ----------
    model : PlumeModel
    xy : (m, 2) array
        Candidate sensor positions (m).
    times : (K,) array
        Sampling times shared by every sensor (s), e.g. ``t_start + k Ts``, ``k < steps``.
    theta, noise_std, wind, scale
        As in :func:`point_information`.

    Returns
    -------
    (m, p, p) array, or (S, m, p, p)
        ``sum_k s J(x_i, y_i, t_k)^T J(x_i, y_i, t_k) s / sigma^2`` per sensor.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ConfigError(f"xy must be an (m, 2) array of sensor positions, got shape {xy.shape}")
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size == 0:
        raise ConfigError("times must hold at least one sampling time, got none")
    q = np.column_stack([np.repeat(xy, times.size, axis=0), np.tile(times, xy.shape[0])])
    return _information(model, q, times.size, theta, noise_std, wind, scale)


def _information(model, q, per: int, theta, noise_std, wind, scale) -> np.ndarray:
    """``sum_k s J_k^T J_k s / sigma^2`` over each run of ``per`` consecutive rows of ``q``."""
    ths = _thetas(model, theta)
    w = float(noise_weights(noise_std, 1)[0])
    s = parameter_scale(model, ths[0]) if scale is None else np.asarray(scale, float).reshape(-1)
    out = []
    for th in ths:
        J = (model.jacobian(q, th, wind) * s[None, :]).reshape(-1, per, model.n_params)
        out.append(w * np.einsum("mka,mkb->mab", J, J))
    M = np.array(out)
    return M[0] if np.ndim(theta) == 1 or isinstance(theta, dict) else M


def grid_points(x_range, y_range, n_x: int, n_y: int | None = None) -> np.ndarray:
    """``(n_x * n_y, 2)`` points of a regular grid over ``x_range x y_range`` (m), row-major."""
    n_y = n_x if n_y is None else n_y
    for name, n in (("n_x", n_x), ("n_y", n_y)):
        if not (isinstance(n, int | np.integer) and n >= 1):
            raise ConfigError(f"{name} must be an integer >= 1, got {n!r}")
    X, Y = np.meshgrid(np.linspace(*x_range, n_x), np.linspace(*y_range, n_y))
    return np.column_stack([X.ravel(), Y.ravel()])


def reachable(q, start, speed: float, t_start: float = 0.0) -> np.ndarray:
    """``(m,)`` bool: which candidate points ``(x, y, t)`` a sensor leaving ``start`` (m) at
    ``t_start`` (s) with at most ``speed`` (m/s) can be at: ``|xy - start| <= speed (t - t_start)``.

    Use it as the ``allowed`` mask of :func:`optsample.design.exact_design` to keep an exact
    design within what a formation can reach (each agent's own start gives its own mask).
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] < 3:
        raise ConfigError(f"q must be an (m, 3) array of [x, y, t], got shape {q.shape}")
    if not (np.isfinite(speed) and speed >= 0):
        raise ConfigError(f"speed must be a finite number >= 0 m/s, got {speed!r}")
    d = np.hypot(q[:, 0] - float(start[0]), q[:, 1] - float(start[1]))
    return d <= speed * np.maximum(q[:, 2] - float(t_start), 0.0) + 1e-12
