"""Trust-region Gauss–Newton and Levenberg–Marquardt for a box-bounded least-squares objective.

Objective in, result record out (the shape of ``scipy.optimize``): :func:`least_squares` sees
``z -> Evaluation(cost, hessian, gradient, info)`` with ``hessian`` the Gauss–Newton ``J^T J``,
box bounds and an admissibility test, and returns an :class:`LsqResult`. Methods
``"gauss-newton"`` (trust region, :func:`trust_region_step`) and ``"levenberg-marquardt"``
(Nielsen's damping update); details in docs/estimation.md. Work in scaled variables (all of
order one): the damping and the radius assume it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Evaluation", "LsqResult", "least_squares", "trust_region_step"]


class Evaluation(NamedTuple):
    """The objective at a point: ``cost`` (float), ``hessian`` (p, p) the Gauss–Newton
    ``J^T J`` (symmetric), ``gradient`` (p,) ``J^T r``, ``info`` whatever the caller attaches."""

    cost: float
    hessian: np.ndarray
    gradient: np.ndarray
    info: Any = None


@dataclass(frozen=True)
class LsqResult:
    """A solve's outcome: the last accepted point ``x`` (p,), the objective there (``at``),
    iterations taken, whether it converged and why it stopped."""

    x: np.ndarray
    at: Evaluation
    n_iter: int
    success: bool
    message: str


def trust_region_step(lam, V, g, delta):
    """Minimiser of the model ``g^T d + 0.5 d^T H d`` subject to ``||d|| <= delta``.

    ``H = V diag(lam) V^T`` (the Gauss–Newton ``J^T J``, prior included). ``d(mu) =
    -V diag(1 / (lam + mu)) V^T g``; ``mu = 0`` (the minimum-norm Gauss–Newton step, directions
    with ``lam <= 1e-13 lam_max`` left out) when that fits, otherwise ``mu > 0`` from
    ``||d(mu)|| = delta`` by Newton's method on the secular equation (Moré's trust-region
    subproblem).
    """
    vg = V.T @ g
    lam_max = float(lam[-1]) if lam.size else 0.0
    ok = lam > 1e-13 * max(lam_max, 0.0)
    d = -V @ np.where(ok, vg / np.where(ok, lam, 1.0), 0.0)
    if not math.isfinite(delta) or math.sqrt(d @ d) <= delta:
        return d
    # secular equation in the eigenbasis: phi(mu) = 1/||d(mu)|| - 1/delta is concave and
    # increasing, so Newton from the left (||d|| > delta) converges monotonically. Plain floats:
    # for p ~ 7 a numpy call per operation costs more than the arithmetic.
    lam_l = lam.tolist()
    lam_c = [max(v, 0.0) for v in lam_l]
    a2 = [v * v for v in vg.tolist()]
    mu = max(1e-300, -min(lam_l) if lam_l else 0.0)
    # directions without a gradient component add nothing (and 0 / den^2 is 0 / 0 where an
    # eigenvalue is exactly zero); along a zero eigenvalue with a component ||d(mu)|| overflows at
    # so small a mu, so Newton then starts at a floor relative to H's scale (left of the root)
    terms = [(a, lc) for a, lc in zip(a2, lam_c) if a > 0.0]
    if any((lc + mu) * (lc + mu) == 0.0 for _a, lc in terms):
        mu = max(mu, 1e-14 * max(lam_max, 1e-300))
    for _ in range(100):
        n2 = n3 = 0.0
        for a, lc in terms:
            den = lc + mu
            t = a / (den * den)
            n2 += t
            n3 += t / den
        nrm = math.sqrt(n2)
        if abs(nrm - delta) <= 1e-10 * delta:
            break
        mu_new = mu - (1.0 / nrm - 1.0 / delta) / (n3 / (nrm**3))
        if not mu_new > mu:
            break
        mu = mu_new
    return -V @ (vg / (np.asarray(lam_c) + mu))


def _accepts(ct: float, cost: float, pred: float, lm: bool) -> bool:
    """The step test: a trial cost ``ct`` below ``cost`` with a positive predicted decrease
    ``pred`` (Levenberg–Marquardt), or with a gain ratio ``(cost - ct) / pred`` above 1e-4 (trust
    region)."""
    if not (ct < cost and pred > 0):
        return False
    return lm or (cost - ct) / pred > 1e-4


def _finite(ev: Evaluation) -> bool:
    return math.isfinite(ev.cost) and bool(np.isfinite(ev.hessian).all())


def _step_search(objective, admissible, z, cur: Evaluation, lower, upper, lm: bool,
                 damping: list) -> tuple[np.ndarray, Evaluation] | None:
    """One iteration's trial steps from ``z`` until one passes the step test (at most 60):
    ``(trial point, objective there)``, or None. Updates ``damping`` ``[delta, lam, nu]`` in
    place: the trust region's radius follows the gain ratio; Levenberg's damping ``lam * I`` (the
    variables all of order one) starts at 1e-3 max diag(H) (Nielsen) and follows his rule."""
    cost, H, g = cur.cost, cur.hessian, cur.gradient
    if not lm:  # Gauss-Newton step inside a trust region of radius delta: J^T J is only trusted near z
        eig, V = np.linalg.eigh(H)
    for _ in range(60):
        delta, lam, nu = damping
        if lm:
            dz = np.linalg.solve(H + lam * np.eye(H.shape[0]), -g)
        else:
            dz = trust_region_step(eig, V, g, delta)
        zt = np.clip(z + dz, lower, upper)
        dzt = zt - z
        pred = -(g @ dzt) - 0.5 * float(dzt @ H @ dzt)
        ct = np.inf
        if admissible(zt):
            trial = objective(zt)
            if _finite(trial):
                ct = trial.cost
        rho = (cost - ct) / pred if pred > 0 else -np.inf
        ok = _accepts(ct, cost, pred, lm)
        if lm:
            if ok:
                damping[1:] = [lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 2.0]
                return zt, trial
            damping[1:] = [lam * nu, nu * 2.0]
            if damping[1] > 1e16 * max(float(np.max(np.diag(H))), 1.0):
                return None
        else:
            nrm = math.sqrt(dz @ dz)  # = np.linalg.norm(dz), fewer calls
            if rho < 0.25:
                damping[0] = 0.25 * nrm
            elif rho > 0.75 and nrm >= 0.95 * delta:
                damping[0] = min(2.0 * delta, 1e6)
            if ok:
                return zt, trial
            if damping[0] <= 1e-14 * (1.0 + np.linalg.norm(z)):
                return None
    return None


def least_squares(objective: Callable[[np.ndarray], Evaluation], x0: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray, *, method: str = "gauss-newton",
                  admissible: Callable[[np.ndarray], bool], max_iter: int = 100,
                  tol: float = 1e-10, flat: Callable[[Evaluation], str | None] | None = None) -> LsqResult:
    """Minimise ``objective`` from ``x0`` (p,) inside ``[lower, upper]`` (module notes).

    Parameters
    ----------
    objective : ``x -> Evaluation``; may raise ``RuntimeError`` (the caller's business).
    x0 : (p,) admissible start, inside the bounds.
    lower, upper : (p,) bounds (``-inf`` / ``inf`` for none).
    method : {"gauss-newton", "levenberg-marquardt"}
    admissible : ``x -> bool`` for a point inside the bounds (e.g. a positive-definite tensor).
    max_iter : iterations at most; tol : relative decrease of the cost below which the
        iteration stops (with a small step).
    flat : ``Evaluation -> message or None``, optional: a stop test before each iteration (a
        failure with that message, e.g. an objective that does not depend on ``x``).

    Returns
    -------
    LsqResult
    """
    lm = method == "levenberg-marquardt"
    z = x0
    cur = objective(z)
    cost, H, g = cur.cost, cur.hessian, cur.gradient
    if not (np.isfinite(cost) and np.all(np.isfinite(H)) and np.all(np.isfinite(g))):
        return LsqResult(z, cur, 0, False, "non-finite residual or Jacobian at the start")
    tiny = np.finfo(float).tiny
    # [trust-region radius delta, Levenberg's lam, Nielsen's nu]
    damping = [max(float(np.linalg.norm(z)), 1.0), 1e-3 * max(float(np.max(np.diag(H))), tiny), 2.0]
    for it in range(1, max_iter + 1):
        why = flat(cur) if flat is not None else None
        if why is not None:
            return LsqResult(z, cur, it - 1, False, why)
        if np.abs(g).max() <= 1e-14 * (1.0 + cost):
            return LsqResult(z, cur, it - 1, True, "converged: gradient zero")
        found = _step_search(objective, admissible, z, cur, lower, upper, lm, damping)
        if found is None:
            ev, Vv = np.linalg.eigh(H)
            gn = trust_region_step(ev, Vv, g, np.inf)
            pred = -(g @ gn) - 0.5 * float(gn @ H @ gn)
            if pred <= 10 * tol * max(cost, tiny):
                return LsqResult(z, cur, it - 1, True, "converged: no further decrease possible")
            return LsqResult(z, cur, it - 1, False, "Levenberg-Marquardt could not decrease the cost"
                             if lm else "trust region collapsed without decreasing the cost")
        zt, trial = found
        step = zt - z
        dcost = cost - trial.cost
        z = zt
        cur = trial
        cost, H, g = cur.cost, cur.hessian, cur.gradient
        if not (np.isfinite(H).all() and np.isfinite(g).all()):
            return LsqResult(z, cur, it, False, "non-finite residual or Jacobian")
        step_max, z_max = np.abs(step).max(), np.abs(z).max()
        small_step = step_max <= 1e-4 * (1.0 + z_max)
        if (dcost <= tol * max(cost, tiny) and small_step) or step_max <= 1e-12 * (1.0 + z_max):
            return LsqResult(z, cur, it, True, "converged")
    return LsqResult(z, cur, max_iter, False, f"no convergence in max_iter={max_iter} iterations")
