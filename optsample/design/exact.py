"""Exact designs of ``n`` points: rounding of an approximate design, then Fedorov exchange.

``F = sum_{j<n} M_{i_j}`` (a static network of ``n`` sensors). :func:`exact_design` rounds
(:func:`round_design`, Pukelsheim & Rieder 1992) and improves by :func:`exchange` (Fedorov 1972;
Wynn 1970); ``allowed`` restricts both to reachable points. See ``docs/static_designs.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from optsample.design.approximate import ApproximateDesign, approximate_design
from optsample.design.criteria import as_stack, check_criterion, design_value, utility
from optsample.errors import ConfigError

__all__ = ["ExactDesign", "exact_design", "round_design", "exchange"]


@dataclass(frozen=True, eq=False)
class ExactDesign:
    """An exact design of ``n`` candidates.

    Attributes
    ----------
    indices : (n,) int array
        The chosen candidates, sorted (repeats allowed unless the design was ``distinct``).
    criterion : {"D", "A", "E"}
    value : float
        The criterion of ``sum_j M_{indices_j}`` (plus ``ridge I`` when a ridge was given;
        averaged over parameter samples; scaled).
    start_indices : (n,) int array
        Where the exchange started (the rounded approximate design, or the given start).
    start_value : float
        The criterion there.
    n_exchanges : int
        Accepted swaps.
    approximate : ApproximateDesign or None
        The approximate design that was rounded (None when a start was given).
    """

    indices: np.ndarray
    criterion: str
    value: float
    start_indices: np.ndarray
    start_value: float
    n_exchanges: int
    approximate: ApproximateDesign | None = None


def round_design(weights, n: int, *, distinct: bool = False) -> np.ndarray:
    """Efficient rounding of ``weights`` to ``n`` points; ``(n,)`` sorted candidate indices.

    ``n_i = ceil((n - l / 2) w_i)`` on the ``l`` candidates with positive weight, then one point
    is added where ``n_i / w_i`` is smallest, or removed where ``(n_i - 1) / w_i`` is largest,
    until ``sum n_i = n`` (Pukelsheim & Rieder 1992). With ``distinct`` the ``n`` largest weights.
    """
    w = np.asarray(weights, dtype=float).reshape(-1)
    if not (isinstance(n, int | np.integer) and n >= 1):
        raise ConfigError(f"n must be an integer >= 1, got {n!r}")
    if distinct:
        if n > w.size:
            raise ConfigError(f"n = {n} distinct points need at least {n} candidates, got {w.size}")
        return np.sort(np.argsort(-w, kind="stable")[:n])
    sup = w > 1e-9 * w.max()
    ws = np.where(sup, w, 0.0)
    ws = ws / ws.sum()
    counts = np.where(sup, np.ceil((n - sup.sum() / 2.0) * ws), 0).astype(int)
    while counts.sum() < n:
        r = np.where(sup, counts / np.where(sup, ws, 1.0), np.inf)
        counts[int(np.argmin(r))] += 1
    while counts.sum() > n:
        r = np.where(counts > 0, (counts - 1) / np.where(sup, ws, 1.0), -np.inf)
        counts[int(np.argmax(r))] -= 1
    return np.repeat(np.arange(w.size), counts)


def exchange(M, start, criterion: str = "D", *, allowed=None, distinct: bool = False,
             ridge: float = 0.0, max_iter: int = 1000) -> ExactDesign:
    """Fedorov exchange from the exact design ``start``.

    Parameters
    ----------
    M : (m, p, p) or (S, m, p, p) array
        Candidate information (scaled parameters).
    start : (n,) int array
        Start design (candidate indices).
    criterion : {"D", "A", "E"}
    allowed : (m,) bool array, optional
        Candidates a swap may bring in (default: all).
    distinct : bool
        Never hold a candidate twice.
    ridge : float
        ``delta >= 0`` added to the diagonal of the (scaled) information: ranks designs that are
        all singular (fewer points than parameters) by ``log det(F + delta I)``.
    max_iter : int
        Swap limit.

    Returns
    -------
    ExactDesign
        Its ``value`` is never worse than ``start_value``.
    """
    A = as_stack(M)
    kind = check_criterion(criterion)
    S, m, p, _ = A.shape
    idx = np.asarray(start, dtype=int).reshape(-1).copy()
    if idx.size == 0 or np.any(idx < 0) or np.any(idx >= m):
        raise ConfigError(f"start must hold indices in [0, {m}), got {idx.tolist()}")
    if distinct and len(set(idx.tolist())) != idx.size:
        raise ConfigError(f"start repeats a candidate but distinct=True: {idx.tolist()}")
    ok = np.ones(m, bool) if allowed is None else np.asarray(allowed, dtype=bool).reshape(-1)
    if ok.size != m:
        raise ConfigError(f"allowed must have {m} entries, got {ok.size}")
    if not (np.isfinite(ridge) and ridge >= 0):
        raise ConfigError(f"ridge must be a finite number >= 0, got {ridge!r}")
    cand = np.flatnonzero(ok)
    R = float(ridge) * np.eye(p)
    A = A + (R / idx.size)[None, None]  # every design of idx.size points gets F + ridge I
    F = A[:, idx].sum(axis=1)  # (S, p, p)
    u = float(utility(F, kind))
    start_idx, start_val = np.sort(idx.copy()), design_value(F, kind)
    n_swaps = 0
    # a swap must improve by more than rounding: relative to the value, and for E (an eigenvalue,
    # resolved only to ~1e-16 of the largest) relative to the mean diagonal of F as well
    floor = float(np.mean(np.trace(F, axis1=1, axis2=2))) / p if kind == "E" else 1.0
    while n_swaps < max_iter and cand.size:
        best = (u, None, None)
        for j in range(idx.size):
            base = F - A[:, idx[j]]  # (S, p, p)
            trial = base[None] + np.swapaxes(A[:, cand], 0, 1)  # (c, S, p, p)
            val = utility(trial, kind)
            if distinct:
                val = np.where(np.isin(cand, np.delete(idx, j)) | (cand == idx[j]), -np.inf, val)
            c = int(np.argmax(val))
            if val[c] > best[0] and (not np.isfinite(best[0])
                                     or val[c] > best[0] + 1e-10 * max(floor, abs(best[0]))):
                best = (float(val[c]), j, int(cand[c]))
        if best[1] is None:
            break
        _, j, c = best
        idx[j] = c
        F = A[:, idx].sum(axis=1)  # recomputed, not updated: no drift from cancellation
        u = float(utility(F, kind))
        n_swaps += 1
    return ExactDesign(indices=np.sort(idx), criterion=kind, value=design_value(F, kind),
                       start_indices=start_idx, start_value=start_val, n_exchanges=n_swaps)


def exact_design(M, n: int, criterion: str = "D", *, allowed=None, distinct: bool = False,
                 start=None, w0=None, method: str = "auto", ridge: float = 0.0) -> ExactDesign:
    """An exact ``n``-point design: the approximate design rounded, then Fedorov exchange.

    Parameters
    ----------
    M, criterion, distinct, ridge
        As in :func:`exchange` (``M`` per parameter sample for an ED design).
    n : int
        Points (sensors, samples) in the design.
    allowed : (m,) bool array, optional
        Only these candidates may be used (e.g. :func:`~optsample.design.reachable`).
    start : (n,) int array, optional
        Start of the exchange instead of the rounded approximate design.
    w0, method
        Warm start and solver of the approximate design (:func:`approximate_design`).

    Returns
    -------
    ExactDesign

    Examples
    --------
    Four of nine points on [-1, 1] for a quadratic regression (D): the exchange keeps both ends.

    >>> import numpy as np
    >>> from optsample.design import exact_design
    >>> x = np.linspace(-1, 1, 9)
    >>> f = np.column_stack([np.ones_like(x), x, x**2])
    >>> d = exact_design(f[:, :, None] * f[:, None, :], 4, distinct=True)
    >>> sorted(x[d.indices].tolist()) in ([-1.0, -0.25, 0.25, 1.0], [-1.0, 0.0, 0.25, 1.0],
    ...                                   [-1.0, -0.25, 0.0, 1.0])
    True
    """
    A = as_stack(M)
    kind = check_criterion(criterion)
    S, m, p, _ = A.shape
    if not (isinstance(n, int | np.integer) and n >= 1):
        raise ConfigError(f"n must be an integer >= 1, got {n!r}")
    ok = np.ones(m, bool) if allowed is None else np.asarray(allowed, dtype=bool).reshape(-1)
    if ok.size != m:
        raise ConfigError(f"allowed must have {m} entries, got {ok.size}")
    if distinct and n > ok.sum():
        raise ConfigError(f"n = {n} distinct points need {n} allowed candidates, got {int(ok.sum())}")
    approx = None
    if start is None:
        sub = np.flatnonzero(ok)
        w_sub = None if w0 is None else np.asarray(w0, dtype=float).reshape(-1)[sub]
        approx = approximate_design(A[:, sub], kind, w0=w_sub, method=method)
        w = np.zeros(m)
        w[sub] = approx.weights
        approx = dataclasses.replace(approx, weights=w)
        start = round_design(w, n, distinct=distinct)
    res = exchange(A, start, kind, allowed=ok, distinct=distinct, ridge=ridge)
    return dataclasses.replace(res, approximate=approx)
