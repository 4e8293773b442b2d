"""The symbolic LDL^T factorisation, unrolled entry by entry: the one used by the FIM's log det
(:func:`optsample.estimation.logdet_expression`), the horizon planner's Gauss-Newton Hessian and
the C export.

For a symmetric ``F`` (p, p), ``F = L diag(d) L^T`` with ``L`` unit lower-triangular. Written out
in scalar operations, it works for SX and MX and never forms a cofactor expansion (``det``); for
the small matrices here (p = 5..11) it is also what a C compiler turns into the tightest code.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["ldl"]


def ldl(F, *, floor: float | None = None) -> tuple[list[list], list]:
    """Unrolled ``F = L diag(d) L^T``, reading the lower triangle of ``F``.

    Parameters
    ----------
    F : casadi SX/MX/DM (p, p), symmetric.
    floor : float, optional
        Each pivot is replaced by ``fmax(d_j, floor)`` (finite log det everywhere, for optimisers
        that may visit a singular design). None: the pivots as they come (non-positive pivots
        mean ``F`` is not positive definite).

    Returns
    -------
    L : list of p lists of p entries; ``L[i][j]`` for ``i > j`` holds the strict lower triangle
        (the unit diagonal and the upper triangle are ``None``).
    d : list of p pivots.
    """
    p = int(F.shape[0])
    L = [[None] * p for _ in range(p)]
    d = [None] * p
    for j in range(p):
        dj = F[j, j]
        for k in range(j):
            dj = dj - L[j][k] ** 2 * d[k]
        if floor is not None:
            dj = ca.fmax(dj, floor)
        d[j] = dj
        for i in range(j + 1, p):
            lij = F[i, j]
            for k in range(j):
                lij = lij - L[i][k] * L[j][k] * d[k]
            L[i][j] = lij / dj
    return L, d
