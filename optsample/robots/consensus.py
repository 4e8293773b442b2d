"""Virtual-centre consensus (4.1) and the extended consensus of the agents (4.8), with their error
matrices F of (4.6) and J of (4.9), so that a design can be checked before it runs.

Two facts worth knowing:

* ``A`` of (4.6) equals ``-gamma (I - B)`` (its diagonal is ``-gamma``, its off-diagonal entries
  ``gamma B_ij``), so whenever ``I - B`` is invertible ``F = (I - B)^-1 A = -gamma I``: every estimate
  error decays at exactly the rate ``gamma``, whatever the graph, as long as every agent is reachable
  from a leader. :func:`consensus_matrices` computes F numerically all the same.
* The diagonal of J is ``-alpha_i - sum_j g_ij k_ij`` (THESIS_NOTES.md: the thesis prints ``+``).
  With it J is diagonally dominant with a negative diagonal, so by Gershgorin every eigenvalue has
  real part ``<= -min(alpha)``.
"""

from __future__ import annotations

import numpy as np

from optsample.errors import ConfigError
from optsample.robots.graph import CommunicationGraph

__all__ = [
    "consensus_matrices",
    "consensus_eigenvalues",
    "consensus_derivative",
    "extended_consensus_matrix",
    "extended_consensus_eigenvalues",
    "check_gamma",
    "check_alpha",
    "check_k",
]


def check_gamma(gamma: float) -> float:
    """gamma of (4.1) as a float; ConfigError unless finite and > 0."""
    g = float(gamma)
    if not (np.isfinite(g) and g > 0):
        raise ConfigError(f"gamma must be > 0, got {g}")
    return g


def check_alpha(alpha, n: int) -> np.ndarray:
    """alpha_i of (4.8) as an (n,) array; scalar broadcast; ConfigError unless finite and > 0."""
    a = np.asarray(alpha, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"alpha must be a float or have shape ({n},), got shape {a.shape}")
    if not np.all(np.isfinite(a) & (a > 0)):
        bad = a[~(np.isfinite(a) & (a > 0))][0]
        raise ConfigError(f"alpha must be > 0, got {bad}")
    return a


def check_k(k, n: int) -> np.ndarray:
    """k_ij of (4.8) as an (n, n) array; scalar broadcast; ConfigError unless finite and > 0.

    Entries where there is no edge are not used, but must still be finite and >= 0.
    """
    kk = np.asarray(k, dtype=float)
    if kk.ndim == 0:
        if not (np.isfinite(kk) and kk > 0):
            raise ConfigError(f"k must be > 0, got {float(kk)}")
        kk = np.full((n, n), float(kk))
    if kk.shape != (n, n):
        raise ConfigError(f"k must be a float or have shape ({n}, {n}), got shape {kk.shape}")
    if not np.all(np.isfinite(kk) & (kk >= 0)):
        bad = kk[~(np.isfinite(kk) & (kk >= 0))][0]
        raise ConfigError(f"k must be > 0, got {bad}")
    return kk


def consensus_matrices(
    graph: CommunicationGraph, gamma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """B, A and F = (I - B)^-1 A of the virtual-centre error dynamics (4.6).

    Parameters
    ----------
    graph : the communication graph G^vc with its leaders.
    gamma : consensus gain of (4.1), 1/s, > 0.

    Returns
    -------
    B : (n, n), ``g_ij / (l_i + sum_j g_ij)``.
    A : (n, n), ``-gamma`` on the diagonal, ``gamma g_ij / (l_i + sum_j g_ij)`` off it.
    F : (n, n), with ``d(q_i - q_d)/dt = F (q - q_d)`` per coordinate.

    Raises
    ------
    ConfigError
        If gamma <= 0, or if some agent is not reachable from any leader (I - B is then singular);
        the message names those agents.
    """
    gamma = check_gamma(gamma)
    graph.require_reachable("consensus_matrices")
    g = graph.adjacency
    denominator = graph.leaders.astype(float) + g.sum(axis=1)
    B = g / denominator[:, None]
    A = gamma * B
    np.fill_diagonal(A, -gamma)
    F = np.linalg.solve(np.eye(graph.n_agents) - B, A)
    return B, A, F


def consensus_eigenvalues(graph: CommunicationGraph, gamma: float) -> np.ndarray:
    """Eigenvalues (n,) of F of (4.6); all equal ``-gamma`` for a valid design (see module doc)."""
    return np.linalg.eigvals(consensus_matrices(graph, gamma)[2])


def extended_consensus_matrix(graph: CommunicationGraph, alpha, k) -> np.ndarray:
    """J of (4.9): ``d(r - r^d)/dt = J (r - r^d)`` per coordinate under the control (4.8).

    Parameters
    ----------
    graph : communication graph; ``g_ij`` of (4.8) is ``graph.adjacency``.
    alpha : float or (n,), 1/s, > 0.
    k : float or (n, n), 1/s, > 0 (used only where ``g_ij = 1``).

    Returns
    -------
    J : (n, n), off-diagonal ``g_ij k_ij``, diagonal ``-alpha_i - sum_j g_ij k_ij`` (corrected sign;
        THESIS_NOTES.md).
    """
    n = graph.n_agents
    a = check_alpha(alpha, n)
    gk = graph.adjacency * check_k(k, n)
    J = gk.copy()
    np.fill_diagonal(J, -a - gk.sum(axis=1))
    return J


def extended_consensus_eigenvalues(graph: CommunicationGraph, alpha, k) -> np.ndarray:
    """Eigenvalues (n,) of J of (4.9); real parts <= -min(alpha) by Gershgorin."""
    return np.linalg.eigvals(extended_consensus_matrix(graph, alpha, k))


def consensus_derivative(
    graph: CommunicationGraph, gamma: float, q: np.ndarray, q_d: np.ndarray, qdot_d: np.ndarray
) -> np.ndarray:
    """Time derivative of every agent's virtual-centre estimate under (4.1).

    (4.1) has ``qdot_j`` on its right-hand side, so it is solved as the linear system
    ``(diag(l + G) - G) qdot = l (qdot_d - gamma (q - q_d)) - gamma L q`` with ``L`` the in-degree
    Laplacian, rather than iterated. Agents reachable from a leader get the unique solution.
    Agents that no leader reaches form a closed subsystem whose matrix is singular; it is solved in
    the least-squares, minimum-norm sense: an agent that hears nobody holds its estimate, and a
    group that hears only itself contracts to its own mean (consensus, but not to ``q_d``).

    Parameters
    ----------
    graph : communication graph with leaders.
    gamma : gain of (4.1), 1/s, > 0 (not re-checked here; callers check once).
    q : (n, 3) estimates [x, y, heading] of the virtual centre, m, m, rad.
    q_d : (3,) reference [x, y, heading].
    qdot_d : (3,) its time derivative.

    Returns
    -------
    (n, 3) array, dq_i/dt in m/s, m/s, rad/s.
    """
    g = graph.adjacency
    lead = graph.leaders.astype(float)
    in_degree = g.sum(axis=1)
    M = np.diag(lead + in_degree) - g
    laplacian = np.diag(in_degree) - g
    rhs = lead[:, None] * (qdot_d[None, :] - gamma * (q - q_d[None, :])) - gamma * laplacian @ q
    qdot = np.zeros_like(q)
    bad = graph.unreachable()
    if bad.size == 0:
        return np.linalg.solve(M, rhs)
    good = np.setdiff1d(np.arange(graph.n_agents), bad)
    # Unreachable agents hear only unreachable agents, so their block is closed.
    qdot[bad] = np.linalg.lstsq(M[np.ix_(bad, bad)], rhs[bad], rcond=None)[0]
    if good.size:
        qdot[good] = np.linalg.solve(
            M[np.ix_(good, good)], rhs[good] + g[np.ix_(good, bad)] @ qdot[bad])
    return qdot
