"""Communication graphs: directed spanning trees, their roots, agents unreachable from leaders."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.robots import CommunicationGraph


def _closure(adjacency: np.ndarray) -> np.ndarray:
    """reach[j, i] = True if information flows from j to i along directed edges (or i == j):
    second method, boolean powers of (I + G^T) (Warshall by repeated squaring)."""
    n = adjacency.shape[0]
    reach = (np.eye(n) + adjacency.T) > 0
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        reach = (reach.astype(int) @ reach.astype(int)) > 0
    return reach


def test_roots_and_unreachable_match_transitive_closure():
    """Oracle: second method, the transitive closure by boolean matrix powers; roots are the rows
    of the closure that are all True, the unreachable agents the columns no leader's row covers.
    200 random digraphs of 1-8 agents with random leaders."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(1, 9))
        g = (rng.random((n, n)) < rng.uniform(0.05, 0.5)).astype(float)
        np.fill_diagonal(g, 0.0)
        leaders = rng.random(n) < 0.3
        graph = CommunicationGraph(g, leaders)
        reach = _closure(g)
        assert graph.roots().tolist() == np.flatnonzero(reach.all(axis=1)).tolist()
        assert graph.has_spanning_tree() == bool(reach.all(axis=1).any())
        covered = reach[leaders].any(axis=0) if leaders.any() else np.zeros(n, dtype=bool)
        assert graph.unreachable().tolist() == np.flatnonzero(~covered).tolist()


@pytest.mark.parametrize("kind, n, roots", [
    ("chain", 5, [0]), ("ring", 5, [0, 1, 2, 3, 4]), ("star", 4, [0]),
    ("complete", 4, [0, 1, 2, 3]),
])
def test_constructors_have_expected_roots(kind, n, roots):
    """Oracle: analytic, a chain and a star are rooted only at agent 0, every agent of a ring or a
    complete graph is a root."""
    graph = getattr(CommunicationGraph, kind)(n)
    assert graph.roots().tolist() == roots
    assert graph.unreachable().size == 0


def test_spanning_tree_without_leader_at_root_leaves_everyone_unreachable():
    """Oracle: property, a chain 0 -> 1 -> 2 led only by its last agent has a spanning tree (root
    0) but no path from the leader to 0 or 1: unreachable [0, 1]."""
    graph = CommunicationGraph.chain(3, leaders=(2,))
    assert graph.has_spanning_tree()
    assert graph.unreachable().tolist() == [0, 1]
    with pytest.raises(ConfigError, match=r"agents \[0, 1\] have no directed path"):
        graph.require_reachable()


def test_remove_agent_reports_whether_a_spanning_tree_remains():
    """Oracle: analytic. Removing agent 2 of a directed ring 0 -> 1 -> ... -> 5 -> 0 led by 0 cuts
    off agents 3, 4, 5; what is left is the chain 3 -> 4 -> 5 -> 0 -> 1, a spanning tree rooted at
    3, not a leader. Removing the hub of a star led by 0 and 1 leaves isolated agents 1, 2, 3:
    no spanning tree at all, and 2, 3 (not leaders) cut off. Removing a leaf of a star keeps
    every agent reachable."""
    with pytest.raises(ConfigError, match=r"agents \[3, 4, 5\].*rooted at agents \[3\], none"):
        CommunicationGraph.ring(6).remove_agent(2)
    with pytest.raises(ConfigError, match=r"agents \[2, 3\].*no directed spanning tree"):
        CommunicationGraph.star(4, leaders=(0, 1)).remove_agent(0)
    smaller = CommunicationGraph.star(5).remove_agent(3)
    assert smaller.n_agents == 4 and smaller.unreachable().size == 0


@pytest.mark.parametrize("make, match", [
    (lambda: CommunicationGraph(np.zeros((3, 2)), np.ones(3, bool)), r"square .*got shape \(3, 2\)"),
    (lambda: CommunicationGraph(np.zeros(3), np.ones(3, bool)), r"square .*got shape \(3,\)"),
    (lambda: CommunicationGraph(np.eye(2), np.ones(2, bool)), r"diagonal must be zero"),
    (lambda: CommunicationGraph(np.full((2, 2), 0.5), np.ones(2, bool)), r"0 or 1, got 0.5"),
    (lambda: CommunicationGraph(np.zeros((2, 2)), np.ones(3, bool)), r"leaders must have shape \(2,\)"),
    (lambda: CommunicationGraph.ring(3, leaders=(5,)), r"leaders must be agent indices .* got 5"),
    (lambda: CommunicationGraph.ring(3).remove_agent(3), r"agent index must be in \[0, 2\], got 3"),
])
def test_bad_graphs_raise_one_line_config_errors(make, match):
    """Oracle: specification (docs/design.md), bad input raises ConfigError, one line, naming the field
    and the value."""
    with pytest.raises(ConfigError, match=match) as info:
        make()
    assert "\n" not in str(info.value)
