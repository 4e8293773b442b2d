"""Approximate (continuous) optimal designs: weights on candidates, D / A / E, local or ED.

Maximise ``Phi(F(w))``, ``F(w) = sum_i w_i M_i``, over the simplex, ``Phi`` a criterion of
:mod:`optsample.design.criteria` (a convex problem). ``method="multiplicative"`` (D, A:
Titterington 1976; Silvey, Titterington & Torsney 1978), ``"ipopt"`` (D, A, E; E as
``maximise t`` with ``F(w) - t I = L L^T``) or ``"auto"``: up to 1000 multiplicative steps, then
Ipopt if short of the tolerance and 200 multiplicative steps more to clear Ipopt's barrier residue
on the zero weights (E: Ipopt). Main names: :func:`approximate_design`, :class:`ApproximateDesign`.
Update rules and discussion: ``docs/static_designs.md``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from optsample.checks import positive
from optsample.design.criteria import (
    _batch,
    as_stack,
    check_criterion,
    check_weights,
    design_value,
    information,
    sensitivity,
)
from optsample.errors import ConfigError
from optsample.estimation import logdet_expression, logdet_spd

__all__ = ["ApproximateDesign", "approximate_design", "METHODS"]

#: Solvers of :func:`approximate_design`.
METHODS = ("auto", "multiplicative", "ipopt")


@dataclass(frozen=True, eq=False)
class ApproximateDesign:
    """An approximate design: weights on the candidates and its criterion.

    Attributes
    ----------
    weights : (m,) array
        ``w_i >= 0``, ``sum w_i = 1``.
    criterion : {"D", "A", "E"}
    value : float
        The criterion at ``weights`` (:func:`~optsample.design.design_value`, scaled parameters).
    information : (S, p, p) array
        ``F_s(w)`` per parameter sample (scaled parameters).
    method : {"multiplicative", "ipopt", "multiplicative+ipopt"}
        The solver that produced the weights.
    n_iter : int
        Iterations (multiplicative steps plus Ipopt iterations).
    success : bool
        Whether the solver met its tolerance.
    message : str
    """

    weights: np.ndarray
    criterion: str
    value: float
    information: np.ndarray
    method: str
    n_iter: int
    success: bool
    message: str

    def support(self, tol: float = 1e-6) -> np.ndarray:
        """Indices of the candidates with weight above ``tol`` times the largest weight."""
        return np.flatnonzero(self.weights > tol * float(self.weights.max()))


def _multiplicative(M: np.ndarray, w: np.ndarray, kind: str, tol: float, max_iter: int):
    for it in range(1, max_iter + 1):
        F = information(M, w)
        try:
            Finv = np.linalg.inv(F)
        except np.linalg.LinAlgError:
            return w, it, False, "the information matrix is singular at the start weights"
        d, bound = sensitivity(M, Finv, kind)
        gap = float(d.max() - bound)
        if gap <= tol * bound:
            return w, it, True, f"equivalence gap {gap:.3g} <= tol"
        if kind == "D":
            w = w * d / bound
        else:
            r = np.sqrt(np.maximum(d, 0.0))
            w = w * r / float(w @ r)
        w = w / w.sum()
    return w, max_iter, False, f"no convergence in {max_iter} multiplicative steps"


def _inner(kind: str, p: int) -> ca.Function:
    """SX function of the information matrix alone (cheap to differentiate twice); the NLP calls
    it on ``F = reshape(P w)``, so its derivatives in ``w`` are ``P^T (...) P`` products."""
    Fv = ca.SX.sym("F", p * p)
    F = ca.reshape(Fv, p, p)
    F = 0.5 * (F + F.T)
    if kind == "D":
        return ca.Function("neg_logdet", [Fv], [-logdet_expression(F)], ["F"], ["f"])
    if kind == "A":
        return ca.Function("trace_inv", [Fv], [ca.trace(ca.solve(F, ca.SX.eye(p)))], ["F"], ["f"])
    t = ca.SX.sym("t")
    rows, cols = np.tril_indices(p)
    Lv = ca.SX.sym("L", len(rows))
    L = ca.SX(p, p)
    for k, (r, c) in enumerate(zip(rows, cols)):
        L[int(r), int(c)] = Lv[k]
    R = F - t * ca.SX.eye(p) - ca.mtimes(L, L.T)
    res = ca.vertcat(*[R[int(r), int(c)] for r, c in zip(rows, cols)])
    return ca.Function("e_residual", [Fv, t, Lv], [res], ["F", "t", "L"], ["r"])


@functools.cache
def _ipopt_solver(kind: str, S: int, m: int, p: int, tol: float, max_iter: int):
    """The NLP of one criterion and size, built once per process (parameter: the stack)."""
    w = ca.MX.sym("w", m)
    P = ca.MX.sym("M", p * p, S * m)  # column s*m + i: vec(M_si)
    Fs = [ca.mtimes(P[:, s * m:(s + 1) * m], w) for s in range(S)]
    inner = _inner(kind, p)
    g = [ca.sum1(w) - 1]
    x = [w]
    if kind in ("D", "A"):
        f = sum(inner(F) for F in Fs) / S
    else:  # E: maximise t_s with F_s - t_s I = L_s L_s^T
        nl = p * (p + 1) // 2
        t = ca.MX.sym("t", S)
        Lv = ca.MX.sym("L", nl * S)
        x += [t, Lv]
        g += [inner(F, t[s], Lv[s * nl:(s + 1) * nl]) for s, F in enumerate(Fs)]
        f = -ca.sum1(t) / S
    nlp = {"x": ca.vertcat(*x), "p": ca.vec(P), "f": f, "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.max_iter": max_iter}
    return ca.nlpsol(f"design_{kind}", "ipopt", nlp, opts)


def _ipopt(M: np.ndarray, w0: np.ndarray, kind: str, tol: float, max_iter: int):
    S, m, p, _ = M.shape
    solver = _ipopt_solver(kind, S, m, p, tol, max_iter)
    # interior start: Ipopt moves weights at their bound 0 poorly
    w0 = (1 - 1e-3) * w0 + 1e-3 / m
    # one constant c brings the start's information to order one (the optimal weights are the
    # same for c M: D shifts by p log c, A scales by 1/c, E by c)
    c = float(np.mean(np.trace(information(M, w0), axis1=1, axis2=2))) / p
    M = M / (c if c > 0 else 1.0)
    P = np.concatenate([M[s].reshape(m, p * p).T for s in range(S)], axis=1)
    x0 = [w0]
    lbx = [np.zeros(m)]
    ubx = [np.ones(m)]
    n_g = 1
    if kind == "E":
        F = information(M, w0)
        rows, cols = np.tril_indices(p)
        ts, Ls = [], []
        for s in range(S):
            lam = np.linalg.eigvalsh(F[s])[0]
            t0 = 0.5 * lam if lam > 0 else lam - 1.0
            L = np.linalg.cholesky(F[s] - t0 * np.eye(p))
            ts.append(t0)
            Ls.append(L[rows, cols])
        x0 += [np.array(ts), np.concatenate(Ls)]
        lbx += [np.full(S, -np.inf), np.full(S * len(rows), -np.inf)]
        ubx += [np.full(S, np.inf), np.full(S * len(rows), np.inf)]
        n_g += S * len(rows)
    sol = solver(x0=np.concatenate(x0), p=P.reshape(-1, order="F"), lbx=np.concatenate(lbx),
                 ubx=np.concatenate(ubx), lbg=np.zeros(n_g), ubg=np.zeros(n_g))
    stats = solver.stats()
    w = np.maximum(np.asarray(sol["x"]).reshape(-1)[:m], 0.0)
    ok = bool(stats.get("success", False))
    return w / w.sum(), int(stats.get("iter_count", 0)), ok, str(stats.get("return_status", ""))


def approximate_design(M, criterion: str = "D", *, w0=None, method: str = "auto",
                       tol: float = 1e-10, max_iter: int = 3000) -> ApproximateDesign:
    """The approximate optimal design of candidates with information ``M``.

    Parameters
    ----------
    M : (m, p, p) or (S, m, p, p) array
        Candidate information (scaled parameters, :func:`~optsample.design.point_information`),
        per parameter sample for an ED design (criterion averaged over the samples).
    criterion : {"D", "A", "E"}
        Maximise ``log det F`` (D, eq. (6.4) as a log), minimise ``trace F^-1`` (A), maximise
        ``lambda_min F`` (E).
    w0 : (m,) array, optional
        Start weights (warm start); default uniform. Zero weights stay zero (multiplicative).
    method : {"auto", "multiplicative", "ipopt"}
        See the module docstring.
    tol : float
        Stopping tolerance: the relative equivalence gap (multiplicative), Ipopt's ``tol``.
    max_iter : int
        Iteration limit of the multiplicative algorithm (Ipopt: at most 500).

    Returns
    -------
    ApproximateDesign

    Raises
    ------
    ConfigError
        On a bad shape, criterion or method, or the multiplicative algorithm for E.

    Examples
    --------
    Quadratic regression on [-1, 1], ``f(x) = (1, x, x^2)``: the D-optimal design puts 1/3 on
    each of -1, 0 and 1.

    >>> import numpy as np
    >>> from optsample.design import approximate_design
    >>> x = np.linspace(-1, 1, 11)
    >>> f = np.column_stack([np.ones_like(x), x, x**2])
    >>> d = approximate_design(f[:, :, None] * f[:, None, :], "D")
    >>> x[d.support()].tolist(), np.round(d.weights[d.support()], 6).tolist()
    ([-1.0, 0.0, 1.0], [0.333333, 0.333333, 0.333333])
    """
    A = as_stack(M)
    kind = check_criterion(criterion)
    if method not in METHODS:
        raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
    if kind == "E" and method == "multiplicative":
        raise ConfigError("method 'multiplicative' solves D and A designs only; use 'ipopt' for E")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ConfigError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    positive("tol", tol)
    S, m, p, _ = A.shape
    w = np.full(m, 1.0 / m) if w0 is None else check_weights(w0, m, "w0")
    F0 = information(A, w)
    # singular: a unit-diagonal eigenvalue below 1e-14 (criteria._batch), or no Cholesky factor
    if kind != "E" and not (np.all(np.isfinite(_batch(F0, "D"))) and all(logdet_spd(F)[1] for F in F0)):
        raise ConfigError(f"the start design's information is singular: the candidates (or the "
                          f"start weights) do not identify all {p} parameters")
    if method == "multiplicative":
        w, n_iter, ok, msg = _multiplicative(A, w, kind, tol, max_iter)
        used = "multiplicative"
    elif method == "ipopt" or kind == "E":
        w, n_iter, ok, msg = _ipopt(A, w, kind, tol, min(max_iter, 500))
        used = "ipopt"
    else:
        w, n_iter, ok, msg = _multiplicative(A, w, kind, tol, min(max_iter, 1000))
        used = "multiplicative"
        if not ok:
            w, n2, ok, msg = _ipopt(A, w, kind, tol, 500)
            w, n3, ok3, msg3 = _multiplicative(A, w, kind, tol, 200)
            ok, msg = ok or ok3, msg if not ok3 else msg3
            n_iter, used = n_iter + n2 + n3, "multiplicative+ipopt"
    F = information(A, w)
    return ApproximateDesign(weights=w, criterion=kind, value=design_value(F, kind),
                             information=F, method=used, n_iter=int(n_iter), success=bool(ok),
                             message=msg)

