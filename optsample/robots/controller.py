"""Formation controller: virtual-centre consensus (4.1), extended consensus (4.8), feedback
linearisation (5.6), speed limits, and the exact unicycle step under a zero-order hold.

One :meth:`FormationController.step` over ``dt`` does, for every agent i:

1. ``qdot_i`` from (4.1) (a linear solve, see :func:`consensus_derivative`);
2. ``r_i^d`` from its own estimate ``q_i`` and its offset (4.8), and ``rdot_i^d`` from ``qdot_i``;
3. the desired sensor velocity ``u_i`` of (4.8);
4. ``(v_i, omega_i)`` from (5.6), scaled down to respect ``v_max`` and ``omega_max``;
5. the exact unicycle step with ``(v_i, omega_i)`` held over ``dt``, and an RK4 step of (4.1) with
   the reference moving as ``q_d + s qdot_d``, ``0 <= s <= dt``.

Saturation is logged in :class:`StepInfo` (``saturated``, ``u_desired`` against ``u_achieved``) and
its effect shows in ``tracking_error``; nothing hides it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from optsample.errors import ConfigError
from optsample.robots.consensus import (
    check_alpha,
    check_gamma,
    check_k,
    consensus_derivative,
    extended_consensus_matrix,
)
from optsample.robots.formation import Formation
from optsample.robots.graph import CommunicationGraph
from optsample.robots.unicycle import (
    feedback_linearise,
    saturate_controls,
    sensor_point,
    sensor_velocity,
    unicycle_step_numpy,
)

__all__ = ["FleetState", "StepInfo", "FormationController", "Rollout"]


def _frozen_array(a, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if arr.shape != shape:
        raise ConfigError(f"{name} must have shape {shape}, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class FleetState:
    """State of a fleet of unicycles.

    Parameters
    ----------
    poses : (n, 3) [rx, ry, heading] of each wheel axis, m, m, rad — (5.1).
    vc_estimates : (n, 3) each agent's estimate ``q_i = [x, y, heading]`` of the virtual centre —
        (4.1).
    t : time in s.
    """

    poses: np.ndarray
    vc_estimates: np.ndarray
    t: float = 0.0

    def __post_init__(self) -> None:
        poses = np.array(self.poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ConfigError(f"poses must have shape (n, 3), got shape {poses.shape}")
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(
            self, "vc_estimates", _frozen_array(self.vc_estimates, poses.shape, "vc_estimates"))
        object.__setattr__(self, "t", float(self.t))

    @property
    def n_agents(self) -> int:
        return int(self.poses.shape[0])

    def remove_agent(self, i: int) -> FleetState:
        """The state without agent ``i``."""
        if not (0 <= int(i) < self.n_agents):
            raise ConfigError(f"agent index must be in [0, {self.n_agents - 1}], got {i}")
        return FleetState(
            np.delete(self.poses, int(i), axis=0), np.delete(self.vc_estimates, int(i), axis=0),
            self.t)


@dataclass(frozen=True, eq=False)
class StepInfo:
    """What one controller step did.

    Attributes
    ----------
    v : (n,) forward velocity applied over the step, m/s (after saturation).
    omega : (n,) angular velocity applied, rad/s (after saturation).
    saturated : (n,) bool, True where the limits scaled (v, omega) down.
    u_desired : (n, 2) sensor velocity asked for by (4.8), m/s.
    u_achieved : (n, 2) sensor velocity at the start of the step with the applied (v, omega), (5.5).
        Equals ``u_desired`` where not saturated.
    tracking_error : (n,) ``|sensor_i - r_i^d|`` in m at the end of the step, with ``r_i^d`` from the
        agent's own updated estimate ``q_i``.
    """

    v: np.ndarray
    omega: np.ndarray
    saturated: np.ndarray
    u_desired: np.ndarray
    u_achieved: np.ndarray
    tracking_error: np.ndarray


@dataclass(frozen=True, eq=False)
class Rollout:
    """States ``states[0..m]`` and the infos ``infos[0..m-1]`` of the steps between them."""

    states: tuple[FleetState, ...]
    infos: tuple[StepInfo, ...]


@dataclass(frozen=True, eq=False)
class FormationController:
    """Configuration of the formation controller (Chapters 4 and 5).

    Parameters
    ----------
    formation : offsets of the agents about the virtual centre (n agents).
    graph : communication graph, used both as ``G^vc`` in (4.1) and as ``g_ij`` in (4.8).
    gamma : consensus gain of (4.1), 1/s, > 0.
    alpha : float or (n,), tracking gain of (4.8), 1/s, > 0.
    k : float or (n, n), coupling gain of (4.8), 1/s, > 0.
    d : sensor offset ahead of the wheel axis, m, > 0 — (5.2).
    v_max : limit on |v|, m/s, > 0 (inf for none).
    omega_max : limit on |omega|, rad/s, > 0 (inf for none).

    A graph in which some agent is unreachable from every leader is accepted (its estimate then
    does not converge to ``q_d``, which tests and studies may want to show); check
    ``graph.unreachable()`` or call :func:`consensus_matrices` to reject such a design.
    """

    formation: Formation
    graph: CommunicationGraph
    gamma: float
    alpha: float | np.ndarray
    k: float | np.ndarray
    d: float
    v_max: float = np.inf
    omega_max: float = np.inf
    _J: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.formation.n_agents
        if self.graph.n_agents != n:
            raise ConfigError(
                f"formation.offsets must have one row per agent of the graph ({self.graph.n_agents}"
                f"), got {n}")
        object.__setattr__(self, "gamma", check_gamma(self.gamma))
        object.__setattr__(self, "alpha", check_alpha(self.alpha, n))
        object.__setattr__(self, "k", check_k(self.k, n))
        for name in ("d", "v_max", "omega_max"):
            value = float(getattr(self, name))
            if not value > 0 or np.isnan(value) or (name == "d" and not np.isfinite(value)):
                raise ConfigError(f"{name} must be > 0, got {value}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_J", extended_consensus_matrix(self.graph, self.alpha, self.k))

    @property
    def n_agents(self) -> int:
        return self.formation.n_agents

    # ---- state helpers ------------------------------------------------------------------------
    def initial_state(self, centre, heading: float = 0.0, t: float = 0.0) -> FleetState:
        """Fleet with every sensor exactly at its formation position about ``centre`` (2,) m, every
        agent facing ``heading`` rad, and every estimate ``q_i = [centre, heading]``."""
        c = np.asarray(centre, dtype=float)
        sensors = self.formation.positions(c, heading)
        back = self.d * np.array([np.cos(heading), np.sin(heading)])
        poses = np.column_stack([sensors - back[None, :], np.full(self.n_agents, float(heading))])
        q = np.tile(np.array([c[0], c[1], float(heading)]), (self.n_agents, 1))
        return FleetState(poses, q, t)

    def sensor_positions(self, state: FleetState) -> np.ndarray:
        """(n, 2) sensor positions in m, (5.2)."""
        return sensor_point(state.poses, self.d)

    def desired_positions(self, vc_estimates: np.ndarray) -> np.ndarray:
        """(n, 2) ``r_i^d`` of (4.8) from each agent's own estimate ``q_i``."""
        q = np.asarray(vc_estimates, dtype=float)
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        off = self.formation.offsets
        return q[:, :2] + np.column_stack([c * off[:, 0] - s * off[:, 1],
                                           s * off[:, 0] + c * off[:, 1]])

    def remove_agent(self, i: int) -> FormationController:
        """The controller without agent ``i``: its graph row and column, offset and gains removed.

        Raises ConfigError naming the agents (original indices) that no leader would reach."""
        graph = self.graph.remove_agent(i)
        keep = np.delete(np.arange(self.n_agents), int(i))
        return FormationController(
            self.formation.remove_agent(i), graph, self.gamma, self.alpha[keep],
            self.k[np.ix_(keep, keep)], self.d, self.v_max, self.omega_max)

    # ---- dynamics -----------------------------------------------------------------------------
    def _vc_step(self, q: np.ndarray, q_d: np.ndarray, qdot_d: np.ndarray, dt: float):
        """qdot at the start and one RK4 step of (4.1) with q_d(s) = q_d + s qdot_d."""
        def f(s: float, x: np.ndarray) -> np.ndarray:
            return consensus_derivative(self.graph, self.gamma, x, q_d + s * qdot_d, qdot_d)

        k1 = f(0.0, q)
        k2 = f(dt / 2, q + dt / 2 * k1)
        k3 = f(dt / 2, q + dt / 2 * k2)
        k4 = f(dt, q + dt * k3)
        return k1, q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def step(self, state: FleetState, q_d, qdot_d, dt: float) -> tuple[FleetState, StepInfo]:
        """Advance the fleet by ``dt`` s towards the reference.

        Parameters
        ----------
        state : current fleet state (n agents).
        q_d : (3,) reference [x, y, heading] of the virtual centre at ``state.t``, m, m, rad.
        qdot_d : (3,) its derivative, held constant over the step.
        dt : step in s, > 0. The control is held constant over it (zero-order hold).

        Returns
        -------
        (FleetState at ``t + dt``, StepInfo)
        """
        n = self.n_agents
        if state.n_agents != n:
            raise ConfigError(f"state must have {n} agents, got {state.n_agents}")
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be > 0, got {dt}")
        q_d = _frozen_array(q_d, (3,), "q_d")
        qdot_d = _frozen_array(qdot_d, (3,), "qdot_d")

        q = state.vc_estimates
        qdot, q_next = self._vc_step(q, q_d, qdot_d, dt)

        r_d = self.desired_positions(q)
        # d/dt [R(theta) off] = theta_dot * R(theta + pi/2) off
        rdot_d = qdot[:, :2] + qdot[:, 2:3] * self.desired_positions(
            np.column_stack([np.zeros((n, 2)), q[:, 2] + np.pi / 2]))
        r = self.sensor_positions(state)
        u = rdot_d + self._J @ (r - r_d)  # (4.8) written as (4.9)

        v, omega = feedback_linearise(state.poses, u, self.d)
        v, omega, saturated = saturate_controls(v, omega, self.v_max, self.omega_max)
        u_achieved = sensor_velocity(state.poses, np.column_stack([v, omega]), self.d)
        poses_next = unicycle_step_numpy(state.poses, np.column_stack([v, omega]), dt)

        new_state = FleetState(poses_next, q_next, state.t + dt)
        err = np.linalg.norm(
            sensor_point(poses_next, self.d) - self.desired_positions(q_next), axis=1)
        return new_state, StepInfo(v, omega, saturated, u, u_achieved, err)

    def simulate(
        self,
        state: FleetState,
        reference: Callable[[float], tuple[np.ndarray, np.ndarray]],
        dt: float,
        n_steps: int,
    ) -> Rollout:
        """``n_steps`` steps of :meth:`step` with ``reference(t) -> (q_d (3,), qdot_d (3,))``."""
        states = [state]
        infos = []
        for _ in range(int(n_steps)):
            q_d, qdot_d = reference(states[-1].t)
            s, info = self.step(states[-1], q_d, qdot_d, dt)
            states.append(s)
            infos.append(info)
        return Rollout(tuple(states), tuple(infos))

