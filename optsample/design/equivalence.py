"""The Kiefer-Wolfowitz equivalence check of an approximate design (D and A).

D: ``w`` is optimal iff ``max_i trace(F(w)^-1 M_i) = p`` (Kiefer & Wolfowitz 1960), and
``p / max_i`` bounds its D-efficiency from below; A: ``max_i trace(F^-1 M_i F^-1) = trace F^-1``.
ED designs average the sensitivities over the samples. See ``docs/static_designs.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optsample.design.criteria import as_stack, check_criterion, check_weights, information, sensitivity
from optsample.errors import ConfigError

__all__ = ["Equivalence", "equivalence_check"]


@dataclass(frozen=True, eq=False)
class Equivalence:
    """The equivalence check of a design.

    Attributes
    ----------
    sensitivity : (m,) array
        ``d_i`` per candidate (scaled parameters), averaged over parameter samples.
    bound : float
        ``p`` (D) or ``trace(F^-1)`` (A): the maximum of the sensitivity at the optimum.
    max_sensitivity : float
    argmax : int
        The candidate of the largest sensitivity (where a design would gain most weight).
    gap : float
        ``max_sensitivity - bound`` (``>= 0`` up to rounding; 0 at the optimum).
    relative_gap : float
        ``gap / bound``.
    efficiency_bound : float
        ``bound / max_sensitivity``: a lower bound on the D-efficiency (D only; NaN for A).
    """

    sensitivity: np.ndarray
    bound: float
    max_sensitivity: float
    argmax: int
    gap: float
    relative_gap: float
    efficiency_bound: float


def equivalence_check(M, weights, criterion: str = "D") -> Equivalence:
    """The Kiefer-Wolfowitz check of ``weights`` on candidates ``M``.

    Parameters
    ----------
    M : (m, p, p) or (S, m, p, p) array
        Candidate information (scaled parameters), as for
        :func:`~optsample.design.approximate_design`.
    weights : (m,) array
        The design (normalised to sum 1).
    criterion : {"D", "A"}

    Returns
    -------
    Equivalence

    Raises
    ------
    ConfigError
        On bad shapes, a singular design, or criterion E (no single-number condition).
    """
    A = as_stack(M)
    kind = check_criterion(criterion)
    if kind == "E":
        raise ConfigError("equivalence_check supports criteria 'D' and 'A', got 'E'")
    w = check_weights(weights, A.shape[1])
    F = information(A, w)
    if np.any(np.linalg.eigvalsh(F)[:, 0] <= 0):
        raise ConfigError("the design's information matrix is singular: no equivalence check")
    d, bound = sensitivity(A, np.linalg.inv(F), kind)
    i = int(np.argmax(d))
    mx = float(d[i])
    return Equivalence(sensitivity=d, bound=bound, max_sensitivity=mx, argmax=i, gap=mx - bound,
                       relative_gap=(mx - bound) / bound,
                       efficiency_bound=bound / mx if kind == "D" else float("nan"))
