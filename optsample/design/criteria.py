"""Design criteria of weighted information matrices, averaged over parameter samples.

``M`` is an ``(S, m, p, p)`` stack (``S`` parameter samples, ``S = 1`` a local design; ``m``
candidates; scaled parameters) and ``F_s(w) = sum_i w_i M_si``. ``"D"``: ``mean_s log det F_s``
(maximise); ``"A"``: ``mean_s trace(F_s^-1)`` (minimise); ``"E"``: ``mean_s lambda_min(F_s)``
(maximise). All three make the approximate design problem convex.
"""

from __future__ import annotations

import numpy as np

from optsample.errors import ConfigError

__all__ = ["DESIGN_CRITERIA", "as_stack", "information", "design_value", "utility"]

#: The criteria of a design, and whether each is maximised.
DESIGN_CRITERIA = {"D": True, "A": False, "E": True}


def check_criterion(kind) -> str:
    """``kind`` if it is one of :data:`DESIGN_CRITERIA`; else ConfigError."""
    if kind not in DESIGN_CRITERIA:
        raise ConfigError(f"criterion must be one of {list(DESIGN_CRITERIA)}, got {kind!r}")
    return kind


def as_stack(M) -> np.ndarray:
    """``M`` as a finite, symmetric ``(S, m, p, p)`` float array (a ``(m, p, p)`` one gets S = 1).

    Raises
    ------
    ConfigError
        On a wrong shape or a non-finite entry.
    """
    A = np.asarray(M, dtype=float)
    if A.ndim == 3:
        A = A[None]
    if A.ndim != 4 or A.shape[2] != A.shape[3] or A.shape[1] == 0 or A.shape[2] == 0:
        raise ConfigError(f"candidate information must be an (m, p, p) or (S, m, p, p) array, "
                          f"got shape {np.shape(M)}")
    if not np.all(np.isfinite(A)):
        raise ConfigError("candidate information must be finite")
    return 0.5 * (A + np.swapaxes(A, 2, 3))


def check_weights(w, m: int, name: str = "weights") -> np.ndarray:
    """``w`` as ``(m,)`` weights ``>= 0`` summing to 1 (normalised); ConfigError otherwise."""
    w = np.asarray(w, dtype=float).reshape(-1)
    if w.size != m:
        raise ConfigError(f"{name} must have {m} entries (one per candidate), got {w.size}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ConfigError(f"{name} must be finite, >= 0 and not all zero")
    return w / w.sum()


def information(M: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``(S, p, p)``: ``F_s(w) = sum_i w_i M_si``."""
    return np.einsum("smab,m->sab", M, w)


def sensitivity(M: np.ndarray, Finv: np.ndarray, kind: str) -> tuple[np.ndarray, float]:
    """The equivalence theorem's sensitivity per candidate, averaged over the samples, and its
    bound at the optimum: ``trace(F^-1 M_i)`` and ``p`` (D), ``trace(F^-1 M_i F^-1)`` and
    ``trace(F^-1)`` (A); ``M (S, m, p, p)``, ``Finv (S, p, p)``."""
    S, _, p, _ = M.shape
    if kind == "D":
        return np.einsum("sab,smba->m", Finv, M) / S, float(p)
    bound = float(np.trace(Finv, axis1=1, axis2=2).mean())
    return np.einsum("sab,smba->m", Finv @ Finv, M) / S, bound


def _batch(F: np.ndarray, kind: str) -> np.ndarray:
    """Criterion of each matrix in ``F (..., p, p)``; singular: -inf (D), inf (A), <= 0 (E).

    D and A are computed on the unit-diagonal matrix ``G = S F S``, ``S = diag(F)^-1/2`` (as
    :func:`optsample.estimation.logdet_spd` does): ``log det F = log det G + sum log diag F``,
    ``trace F^-1 = sum_k (1 / mu_k) sum_i S_i^2 V_ik^2`` for ``G = V diag(mu) V^T``.
    """
    if kind == "E":
        return np.linalg.eigvalsh(F)[..., 0]
    diag = np.diagonal(F, axis1=-2, axis2=-1)
    good = np.all(diag > 0, axis=-1)
    sd = 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0))
    G = sd[..., :, None] * F * sd[..., None, :]
    mu, V = np.linalg.eigh(G)
    pos = good & np.all(mu > 1e-14, axis=-1)
    mu_s = np.where(mu > 0, mu, 1.0)
    if kind == "D":
        val = np.sum(np.log(mu_s), axis=-1) + np.sum(np.log(np.where(diag > 0, diag, 1.0)), axis=-1)
        return np.where(pos, val, -np.inf)
    val = np.sum(np.sum((sd[..., :, None] * V) ** 2, axis=-2) / mu_s, axis=-1)
    return np.where(pos, val, np.inf)


def design_value(F: np.ndarray, kind: str) -> float:
    """The criterion of ``F (S, p, p)`` averaged over the samples (the criterion's own sign)."""
    return float(np.mean(_batch(F, kind), axis=-1))


def utility(F: np.ndarray, kind: str) -> np.ndarray:
    """Larger-is-better form of the criterion over the last axes, averaged over axis ``-3``
    (the samples) of ``F (..., S, p, p)``."""
    v = np.mean(_batch(F, kind), axis=-1)
    return v if DESIGN_CRITERIA[kind] else -v
