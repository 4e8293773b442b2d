"""Robust D-optimal criteria over a set of parameter samples: ED (expected) and maximin.

The robust criteria evaluate the FIM (6.2) at ``S`` parameter samples ``theta_1 .. theta_S`` (the
first the estimate) and combine the log dets, all in the scale of the current estimate: ED, their
mean (:func:`robust_value`, :func:`robust_expression`), or maximin, their minimum (smoothed,
:func:`softmin`, inside gradient methods). Samples come from the fit's covariance
(:func:`laplace_samples` of fixed :func:`standard_draws`, antithetic pairs) or a user's prior.
The discussion is in docs/robust.md.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError
from optsample.estimation.fisher import logdet_expression, logdet_spd, parameter_scale

__all__ = [
    "ROBUST_CRITERIA",
    "standard_draws",
    "laplace_samples",
    "robust_value",
    "softmin",
    "robust_expression",
]

#: The criteria a robust planner understands: "local" (at the estimate only), "ED", "maximin".
ROBUST_CRITERIA = ("local", "ED", "maximin")


def standard_draws(n_samples: int, n_params: int, seed: int = 0) -> np.ndarray:
    """Standard-normal draws for :func:`laplace_samples`: ``(n_samples, n_params)``.

    Row 0 is zero (the estimate itself); the others come in antithetic pairs ``+z, -z`` drawn from
    ``numpy.random.default_rng(seed)``. ``n_samples`` must be odd (1 + 2 m) or 1.
    """
    n_samples = int(n_samples)
    if n_samples < 1 or n_samples % 2 == 0:
        raise ConfigError(f"n_samples must be an odd integer >= 1 (the estimate plus antithetic "
                          f"pairs), got {n_samples}")
    m = (n_samples - 1) // 2
    z = np.random.default_rng(int(seed)).standard_normal((m, int(n_params)))
    return np.vstack([np.zeros((1, int(n_params))), z, -z])


def laplace_samples(model, theta, covariance, draws: np.ndarray, *, scale=None,
                    max_rel_std: float = 1.0) -> np.ndarray:
    """Parameter samples from the Laplace approximation ``N(theta, covariance)``.

    Parameters
    ----------
    model : PlumeModel
        Gives the admissible set (:meth:`~optsample.models.PlumeModel.is_admissible`).
    theta : (p,) array
        The estimate (3.9).
    covariance : (p, p) array
        Its covariance (the inverse FIM, (6.3)); non-finite entries (an unidentified parameter)
        count as the cap below.
    draws : (S, p) array
        Standard-normal draws, e.g. :func:`standard_draws`.
    scale : (p,) array, optional
        Parameter scale ``s`` (default :func:`~optsample.estimation.parameter_scale` at theta).
    max_rel_std : float
        Cap on each parameter's standard deviation in units of its scale (default 1: a parameter
        known to no better than 100 % is sampled as if known to 100 %, so that a singular
        covariance does not put samples at infinity).

    Returns
    -------
    (S, p) array
        ``theta + s * (L z_k)``; a sample outside the admissible set (e.g. ``det D <= 0``) is
        replaced by ``theta``. Row k uses ``draws[k]``.
    """
    th = np.asarray(theta, dtype=float).reshape(-1)
    p = th.size
    z = np.asarray(draws, dtype=float)
    if z.ndim != 2 or z.shape[1] != p:
        raise ConfigError(f"draws must be (S, {p}), got shape {z.shape}")
    positive("max_rel_std", max_rel_std)
    s = parameter_scale(model, th) if scale is None else np.asarray(scale, dtype=float).reshape(p)
    cov = np.asarray(covariance, dtype=float).reshape(p, p)
    cs = cov / np.outer(s, s)
    cap = float(max_rel_std) ** 2
    bad = ~np.isfinite(np.diag(cs)) | (np.diag(cs) > cap)
    cs = np.where(np.isfinite(cs), cs, 0.0)
    # a parameter with no (or too little) information: sampled independently at the cap
    cs[bad, :] = 0.0
    cs[:, bad] = 0.0
    cs[bad, bad] = cap
    cs = 0.5 * (cs + cs.T)
    lam, V = np.linalg.eigh(cs)
    L = V * np.sqrt(np.clip(lam, 0.0, None))[None, :]  # L L^T = cs (positive semi-definite part)
    out = th[None, :] + (z @ L.T) * s[None, :]
    for k in range(out.shape[0]):
        if not model.is_admissible(out[k]):
            out[k] = th
    return out


def softmin(values, beta: float) -> float:
    """Smoothed minimum ``-(1/beta) log((1/S) sum exp(-beta v))``, computed stably; ``-inf`` if any
    value is ``-inf``. Lies in ``[min v, min v + log(S) / beta]`` and never exceeds the mean."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 0:
        raise ConfigError("softmin needs at least one value")
    positive("smoothing", beta)
    m = float(np.min(v))
    if not np.isfinite(m):
        return m
    return m - float(np.log(np.mean(np.exp(-beta * (v - m))))) / beta


def robust_value(F_samples, kind: str, *, smoothing: float | None = None) -> float:
    """The robust criterion of FIMs at the samples (numeric).

    Parameters
    ----------
    F_samples : (S, p, p) array
        Scaled Fisher information at each parameter sample (same scale for all).
    kind : {"local", "ED", "maximin"}
        "local": log det of the first sample's FIM (the estimate); "ED": mean of log det;
        "maximin": the minimum (or its smoothed form when ``smoothing`` is given).

    Returns
    -------
    float (``-inf`` when a FIM that enters is singular).
    """
    if kind not in ROBUST_CRITERIA:
        raise ConfigError(f"criterion must be one of {list(ROBUST_CRITERIA)}, got {kind!r}")
    F = np.asarray(F_samples, dtype=float)
    if F.ndim != 3 or F.shape[1] != F.shape[2]:
        raise ConfigError(f"F_samples must be (S, p, p), got shape {F.shape}")
    lds = np.array([logdet_spd(Fk)[0] for Fk in F])
    if kind == "local":
        return float(lds[0])
    if kind == "ED":
        return float(np.mean(lds))
    if smoothing is None:
        return float(np.min(lds))
    return softmin(lds, smoothing)


def robust_expression(F_samples: list, kind: str, *, smoothing: float = 10.0,
                      floor: float | None = None):
    """The robust criterion as a CasADi expression (for the planners' graphs).

    Parameters
    ----------
    F_samples : list of casadi SX/MX (p, p)
        Scaled FIMs at the samples; the first is at the estimate.
    kind : {"local", "ED", "maximin"}
        "maximin" is the smoothed minimum with ``smoothing`` beta (docs/robust.md); an NLP wanting the
        exact minimum uses the per-sample log dets (``robust_expression(..., "ED")`` is their mean)
        with an epigraph variable instead.
    floor : float, optional
        Passed to :func:`~optsample.estimation.logdet_expression` (finite for every input).

    Returns
    -------
    (J, lds) : casadi scalar, list of casadi scalars (the per-sample log dets)
    """
    if kind not in ROBUST_CRITERIA:
        raise ConfigError(f"criterion must be one of {list(ROBUST_CRITERIA)}, got {kind!r}")
    if not F_samples:
        raise ConfigError("F_samples must hold at least one FIM")
    lds = [logdet_expression(Fk, floor=floor) for Fk in F_samples]
    S = len(lds)
    if kind == "local":
        return lds[0], lds
    if kind == "ED":
        return sum(lds) / S, lds
    positive("smoothing", smoothing)
    # stable form: shift by the estimate's log det (any shift gives the same value)
    ref = lds[0]
    acc = sum(ca.exp(-smoothing * (ld - ref)) for ld in lds) / S
    return ref - ca.log(acc) / smoothing, lds
