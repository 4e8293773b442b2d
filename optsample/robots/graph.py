"""Communication graphs of a formation: who hears whom, and who knows the reference.

Chapter 4 of the thesis. ``adjacency[i, j] = 1`` when agent ``i`` receives agent ``j``'s data (the
thesis's ``g_ij``), so information flows along the directed edge ``j -> i``. Leaders (``l_i = 1`` in
(4.1)) receive the reference ``q_d`` directly.

The consensus (4.1) converges exactly when every agent has a directed path from some leader
(``I - B`` of (4.6) invertible): :meth:`CommunicationGraph.unreachable` names the agents that have
none; :meth:`~CommunicationGraph.has_spanning_tree` and :meth:`~CommunicationGraph.roots` ignore
the leaders.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError

__all__ = ["CommunicationGraph"]


def _reachable_from(adjacency: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Boolean (n,) mask of agents with a directed information path from any source (incl. them)."""
    n = adjacency.shape[0]
    seen = np.zeros(n, dtype=bool)
    seen[sources] = True
    frontier = list(np.flatnonzero(seen))
    while frontier:
        j = frontier.pop()
        # i receives from j  <=>  adjacency[i, j] == 1
        for i in np.flatnonzero(adjacency[:, j]):
            if not seen[i]:
                seen[i] = True
                frontier.append(int(i))
    return seen


@dataclass(frozen=True, eq=False)
class CommunicationGraph:
    """Directed communication graph with leaders.

    Parameters
    ----------
    adjacency : (n, n) array of 0/1; ``adjacency[i, j] = 1`` if agent i receives from agent j
        (``g_ij`` of (4.1), (4.8)). The diagonal must be zero.
    leaders : (n,) bool; ``leaders[i]`` is ``l_i`` of (4.1): agent i receives ``q_d``.
    """

    adjacency: np.ndarray
    leaders: np.ndarray

    def __post_init__(self) -> None:
        g = np.asarray(self.adjacency)
        if g.ndim != 2 or g.shape[0] != g.shape[1]:
            raise ConfigError(f"adjacency must be a square (n, n) matrix, got shape {g.shape}")
        if g.shape[0] < 1:
            raise ConfigError("adjacency must have at least one agent, got shape (0, 0)")
        if not np.all((g == 0) | (g == 1)):
            bad = g[~((g == 0) | (g == 1))].flat[0]
            raise ConfigError(f"adjacency entries must be 0 or 1, got {bad}")
        if np.any(np.diag(g) != 0):
            i = int(np.flatnonzero(np.diag(g))[0])
            raise ConfigError(f"adjacency diagonal must be zero (no self-loops), got g[{i},{i}] = 1")
        lead = np.asarray(self.leaders)
        if lead.shape != (g.shape[0],):
            raise ConfigError(
                f"leaders must have shape ({g.shape[0]},) to match adjacency, got shape {lead.shape}")
        if lead.dtype != bool:
            if not np.all((lead == 0) | (lead == 1)):
                raise ConfigError(f"leaders must be booleans (or 0/1), got {lead.tolist()}")
            lead = lead.astype(bool)
        g = g.astype(float)
        g.setflags(write=False)
        lead = lead.copy()
        lead.setflags(write=False)
        object.__setattr__(self, "adjacency", g)
        object.__setattr__(self, "leaders", lead)

    # ---- constructors -------------------------------------------------------------------------
    @staticmethod
    def _leader_mask(n: int, leaders: Sequence[int]) -> np.ndarray:
        if n < 1:
            raise ConfigError(f"n_agents must be >= 1, got {n}")
        mask = np.zeros(n, dtype=bool)
        for i in leaders:
            if not (0 <= int(i) < n):
                raise ConfigError(f"leaders must be agent indices in [0, {n - 1}], got {i}")
            mask[int(i)] = True
        return mask

    @classmethod
    def complete(cls, n: int, leaders: Sequence[int] = (0,)) -> CommunicationGraph:
        """Every agent receives from every other."""
        mask = cls._leader_mask(n, leaders)
        return cls(np.ones((n, n)) - np.eye(n), mask)

    @classmethod
    def ring(cls, n: int, leaders: Sequence[int] = (0,)) -> CommunicationGraph:
        """Directed ring: agent i receives from agent i - 1 (mod n)."""
        mask = cls._leader_mask(n, leaders)
        g = np.zeros((n, n))
        if n > 1:
            g[np.arange(n), (np.arange(n) - 1) % n] = 1.0
        return cls(g, mask)

    @classmethod
    def chain(cls, n: int, leaders: Sequence[int] = (0,)) -> CommunicationGraph:
        """Directed chain: agent i receives from agent i - 1; agent 0 heads it."""
        mask = cls._leader_mask(n, leaders)
        g = np.zeros((n, n))
        if n > 1:
            g[np.arange(1, n), np.arange(n - 1)] = 1.0
        return cls(g, mask)

    @classmethod
    def star(cls, n: int, leaders: Sequence[int] = (0,)) -> CommunicationGraph:
        """Star: every agent i > 0 receives from the hub, agent 0."""
        mask = cls._leader_mask(n, leaders)
        g = np.zeros((n, n))
        g[1:, 0] = 1.0
        return cls(g, mask)

    # ---- queries ------------------------------------------------------------------------------
    @property
    def n_agents(self) -> int:
        return int(self.adjacency.shape[0])

    def roots(self) -> np.ndarray:
        """Indices of agents from which every agent can be reached: the possible roots of a
        directed spanning tree. Empty when the graph has none."""
        n = self.n_agents
        return np.array(
            [r for r in range(n) if _reachable_from(self.adjacency, np.array([r])).all()],
            dtype=int)

    def has_spanning_tree(self) -> bool:
        """True if the graph contains a directed spanning tree (some agent reaches all)."""
        return self.roots().size > 0

    def unreachable(self) -> np.ndarray:
        """Indices of agents with no directed path from any leader. Empty exactly when the
        consensus (4.1) converges to ``q_d`` for every agent (``I - B`` of (4.6) invertible)."""
        seen = _reachable_from(self.adjacency, np.flatnonzero(self.leaders))
        return np.flatnonzero(~seen)

    def require_reachable(self, what: str = "graph") -> None:
        """Raise ConfigError naming the agents that no leader reaches, if any."""
        bad = self.unreachable()
        if bad.size:
            raise ConfigError(
                f"{what}: agents {bad.tolist()} have no directed path from any leader "
                f"(leaders {np.flatnonzero(self.leaders).tolist()}); expected every agent reachable")

    # ---- changes ------------------------------------------------------------------------------
    def remove_agent(self, i: int) -> CommunicationGraph:
        """The graph without agent ``i`` (its row, column and leader flag removed).

        Raises
        ------
        ConfigError
            If ``i`` is not an agent, or if some remaining agent then has no directed path from any
            leader; the message names those agents by their indices in the original graph.
        """
        n = self.n_agents
        if not (0 <= int(i) < n):
            raise ConfigError(f"agent index must be in [0, {n - 1}], got {i}")
        if n == 1:
            raise ConfigError("cannot remove the only agent of a graph, got n_agents = 1")
        keep = np.delete(np.arange(n), int(i))
        smaller = CommunicationGraph(self.adjacency[np.ix_(keep, keep)], self.leaders[keep])
        bad = smaller.unreachable()
        if bad.size:
            roots = smaller.roots()
            if roots.size:
                tree = (f"the remaining graph has a spanning tree, rooted at agents "
                        f"{keep[roots].tolist()}, none of them a leader")
            else:
                tree = "the remaining graph has no directed spanning tree"
            raise ConfigError(
                f"remove_agent({i}): agents {keep[bad].tolist()} (original indices) would have no "
                f"directed path from any leader ({tree}); expected every remaining agent reachable "
                f"from a leader")
        return smaller
