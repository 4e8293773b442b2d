"""Virtual-centre consensus (4.1) and the extended consensus of the agents (4.8), with their error
matrices F of (4.6) and J of (4.9), so that a design can be checked before it runs.

:func:`consensus_matrices` (B, A, F), :func:`extended_consensus_matrix` (J),
:func:`consensus_linear_map` ((4.1) solved as ``qdot = K q + a (qdot_d + gamma q_d)``),
:func:`consensus_step_matrices` (its exact step) and :func:`design_report` (eigenvalues,
reachability, a sound step size). Why ``F = -gamma I`` and J's sign: docs/horizon.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from optsample.checks import positive, positive_array
from optsample.errors import ConfigError
from optsample.robots.graph import CommunicationGraph

__all__ = [
    "consensus_matrices",
    "consensus_eigenvalues",
    "consensus_derivative",
    "consensus_error_matrix",
    "consensus_linear_map",
    "consensus_step_matrices",
    "DesignReport",
    "design_report",
    "extended_consensus_matrix",
    "extended_consensus_eigenvalues",
    "check_gamma",
    "check_alpha",
    "check_k",
]


def check_gamma(gamma: float) -> float:
    """gamma of (4.1) as a float; ConfigError unless finite and > 0."""
    return positive("gamma", gamma)


def check_alpha(alpha, n: int) -> np.ndarray:
    """alpha_i of (4.8) as an (n,) array; scalar broadcast; ConfigError unless finite and > 0."""
    return positive_array("alpha", alpha, n)


def check_k(k, n: int, adjacency: np.ndarray | None = None) -> np.ndarray:
    """k_ij of (4.8) as an (n, n) array; scalar broadcast.

    ConfigError unless every entry is finite and >= 0, and > 0 wherever ``adjacency`` (if given)
    has an edge: (4.8) asks ``k_ij > 0``, and a zero gain on an edge silently removes it.
    """
    kk = np.asarray(k, dtype=float)
    if kk.ndim == 0:
        if not (np.isfinite(kk) and kk > 0):
            raise ConfigError(f"k must be > 0, got {float(kk)}")
        kk = np.full((n, n), float(kk))
    if kk.shape != (n, n):
        raise ConfigError(f"k must be a float or have shape ({n}, {n}), got shape {kk.shape}")
    ok = np.isfinite(kk) & (kk >= 0)
    if adjacency is not None:
        ok &= (kk > 0) | (np.asarray(adjacency) == 0)
    bad = np.argwhere(~ok)
    if bad.size:
        i, j = bad[0]
        raise ConfigError(f"k[{i}, {j}] must be > 0, got {kk[i, j]}")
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


def consensus_error_matrix(graph: CommunicationGraph, gamma: float) -> np.ndarray:
    """F = (I - B)^-1 A of (4.6), (n, n): ``d(q - q_d)/dt = F (q - q_d)`` per coordinate.

    Raises ConfigError (naming them) if some agent is unreachable from every leader."""
    return consensus_matrices(graph, gamma)[2]


def consensus_eigenvalues(graph: CommunicationGraph, gamma: float) -> np.ndarray:
    """Eigenvalues (n,) of F of (4.6); all equal ``-gamma`` for a valid design (see module doc).

    The slowest error mode decays as ``exp(max(Re(eig)) t)``."""
    return np.linalg.eigvals(consensus_error_matrix(graph, gamma))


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
        docs/thesis-notes.md).
    """
    n = graph.n_agents
    a = check_alpha(alpha, n)
    gk = graph.adjacency * check_k(k, n, graph.adjacency)
    J = gk.copy()
    np.fill_diagonal(J, -a - gk.sum(axis=1))
    return J


def extended_consensus_eigenvalues(graph: CommunicationGraph, alpha, k) -> np.ndarray:
    """Eigenvalues (n,) of J of (4.9); real parts <= -min(alpha) by Gershgorin."""
    return np.linalg.eigvals(extended_consensus_matrix(graph, alpha, k))


def consensus_derivative(
    graph: CommunicationGraph, gamma: float, q: np.ndarray, q_d: np.ndarray, qdot_d: np.ndarray
) -> np.ndarray:
    """Time derivative (n, 3) of every agent's virtual-centre estimate under (4.1), m/s, m/s,
    rad/s, at the estimates ``q`` (n, 3) and the reference ``q_d``, ``qdot_d`` (3,), through
    :func:`consensus_linear_map`. Agents that no leader reaches form a closed subsystem, solved in
    the least-squares, minimum-norm sense: an agent that hears nobody holds its estimate, and a
    group that hears only itself contracts to its own mean (consensus, but not to ``q_d``)."""
    K, a = consensus_linear_map(graph, gamma)
    return K @ np.asarray(q, dtype=float) + np.outer(
        a, np.asarray(qdot_d, dtype=float) + gamma * np.asarray(q_d, dtype=float))


def _solve_map(graph: CommunicationGraph) -> np.ndarray:
    """S (n, n) with ``qdot = S rhs`` solving ``M qdot = rhs`` (exact for reachable agents,
    least-squares minimum-norm for the closed unreachable block)."""
    g = graph.adjacency
    n = graph.n_agents
    M = np.diag(graph.leaders.astype(float) + g.sum(axis=1)) - g
    bad = graph.unreachable()
    if bad.size == 0:
        return np.linalg.inv(M)
    good = np.setdiff1d(np.arange(n), bad)
    S = np.zeros((n, n))
    P = np.linalg.pinv(M[np.ix_(bad, bad)])
    S[np.ix_(bad, bad)] = P
    if good.size:
        Mgg_inv = np.linalg.inv(M[np.ix_(good, good)])
        S[np.ix_(good, good)] = Mgg_inv
        S[np.ix_(good, bad)] = Mgg_inv @ g[np.ix_(good, bad)] @ P
    return S


def consensus_linear_map(graph: CommunicationGraph, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """(4.1) as a linear system: ``qdot = K q + a (qdot_d + gamma q_d)^T``.

    Multiplying (4.1) out gives ``M qdot = l (qdot_d + gamma q_d) - gamma M q`` with
    ``M = diag(l + G) - G`` (``G`` the adjacency), so ``K = -gamma S M`` and ``a = S l`` where ``S``
    solves with ``M``. When every agent is reachable from a
    leader, ``M 1 = l`` gives ``a = 1`` and ``K = -gamma I``: each estimate obeys
    ``qdot_i = qdot_d - gamma (q_i - q_d)``.

    Parameters
    ----------
    graph : communication graph with leaders (unreachable agents allowed).
    gamma : gain of (4.1), 1/s, > 0.

    Returns
    -------
    K : (n, n), 1/s.
    a : (n,), dimensionless.
    """
    gamma = check_gamma(gamma)
    g = graph.adjacency
    M = np.diag(graph.leaders.astype(float) + g.sum(axis=1)) - g
    S = _solve_map(graph)
    return -gamma * S @ M, S @ graph.leaders.astype(float)


def consensus_step_matrices(
    graph: CommunicationGraph, gamma: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation of (4.1) over ``dt`` with the reference moving as ``q_d + s qdot_d``.

    ``q(t + dt) = Phi q(t) + g0 (qdot_d + gamma q_d)^T + g1 (gamma qdot_d)^T``, from the matrix
    exponential of the block matrix ``[[K, I, 0], [0, 0, I], [0, 0, 0]] dt`` (Van Loan) with ``K``,
    ``a`` of :func:`consensus_linear_map`.

    Returns
    -------
    Phi : (n, n) ``expm(K dt)``.
    g0 : (n,) ``int_0^dt expm(K (dt - s)) ds a``, s.
    g1 : (n,) ``int_0^dt expm(K (dt - s)) s ds a``, s^2.
    """
    dt = positive("dt", dt)
    K, a = consensus_linear_map(graph, gamma)
    n = graph.n_agents
    big = np.zeros((3 * n, 3 * n))
    big[:n, :n] = K
    big[:n, n:2 * n] = np.eye(n)
    big[n:2 * n, 2 * n:] = np.eye(n)
    E = scipy.linalg.expm(big * dt)
    return E[:n, :n], E[:n, n:2 * n] @ a, E[:n, 2 * n:] @ a


@dataclass(frozen=True)
class DesignReport:
    """What a formation design promises, before it runs (see :func:`design_report`).

    Attributes
    ----------
    n_agents : number of agents.
    unreachable : agents with no directed path from any leader (empty for a valid design).
    roots : agents that could root a directed spanning tree (empty if the graph has none).
    F_eigenvalues : (n,) eigenvalues of F of (4.6), or None when ``I - B`` is singular.
    J_eigenvalues : (n,) eigenvalues of J of (4.9).
    consensus_rate : ``-max Re eig(F)`` in 1/s (slowest decay of ``q_i - q_d``); 0 if unreachable.
    formation_rate : ``-max Re eig(J)`` in 1/s (slowest decay of ``r_i - r_i^d``).
    dt_max : s, ``1 / max_i (alpha_i + sum_j g_ij k_ij)``: for a zero-order-hold step up to this,
        ``I + dt J`` contracts the agent-wise max norm by ``1 - dt min(alpha)``.
    ok : every agent reachable and both rates > 0.
    message : one line saying so, or what is wrong.
    """

    n_agents: int
    unreachable: tuple[int, ...]
    roots: tuple[int, ...]
    F_eigenvalues: np.ndarray | None
    J_eigenvalues: np.ndarray
    consensus_rate: float
    formation_rate: float
    dt_max: float
    ok: bool
    message: str


def design_report(graph: CommunicationGraph, gamma: float, alpha, k) -> DesignReport:
    """Check a design (graph, gains of (4.1) and (4.8)) without running it.

    Bad gains raise ConfigError; an unreachable agent does not (the report says so).
    """
    gamma = check_gamma(gamma)
    J = extended_consensus_matrix(graph, alpha, k)
    J_eig = np.linalg.eigvals(J)
    unreachable = tuple(int(i) for i in graph.unreachable())
    roots = tuple(int(i) for i in graph.roots())
    if unreachable:
        F_eig, rate_f = None, 0.0
    else:
        F_eig = np.linalg.eigvals(consensus_error_matrix(graph, gamma))
        rate_f = float(-np.max(F_eig.real))
    rate_j = float(-np.max(J_eig.real))
    ok = not unreachable and rate_f > 0 and rate_j > 0
    if ok:
        message = (f"ok: estimates decay at {rate_f:.4g} 1/s, formation errors at {rate_j:.4g} 1/s")
    elif unreachable:
        message = (f"agents {list(unreachable)} have no directed path from any leader "
                   f"(leaders {np.flatnonzero(graph.leaders).tolist()}, possible roots "
                   f"{list(roots)})")
    else:
        message = f"not stable: consensus rate {rate_f:.4g} 1/s, formation rate {rate_j:.4g} 1/s"
    return DesignReport(graph.n_agents, unreachable, roots, F_eig, J_eig, rate_f, rate_j,
                        float(1.0 / np.max(-np.diag(J))), ok, message)
