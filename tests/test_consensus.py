"""Virtual-centre consensus (4.1)/(4.6) and the extended consensus matrix J of (4.8)/(4.9)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from optsample.errors import ConfigError
from optsample.robots import (
    CommunicationGraph,
    Formation,
    FormationController,
    consensus_derivative,
    consensus_eigenvalues,
    consensus_error_matrix,
    consensus_matrices,
    extended_consensus_eigenvalues,
    extended_consensus_matrix,
)


def _random_graph_with_tree(rng: np.random.Generator, n: int, n_leaders: int) -> CommunicationGraph:
    """A random directed graph that contains a spanning tree rooted at leader 0 (plus extra edges
    with probability 0.3); ``n_leaders`` leaders in all."""
    order = rng.permutation(np.arange(1, n))
    g = (rng.random((n, n)) < 0.3).astype(float)
    reached = [0]
    for i in order:  # each new agent hears one already in the tree
        g[i, rng.choice(reached)] = 1.0
        reached.append(int(i))
    np.fill_diagonal(g, 0.0)
    leaders = np.zeros(n, dtype=bool)
    leaders[0] = True
    leaders[rng.choice(np.arange(1, n), size=n_leaders - 1, replace=False)] = True
    return CommunicationGraph(g, leaders)


def _reference(t: float) -> tuple[np.ndarray, np.ndarray]:
    """A moving, turning reference q_d(t) = [x, y, heading] and its derivative."""
    q = np.array([0.5 * t, 2.0 * np.sin(0.3 * t), 0.2 * t])
    qdot = np.array([0.5, 0.6 * np.cos(0.3 * t), 0.2])
    return q, qdot


def _implicit_41(
    graph: CommunicationGraph, gamma: float, q: np.ndarray, q_d: np.ndarray, qdot_d: np.ndarray
) -> np.ndarray:
    """Oracle for the controller's linear map: the time derivative of every agent's estimate under
    (4.1), solved as written at every call (not through consensus_linear_map).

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


def _simulate_41(graph, gamma, q0, t_end, n_eval=60):
    """Integrate the implicit consensus (4.1) through _implicit_41 (a linear solve at every
    evaluation), DOP853 at rtol 1e-11. Returns t (m,), q (m, n, 3)."""
    n = graph.n_agents

    def rhs(t, z):
        q_d, qdot_d = _reference(t)
        return _implicit_41(graph, gamma, z.reshape(n, 3), q_d, qdot_d).ravel()

    t_eval = np.linspace(0.0, t_end, n_eval)
    sol = solve_ivp(rhs, (0.0, t_end), q0.ravel(), method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=t_eval)
    assert sol.success
    return sol.t, sol.y.T.reshape(-1, n, 3)


GRAPHS = {
    "chain5": CommunicationGraph.chain(5),
    "ring5": CommunicationGraph.ring(5),
    "star4": CommunicationGraph.star(4),
    "random7": _random_graph_with_tree(np.random.default_rng(11), 7, 2),
}


@pytest.mark.parametrize("name", list(GRAPHS))
def test_estimates_converge_at_rate_of_slowest_eigenvalue_of_F(name):
    """Oracle: the slowest eigenvalue of F = (I - B)^-1 A (4.6) predicts the decay rate. Every
    agent's |q_i - q_d| of the implicit consensus (4.1), integrated by DOP853, is fitted by
    least squares to log|e| = c - rate t over [0, 5/gamma]; fitted rate within 10% of
    -max Re eig(F), and the error at the end below 1e-2 of the start (converges to q_d)."""
    graph, gamma = GRAPHS[name], 0.8
    assert graph.unreachable().size == 0
    rng = np.random.default_rng(5)
    n = graph.n_agents
    q0 = _reference(0.0)[0][None, :] + rng.normal(scale=2.0, size=(n, 3))
    t, q = _simulate_41(graph, gamma, q0, t_end=5.0 / gamma)
    slowest = -np.max(consensus_eigenvalues(graph, gamma).real)
    for i in range(n):
        err = np.array([np.linalg.norm(q[m, i] - _reference(tm)[0]) for m, tm in enumerate(t)])
        rate = -np.polyfit(t, np.log(err), 1)[0]
        assert abs(rate - slowest) <= 0.10 * slowest, (i, rate, slowest)
        assert err[-1] < 1e-2 * err[0]


def test_F_is_minus_gamma_identity_for_reachable_graphs():
    """Oracle: analytic, from (4.5) A = -gamma (I - B), so F = (I - B)^-1 A = -gamma I exactly
    whenever I - B is invertible (every agent reachable from a leader); checked on random graphs."""
    rng = np.random.default_rng(2)
    for n, n_leaders in [(3, 1), (6, 2), (9, 3)]:
        graph = _random_graph_with_tree(rng, n, n_leaders)
        B, A, F = consensus_matrices(graph, 1.7)
        np.testing.assert_allclose(A, -1.7 * (np.eye(n) - B), atol=1e-14)
        np.testing.assert_allclose(F, -1.7 * np.eye(n), atol=1e-12)
        np.testing.assert_allclose(consensus_error_matrix(graph, 1.7), F, atol=0)
        # rows of B sum to G_i / (l_i + G_i) <= 1, with < 1 at the leaders
        assert np.all(B.sum(axis=1)[graph.leaders] < 1)


def _cut_off_graph() -> CommunicationGraph:
    """0 leads, 1 hears 0, 2 hears 1; 3 and 4 hear only each other; 5 hears nobody."""
    g = np.zeros((6, 6))
    g[1, 0] = g[2, 1] = 1
    g[3, 4] = g[4, 3] = 1
    return CommunicationGraph(g, np.array([1, 0, 0, 0, 0, 0], dtype=bool))


def test_without_spanning_tree_cut_off_agents_do_not_converge():
    """Oracle: property of (4.1). Agents 3, 4 (hearing only each other) and 5 (hearing nobody)
    have no path from the leader: the check names exactly [3, 4, 5], F cannot be formed (I - B
    singular) and says so, and in the DOP853 run of (4.1) the reachable agents converge (error
    < 1e-2 of the start) while the cut-off ones do not (final error > their start: q_d moves on
    without them); 3 and 4 agree with each other (consensus among themselves)."""
    graph, gamma = _cut_off_graph(), 1.0
    assert graph.unreachable().tolist() == [3, 4, 5]
    assert not graph.has_spanning_tree()
    with pytest.raises(ConfigError, match=r"agents \[3, 4, 5\] have no directed path"):
        consensus_matrices(graph, gamma)
    with pytest.raises(ConfigError, match=r"\[3, 4, 5\]"):
        consensus_eigenvalues(graph, gamma)
    rng = np.random.default_rng(8)
    q0 = _reference(0.0)[0][None, :] + rng.normal(scale=1.0, size=(6, 3))
    t, q = _simulate_41(graph, gamma, q0, t_end=8.0)
    err0 = np.linalg.norm(q0 - _reference(0.0)[0], axis=1)
    err_end = np.linalg.norm(q[-1] - _reference(t[-1])[0], axis=1)
    assert np.all(err_end[:3] < 1e-2 * err0[:3])
    assert np.all(err_end[3:] > err0[3:]), err_end
    assert np.linalg.norm(q[-1, 3] - q[-1, 4]) < 1e-3 * np.linalg.norm(q0[3] - q0[4])
    np.testing.assert_allclose(q[-1, 5], q0[5], atol=1e-9)  # hears nobody: holds its estimate


@pytest.mark.parametrize("graph", [CommunicationGraph.ring(4), _cut_off_graph()],
                         ids=["ring4", "cut-off"])
def test_controller_exact_consensus_step_matches_integrated_41(graph):
    """Oracle: second method. The controller's exact (matrix-exponential) step of (4.1) with a
    reference linear in t (so the step is exact) against DOP853 on the implicit form through
    _implicit_41; agreement 1e-8, also for a graph with unreachable agents."""
    n, gamma = graph.n_agents, 0.9
    ctrl = FormationController(Formation.from_offsets(np.zeros((n, 2))), graph, gamma=gamma,
                               alpha=1.0, k=1.0, d=0.2)
    rng = np.random.default_rng(4)
    q0 = rng.normal(size=(n, 3))
    qdot_d = np.array([0.4, -0.3, 0.1])
    q_d0 = np.array([1.0, 2.0, 0.5])

    def rhs(t, z):
        return _implicit_41(graph, gamma, z.reshape(n, 3), q_d0 + t * qdot_d, qdot_d).ravel()

    state = ctrl.initial_state([0.0, 0.0])
    state = type(state)(state.poses, q0, 0.0)
    dt, n_steps = 0.5, 10
    roll = ctrl.simulate(state, lambda t: (q_d0 + t * qdot_d, qdot_d), dt, n_steps)
    sol = solve_ivp(rhs, (0.0, dt * n_steps), q0.ravel(), method="DOP853", rtol=1e-12,
                    atol=1e-13, t_eval=roll.times)
    np.testing.assert_allclose(roll.vc_estimates, sol.y.T.reshape(-1, n, 3), atol=1e-8)
    # the logged consensus error is q - q_d at the start of each step
    np.testing.assert_allclose(roll.infos[3].vc_error,
                               roll.states[3].vc_estimates - (q_d0 + roll.times[3] * qdot_d))


def test_J_has_corrected_negative_diagonal():
    """Oracle: analytic, (4.8) gives J_ii = -alpha_i - sum_j g_ij k_ij and J_ij = g_ij k_ij
    (docs/thesis-notes.md: the thesis prints + on the diagonal)."""
    graph = CommunicationGraph.ring(4)
    alpha = np.array([0.5, 1.0, 1.5, 2.0])
    k = np.arange(16, dtype=float).reshape(4, 4) + 1.0
    J = extended_consensus_matrix(graph, alpha, k)
    gk = graph.adjacency * k
    np.testing.assert_allclose(np.diag(J), -alpha - gk.sum(axis=1))
    np.testing.assert_allclose(J - np.diag(np.diag(J)), gk)


def test_J_eigenvalues_of_a_chain_are_its_diagonal():
    """Oracle: analytic, a chain's J is lower triangular, so its eigenvalues are its diagonal
    -alpha_i - k_{i,i-1}; with the thesis's printed sign (+) the same design would have the
    positive eigenvalue -alpha + k = +1.5 (unstable), so the correction matters."""
    graph = CommunicationGraph.chain(4)
    alpha, k = 0.5, 2.0
    eig = np.sort(extended_consensus_eigenvalues(graph, alpha, k).real)
    np.testing.assert_allclose(eig, np.sort([-alpha, -alpha - k, -alpha - k, -alpha - k]),
                               atol=1e-12)
    printed = graph.adjacency * k + np.diag(-alpha + (graph.adjacency * k).sum(axis=1))
    assert np.max(np.linalg.eigvals(printed).real) == pytest.approx(-alpha + k)


def test_J_eigenvalues_obey_gershgorin_bound():
    """Oracle: property (Gershgorin), with the corrected diagonal every eigenvalue of J lies in a
    disc centred at -alpha_i - R_i of radius R_i = sum_j g_ij k_ij, so Re <= -min(alpha)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = int(rng.integers(2, 9))
        graph = _random_graph_with_tree(rng, n, 1)
        alpha = rng.uniform(0.1, 2.0, size=n)
        k = rng.uniform(0.1, 5.0, size=(n, n))
        eig = extended_consensus_eigenvalues(graph, alpha, k)
        assert np.max(eig.real) <= -alpha.min() + 1e-10


def test_formation_error_decays_at_rate_of_slowest_eigenvalue_of_J():
    """Oracle: (4.9), the sensor errors r - r^d of feedback-linearised unicycles obey
    d/dt e = J e, so once the faster modes have died |e| decays as exp(max Re eig(J) t). Directed
    ring with unequal gains (J not triangular, its slowest eigenvalue -0.896 is no diagonal entry);
    fitted by least squares on log max_i |e_i| over t in [3, 8] s (zero-order hold, dt = 0.01 s,
    straight reference); rate within 10% of -max Re eig(J) (measured: 0.891 against 0.896)."""
    graph = CommunicationGraph.ring(4)
    alpha = np.array([1.0, 0.8, 1.2, 0.9])
    k = np.array([[0, 0, 0, 1.5], [0.5, 0, 0, 0], [0, 2.0, 0, 0], [0, 0, 1.0, 0]])
    ctrl = FormationController(Formation.polygon(4, 1.5), graph, gamma=2.0, alpha=alpha, k=k,
                               d=0.3)
    slowest = -np.max(np.linalg.eigvals(ctrl.J).real)
    s0 = ctrl.initial_state([0.0, 0.0])
    rng = np.random.default_rng(1)
    s0 = type(s0)(s0.poses + np.column_stack([rng.normal(scale=0.5, size=(4, 2)), np.zeros(4)]),
                  s0.vc_estimates)
    qdot = np.array([0.5, 0.0, 0.0])
    roll = ctrl.simulate(s0, lambda t: (np.array([0.5 * t, 0.0, 0.0]), qdot), 0.01, 800)
    t = roll.times[1:]
    err = roll.tracking_error.max(axis=1)
    window = t >= 3.0
    rate = -np.polyfit(t[window], np.log(err[window]), 1)[0]
    assert abs(rate - slowest) <= 0.10 * slowest, (rate, slowest)


def test_design_report_of_a_ring_and_of_a_cut_off_graph():
    """Oracle: analytic. A directed ring of 4 with alpha = 1, k = 0.5 has the circulant
    J = -1.5 I + 0.5 P, eigenvalues -1.5 + 0.5 exp(2 pi i m / 4) = -1, -1.5 +- 0.5i, -2; F = -gamma
    I; dt_max = 1 / (alpha + k). The cut-off graph is reported not ok, naming [3, 4, 5], with no
    F eigenvalues and no possible root, and without raising."""
    from optsample.robots import design_report  # noqa: PLC0415

    ctrl = FormationController(Formation.polygon(4, 1.0), CommunicationGraph.ring(4), gamma=0.7,
                               alpha=1.0, k=0.5, d=0.3)
    rep = ctrl.design_report()
    want = -1.5 + 0.5 * np.exp(2j * np.pi * np.arange(4) / 4)
    np.testing.assert_allclose(np.sort_complex(rep.J_eigenvalues), np.sort_complex(want),
                               atol=1e-12)
    np.testing.assert_allclose(rep.F_eigenvalues, -0.7, atol=1e-12)
    assert rep.ok and rep.consensus_rate == pytest.approx(0.7)
    assert rep.formation_rate == pytest.approx(1.0) and rep.dt_max == pytest.approx(1 / 1.5)
    bad = design_report(_cut_off_graph(), 1.0, 1.0, 0.5)
    assert not bad.ok and bad.unreachable == (3, 4, 5) and bad.roots == ()
    assert bad.F_eigenvalues is None and "agents [3, 4, 5]" in bad.message


@pytest.mark.parametrize("graph", [CommunicationGraph.ring(4), CommunicationGraph.star(5),
                                   _cut_off_graph()], ids=["ring4", "star5", "cut-off"])
def test_consensus_derivative_solves_41_as_written(graph):
    """Oracle: second method, (4.1) solved as written at the point (_implicit_41: a linear solve,
    least squares for the closed block of unreachable agents) against the linear map
    K q + a (qdot_d + gamma q_d). Both solve with M = diag(l + G) - G or its blocks: condition
    numbers 14.4 (ring), 5.8 (star), 4.0 for the reachable block of the cut-off graph, whose other
    block (singular values 2, 0, 0) both solve in least squares. Hence agreement to ~15 eps
    times the O(1) values; asserted 1e-13 (~450 eps)."""
    rng = np.random.default_rng(7)
    n = graph.n_agents
    q, q_d, qdot_d = rng.normal(size=(n, 3)), rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(consensus_derivative(graph, 0.8, q, q_d, qdot_d),
                               _implicit_41(graph, 0.8, q, q_d, qdot_d), rtol=0, atol=1e-13)
