"""Fisher information (6.2), the Cramér–Rao bound (6.3) and optimality criteria, numeric and symbolic.

Conventions
-----------
* The FIM of ``n`` samples with independent Gaussian noise of standard deviation ``sigma_i`` is
  ``F = sum_i C'(Q_i, theta) C'(Q_i, theta)^T / sigma_i^2`` (eq. (6.2)), plus a prior's
  information when one is given.
* Parameters differ by eight orders of magnitude (``C0 ~ 1e6``, ``D ~ 0.07``), so every
  factorisation here is done on the diagonally scaled matrix; in scaled parameters
  ``z = theta / s`` the FIM is ``diag(s) F diag(s)`` (:func:`scale_fim`), and
  ``log det`` changes by the constant ``2 sum(log s)``.
* Nothing here raises on a singular or rank-deficient FIM: log det is ``-inf`` (with
  ``ok=False``), the CRLB is ``inf`` for the parameters the samples cannot identify.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.kernels import fim_sum
from optsample.estimation.ldl import ldl
from optsample.estimation.prior import prior_information

__all__ = [
    "CRITERIA",
    "MAXIMISE",
    "fisher_information",
    "crlb",
    "criterion",
    "logdet_spd",
    "parameter_scale",
    "scale_fim",
    "fim_expression",
    "logdet_expression",
    "noise_weights",
    "fim_increment",
    "logdet_scaled",
]

#: Optimality criteria understood by :func:`criterion`.
CRITERIA = ("D", "A", "E", "ME")
#: Whether a criterion is to be maximised (True) or minimised (False).
MAXIMISE = {"D": True, "A": False, "E": True, "ME": False}
#: Relative eigenvalue (of the unit-diagonal scaled FIM) below which a direction counts as
#: unidentifiable (about 1e4 * machine epsilon times the dimension).
_RCOND = 1e-12


def noise_weights(noise_std, n: int) -> np.ndarray:
    """``1 / noise_std^2`` as an ``(n,)`` array; ``noise_std`` scalar or ``(n,)``, > 0.

    Raises
    ------
    ConfigError
        When ``noise_std`` is not positive and finite or has the wrong length.
    """
    sig = np.asarray(noise_std, dtype=float)
    if sig.ndim == 0:
        sig = np.full(n, float(sig))
    sig = sig.reshape(-1)
    if sig.size != n:
        raise ConfigError(f"noise_std must be a scalar or have {n} entries (one per sample), "
                          f"got {sig.size}")
    if not np.all(np.isfinite(sig) & (sig > 0)):
        bad = sig[~(np.isfinite(sig) & (sig > 0))][0]
        raise ConfigError(f"noise_std must be > 0 and finite, got {bad}")
    return 1.0 / sig**2


def fisher_information(model, q, theta, *, noise_std, wind=None, prior=None) -> np.ndarray:
    """Fisher information matrix of samples ``q`` at ``theta``, eq. (6.2).

    Parameters
    ----------
    model : PlumeModel
        The plume model (its exact AD Jacobian is used).
    q : (n, model.q_dim) array
        Sample points, rows ``[x, y, t]`` in m, m, s (eq. (3.10)).
    theta : (p,) array or dict
        Parameters in ``model.param_names`` order (eq. (3.9)).
    noise_std : float or (n,) array
        Measurement noise standard deviation (concentration units), > 0.
    wind : (2,) array, optional
        Known mean wind ``[Vx, Vy]`` in m/s.
    prior : Prior or (p, p) array, optional
        Prior information added to the samples' information.

    Returns
    -------
    (p, p) array
        ``F = J^T W J + prior``, ``J = dC/dtheta`` ``(n, p)``, ``W = diag(1 / noise_std^2)``;
        symmetric positive semi-definite, in units of ``1 / (theta_i theta_j)``
        (:func:`optsample.estimation.kernels.fim_sum`).

    Examples
    --------
    >>> import numpy as np
    >>> import optsample
    >>> model = optsample.plume_model("advection-diffusion-2d")
    >>> theta = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])
    >>> q = np.array([[75.0, 80.0, 300.0], [85.0, 80.0, 600.0], [80.0, 90.0, 900.0]])
    >>> F = optsample.fisher_information(model, q, theta, noise_std=0.1)
    >>> F.shape, bool(np.allclose(F, F.T))
    ((7, 7), True)

    Three samples cannot identify seven parameters: the FIM has rank 3 and a singular log det.

    >>> from optsample.estimation import parameter_scale, scale_fim
    >>> int(np.linalg.matrix_rank(scale_fim(F, parameter_scale(model, theta))))
    3
    """
    th = model.check_theta(theta)
    q = np.asarray(q, dtype=float)
    n = 0 if q.size == 0 else (q.reshape(1, -1) if q.ndim == 1 else q).shape[0]
    w = noise_weights(noise_std, n)
    p = model.n_params
    F = fim_sum(model, q.reshape(n, -1), th, np.sqrt(w), model._wind_array(wind)) if n else np.zeros((p, p))
    return 0.5 * (F + F.T) + prior_information(prior, p)


def fim_increment(model, q: np.ndarray, theta: np.ndarray, sqrt_w: np.ndarray,
                  wind: np.ndarray) -> np.ndarray | None:
    """The information (6.2) ``(p, p)`` of a few samples, for a running sum over a mission's
    steps: the numbers of :func:`fisher_information` (bit for bit), without its input checks and
    conversions, which cost more than the 4 samples of a step.

    Parameters
    ----------
    model : PlumeModel.
    q : (n, q_dim) float array of sample points (m, m, s).
    theta : (p,) float array, already checked (``model.check_theta``).
    sqrt_w : (n,) ``sqrt(noise_weights(noise_std, n))``, i.e. ``1 / sigma_i``.
    wind : (wind_dim,) float array, already checked.

    Returns
    -------
    (p, p) array, or None for no samples or a ``q`` of the wrong width (then call
    :func:`fisher_information`, which says what is wrong).
    """
    n, qd = q.shape
    if qd != model.q_dim or n == 0:
        return None
    F = fim_sum(model, q, theta, sqrt_w, wind)
    return 0.5 * (F + F.T)


def logdet_scaled(F: np.ndarray, s: np.ndarray) -> float:
    """``log det`` of ``F`` (p, p) in the parameters scaled by ``s`` (p,):
    ``logdet_spd(scale_fim(F, s))[0]``, ``-inf`` when that matrix is not positive definite."""
    return logdet_spd(scale_fim(F, s))[0]


def _as_square(F, name: str = "F") -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] != F.shape[1]:
        raise ConfigError(f"{name} must be a square (p, p) matrix, got shape {F.shape}")
    return 0.5 * (F + F.T)


def _unit_diagonal(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(scaled F with unit diagonal where the diagonal is > 0, the scale d = 1/sqrt(diag))."""
    diag = np.diag(F)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 0.0)
    return d[:, None] * F * d[None, :], d


def logdet_spd(F) -> tuple[float, bool]:
    """``log det F`` through a Cholesky factor of the diagonally scaled matrix.

    Parameters
    ----------
    F : (p, p) array
        Symmetric (it is symmetrised) matrix, e.g. a FIM.

    Returns
    -------
    value : float
        ``log det F = 2 sum(log diag(chol(S F S))) - 2 sum(log diag(S))`` with
        ``S = diag(1 / sqrt(diag F))``; ``-inf`` when F is not positive definite.
    ok : bool
        True when F is (numerically) positive definite.
    """
    F = _as_square(F)
    if F.shape[0] == 0:
        return 0.0, True
    diag = F.diagonal()
    # finite with a positive diagonal, tested in two reductions (NaN fails both comparisons; a
    # finite matrix whose sum overflows is looked at entry by entry): a mission calls this at
    # every step, where NumPy's per-call cost is most of the time
    if not (np.isfinite(F.sum()) and diag.min() > 0):
        if not np.isfinite(F).all() or (diag <= 0).any():
            return -np.inf, False
    d = 1.0 / np.sqrt(diag)
    try:
        L = np.linalg.cholesky(d[:, None] * F * d[None, :])
    except np.linalg.LinAlgError:
        return -np.inf, False
    piv = L.diagonal()
    if not piv.min() > 0:  # NaN fails too; a unit-diagonal matrix has pivots <= 1
        return -np.inf, False
    return float(2.0 * np.log(piv).sum() + np.log(diag).sum()), True


def crlb(F) -> np.ndarray:
    """Cramér–Rao lower bound ``F^-1`` (6.3); never raises on a singular F.

    Parameters
    ----------
    F : (p, p) array
        Fisher information (6.2).

    Returns
    -------
    (p, p) array
        The inverse of F when F is positive definite. Otherwise the pseudo-inverse, with the rows
        and columns of every parameter that has a component in F's (numerical) null space set to
        ``inf``: those parameters are not identifiable from the samples, their variance bound is
        infinite. Parameters outside the null space keep their finite bound ``e_i^T F^+ e_i``.
        Null space: eigenvalues of the unit-diagonal scaled F below ``1e-12`` times the largest.
    """
    F = _as_square(F)
    p = F.shape[0]
    if p == 0:
        return np.zeros((0, 0))
    if not np.all(np.isfinite(F)):
        return np.full((p, p), np.inf)
    Fs, d = _unit_diagonal(F)
    zero = d == 0  # zero information about this parameter
    lam, V = np.linalg.eigh(Fs)
    lam_max = max(float(lam.max()), 0.0)
    null = lam <= _RCOND * max(lam_max, 1.0) * p if lam_max > 0 else np.ones_like(lam, bool)
    keep = ~null
    inv_s = (V[:, keep] / lam[keep]) @ V[:, keep].T
    # A nearly unidentifiable parameter (tiny information) can overflow to inf here: that is the
    # bound's value in floating point, not an error, so no warning.
    with np.errstate(over="ignore"):
        cov = d[:, None] * inv_s * d[None, :]
    bad = zero.copy()
    if null.any():
        # parameter i is unidentifiable when the null space has a component along e_i
        comp = np.sum(V[:, null] ** 2, axis=1)
        bad |= comp > 1e-10
    cov[bad, :] = np.inf
    cov[:, bad] = np.inf
    return cov


def criterion(F, kind: str) -> float:
    """Scalar optimality criterion of a FIM.

    Parameters
    ----------
    F : (p, p) array
        Fisher information (6.2), possibly in scaled parameters (:func:`scale_fim`).
    kind : {"D", "A", "E", "ME"}
        * ``"D"``: ``log det F`` (eq. (6.4), as a log; Cholesky), maximise; ``-inf`` if F is
          not positive definite.
        * ``"A"``: ``trace(F^-1)``, the sum of the CRLB variances, minimise; ``inf`` if singular.
        * ``"E"``: smallest eigenvalue of F, maximise; 0 (or below) if singular.
        * ``"ME"`` (modified E): condition number ``lambda_max / lambda_min``, minimise;
          ``inf`` if singular.

        :data:`MAXIMISE` says which are maximised. A, E and ME depend on the parameters' units:
        apply them to a scaled FIM.

    Returns
    -------
    float
    """
    if kind not in CRITERIA:
        raise ConfigError(f"criterion kind must be one of {list(CRITERIA)}, got {kind!r}")
    F = _as_square(F)
    if kind == "D":
        return logdet_spd(F)[0]
    if F.shape[0] == 0:
        return 0.0
    if not np.all(np.isfinite(F)):
        return {"A": np.inf, "E": -np.inf, "ME": np.inf}[kind]
    if kind == "A":
        return float(np.trace(crlb(F)))
    lam = np.linalg.eigvalsh(F)
    if kind == "E":
        return float(lam[0])
    if lam[0] <= _RCOND * max(abs(lam[-1]), np.finfo(float).tiny):
        return np.inf
    return float(lam[-1] / lam[0])


def parameter_scale(model, theta) -> np.ndarray:
    """Positive scales ``s`` such that the scaled parameters ``z = theta / s`` are of order one.

    ``s_i = max(|theta_i|, typical_scale_i)``: the magnitude of the reference value, floored by
    the model's typical scale so that a parameter near zero (``Dxy``, a source at the origin) is
    not blown up.

    Parameters
    ----------
    model : PlumeModel
    theta : (p,) array or dict
        Reference parameters (e.g. the current estimate or the prior mean).

    Returns
    -------
    (p,) array, all > 0
    """
    th = model.theta_array(theta)
    typ = np.asarray(getattr(model, "typical_scale", np.ones(0)), dtype=float).reshape(-1)
    if typ.size != th.size:
        typ = np.ones(th.size)
    s = np.maximum(np.abs(th), np.abs(typ))
    return np.where(s > 0, s, 1.0)


def scale_fim(F, s) -> np.ndarray:
    """FIM in scaled parameters ``z = theta / s``: ``diag(s) F diag(s)``, ``(p, p)``."""
    F = _as_square(F)
    s = np.asarray(s, dtype=float).reshape(-1)
    if s.size != F.shape[0]:
        raise ConfigError(f"scale must have {F.shape[0]} entries, got {s.size}")
    return s[:, None] * F * s[None, :]


def fim_expression(model, q_sym, theta_sym, wind_sym, *, noise_std, scale):
    """Symbolic FIM of sample points ``q_sym`` in scaled parameters, eq. (6.2).

    Parameters
    ----------
    model : PlumeModel
    q_sym : casadi SX or MX, (n, q_dim)
        Sample points, one row ``[x, y, t]`` per sample (m, m, s).
    theta_sym : casadi SX/MX (p, 1), or (p,) numbers
        Parameters at which the FIM is evaluated (e.g. the current estimate, as a parameter).
    wind_sym : casadi SX/MX (wind_dim, 1), or numbers
        Known wind (m/s).
    noise_std : float, (n,) numbers, or a casadi scalar
        Measurement noise standard deviation.
    scale : (p,) numbers or casadi (p, 1)
        Parameter scale ``s`` (:func:`parameter_scale`); the result is ``diag(s) F diag(s)``.

    Returns
    -------
    casadi SX or MX, (p, p)
        ``sum_i s C'_i C'_i^T s / sigma_i^2``; symmetric by construction. Add the accumulated
        (scaled) FIM of earlier samples yourself.
    """
    p = model.n_params
    n = int(q_sym.shape[0])
    if int(q_sym.shape[1]) != model.q_dim:
        raise ConfigError(f"q_sym must be (n, {model.q_dim}) (rows = samples), got "
                          f"{q_sym.shape[0]}x{q_sym.shape[1]}")
    if n == 0:
        return ca.DM.zeros(p, p)
    jac_fn = model.jacobian_function
    mapped = jac_fn.map(n, "serial") if n > 1 else jac_fn
    _, g_row = mapped(q_sym.T, theta_sym, wind_sym)  # (1, n * p), sample-major blocks
    G = ca.reshape(g_row, p, n)  # column k: gradient of sample k
    if isinstance(scale, ca.MX | ca.SX):
        s = ca.reshape(scale, p, 1)
    else:
        s = np.asarray(scale, dtype=float).reshape(p, 1)
    G = G * ca.repmat(s, 1, n)
    if isinstance(noise_std, ca.MX | ca.SX):
        if noise_std.numel() == 1:
            return ca.mtimes(G, G.T) / noise_std**2
        w = 1.0 / ca.reshape(noise_std, 1, n) ** 2
    else:
        w = noise_weights(noise_std, n).reshape(1, n)
        if np.all(w == w[0, 0]):
            return ca.mtimes(G, G.T) * float(w[0, 0])
    return ca.mtimes(G * ca.repmat(w, p, 1), G.T)


def logdet_expression(F_sym, *, floor: float | None = None):
    """Symbolic ``log det F`` through an unrolled symbolic Cholesky (LDL^T) factorisation.

    ``F = L diag(d) L^T`` with unit lower-triangular ``L``; ``log det F = sum_j log d_j``
    (equivalently ``2 sum log diag(chol F)``). Written out entry by entry, so it works for SX and
    MX and never forms a cofactor expansion (``det``). Use on a scaled FIM (:func:`scale_fim`).

    Parameters
    ----------
    F_sym : casadi SX/MX (p, p)
        Symmetric matrix; only its lower triangle is read.
    floor : float, optional
        When given, each pivot is replaced by ``fmax(d_j, floor)``: the expression is then finite
        for every input (useful inside an optimiser that may visit a singular design). Without it,
        a non-positive pivot gives NaN (the value is then meaningless; check with
        :func:`logdet_spd`).

    Returns
    -------
    casadi SX/MX scalar
    """
    if isinstance(F_sym, np.ndarray):
        F_sym = ca.DM(F_sym)
    p = int(F_sym.shape[0])
    if p != int(F_sym.shape[1]):
        raise ConfigError(f"F_sym must be square, got {F_sym.shape[0]}x{F_sym.shape[1]}")
    _, dpiv = ldl(F_sym, floor=floor)
    logdet = 0
    for dj in dpiv:
        logdet = logdet + ca.log(dj)
    return logdet
