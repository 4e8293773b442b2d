"""Formation controller: virtual-centre consensus (4.1), extended consensus (4.8), feedback
linearisation (5.6), speed limits, and the exact unicycle step under a zero-order hold.

:class:`FormationController` evaluates the one law of :mod:`optsample.robots.law`:
:meth:`~FormationController.step` for one step, :meth:`~FormationController.advance` for a
mission's sampling period (its substeps). Saturation is logged in :class:`StepInfo`
(``saturated``, ``u_desired`` against ``u_achieved``, ``saturation_error``) and shows in
``tracking_error``. The steps of the law: docs/horizon.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from optsample.checks import integer, positive
from optsample.errors import ConfigError
from optsample.memo import per_object
from optsample.robots.consensus import (
    DesignReport,
    check_alpha,
    check_gamma,
    check_k,
    consensus_linear_map,
    consensus_step_matrices,
    design_report,
    extended_consensus_matrix,
)
from optsample.robots.formation import Formation
from optsample.robots.graph import CommunicationGraph
from optsample.robots.law import flat_step_law, pack_parameters, period_law
from optsample.robots.unicycle import check_d, sensor_point, sensor_point_unchecked

__all__ = ["FleetState", "StepInfo", "PeriodInfo", "FormationController", "Rollout"]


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
        q = np.array(self.vc_estimates, dtype=float)
        if q.shape != poses.shape:
            raise ConfigError(f"vc_estimates must have shape {poses.shape}, got shape {q.shape}")
        q.setflags(write=False)
        object.__setattr__(self, "vc_estimates", q)
        object.__setattr__(self, "t", float(self.t))

    @classmethod
    def _trusted(cls, poses: np.ndarray, vc_estimates: np.ndarray, t: float) -> FleetState:
        """Construct without checks or copies, from (n, 3) float arrays the controller made and
        hands over (a mission builds one per sampling step; the checks cost more than the law)."""
        obj = object.__new__(cls)
        poses.setflags(write=False)
        vc_estimates.setflags(write=False)
        object.__setattr__(obj, "poses", poses)
        object.__setattr__(obj, "vc_estimates", vc_estimates)
        object.__setattr__(obj, "t", float(t))
        return obj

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
    saturation_error : (n,) m, distance at the end of the step between the sensor and where the
        unsaturated ``(v, omega)`` of (5.6) would have put it: the tracking error this step's
        saturation caused. Exactly 0 where not saturated.
    vc_error : (n, 3) ``q_i - q_d`` at the start of the step [m, m, rad] — the consensus error (4.6).
    """

    v: np.ndarray
    omega: np.ndarray
    saturated: np.ndarray
    u_desired: np.ndarray
    u_achieved: np.ndarray
    tracking_error: np.ndarray
    saturation_error: np.ndarray
    vc_error: np.ndarray


@dataclass(frozen=True, eq=False)
class PeriodInfo:
    """What :meth:`FormationController.advance` did over its control periods.

    Attributes
    ----------
    v, omega : (n,) the last period's applied controls, m/s and rad/s (after saturation).
    saturated : (n,) bool, saturation acted in any period.
    tracking_error : (n,) m, as :attr:`StepInfo.tracking_error` at the end of the last period.
    """

    v: np.ndarray
    omega: np.ndarray
    saturated: np.ndarray
    tracking_error: np.ndarray


@dataclass(frozen=True, eq=False)
class Rollout:
    """States ``states[0..m]`` and the infos ``infos[0..m-1]`` of the steps between them."""

    states: tuple[FleetState, ...]
    infos: tuple[StepInfo, ...]

    @property
    def times(self) -> np.ndarray:
        """(m + 1,) times of the states, s."""
        return np.array([s.t for s in self.states])

    @property
    def poses(self) -> np.ndarray:
        """(m + 1, n, 3) wheel-axis poses [rx, ry, heading]."""
        return np.stack([s.poses for s in self.states])

    @property
    def vc_estimates(self) -> np.ndarray:
        """(m + 1, n, 3) estimates q_i of the virtual centre."""
        return np.stack([s.vc_estimates for s in self.states])

    def _stack(self, name: str, dtype=float) -> np.ndarray:
        return (np.stack([getattr(i, name) for i in self.infos]) if self.infos
                else np.zeros((0, 0), dtype=dtype))

    @property
    def tracking_error(self) -> np.ndarray:
        """(m, n) :attr:`StepInfo.tracking_error` of every step, m (at times ``times[1:]``)."""
        return self._stack("tracking_error")

    @property
    def saturation_error(self) -> np.ndarray:
        """(m, n) :attr:`StepInfo.saturation_error` of every step, m."""
        return self._stack("saturation_error")

    @property
    def saturated(self) -> np.ndarray:
        """(m, n) bool, where saturation acted."""
        return self._stack("saturated", bool)


@per_object
def _bound(ctrl: FormationController, dt: float, substeps: int):
    """``(buffer, evaluate, (state, reference, parameters), out)``: :func:`period_law` (or, for
    ``substeps`` 0, :func:`flat_step_law`) bound to NumPy arrays with ``ctrl``'s parameters for
    control period ``dt``. The caller writes ``state`` and ``reference``, evaluates and reads
    ``out``: a call converts nothing (a conversion to CasADi costs ~20 us, a compiled period ~10
    us)."""
    n = ctrl.n_agents
    Phi, g0, g1 = consensus_step_matrices(ctrl.graph, ctrl.gamma, dt)
    parameters = pack_parameters({
        "K": ctrl._K, "a": ctrl._a, "Phi": Phi, "g0": g0, "g1": g1, "J": ctrl._J,
        "offsets": ctrl.formation.offsets, "d": ctrl._d_vec, "gamma": ctrl.gamma,
        "v_max": ctrl.v_max, "omega_max": ctrl.omega_max, "dt": dt})
    fn = period_law(n, substeps) if substeps else flat_step_law(n)
    arrays = (np.zeros(6 * n), np.zeros(5 if substeps else 6), parameters)
    out = np.zeros((10 if substeps else 15) * n)
    buf, evaluate = fn.buffer()
    for i, arr in enumerate(arrays):
        buf.set_arg(i, memoryview(arr))
    buf.set_res(0, memoryview(out))
    return buf, evaluate, arrays, out


def _evaluate(ctrl: FormationController, state: FleetState, dt: float, substeps: int,
              reference) -> np.ndarray:
    """A copy of the output of :func:`_bound`'s function at ``state`` and ``reference``."""
    n = ctrl.n_agents
    buf, evaluate, (x, r, _), out = _bound(ctrl, dt, substeps)
    x[:3 * n] = state.poses.ravel()
    x[3 * n:] = state.vc_estimates.ravel()
    r[:] = reference
    evaluate()
    if buf.ret():
        raise RuntimeError("evaluation of the formation control law failed")
    return out.copy()


@dataclass(frozen=True, eq=False)
class FormationController:
    """Configuration of the formation controller (Chapters 4 and 5).

    Parameters
    ----------
    formation : offsets of the agents about the virtual centre (n agents).
    graph : communication graph, used both as ``G^vc`` in (4.1) and as ``g_ij`` in (4.8).
    gamma : consensus gain of (4.1), 1/s, > 0.
    alpha : float or (n,), tracking gain of (4.8), 1/s, > 0.
    k : float or (n, n), coupling gain of (4.8), 1/s, > 0 on every edge of the graph.
    d : float or (n,), sensor offset ahead of the wheel axis, m, > 0 — (5.2).
    v_max : limit on |v|, m/s, > 0 (inf for none).
    omega_max : limit on |omega|, rad/s, > 0 (inf for none).

    A graph with an agent unreachable from every leader is accepted (its estimate does not
    converge); :func:`consensus_matrices` rejects such a design.
    """

    formation: Formation
    graph: CommunicationGraph
    gamma: float
    alpha: float | np.ndarray
    k: float | np.ndarray
    d: float | np.ndarray
    v_max: float = np.inf
    omega_max: float = np.inf
    _J: np.ndarray = field(init=False, repr=False)
    _K: np.ndarray = field(init=False, repr=False)
    _a: np.ndarray = field(init=False, repr=False)
    _d_vec: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.formation, Formation):
            raise ConfigError(f"formation must be a Formation, got {type(self.formation).__name__}")
        if not isinstance(self.graph, CommunicationGraph):
            raise ConfigError(
                f"graph must be a CommunicationGraph, got {type(self.graph).__name__}")
        n = self.formation.n_agents
        if self.graph.n_agents != n:
            raise ConfigError(
                f"formation.offsets must have one row per agent of the graph ({self.graph.n_agents}"
                f"), got {n}")
        object.__setattr__(self, "gamma", check_gamma(self.gamma))
        object.__setattr__(self, "alpha", check_alpha(self.alpha, n))
        object.__setattr__(self, "k", check_k(self.k, n, self.graph.adjacency))
        d_vec = check_d(self.d, n)
        d_vec.setflags(write=False)
        object.__setattr__(self, "d", float(d_vec[0]) if np.ndim(self.d) == 0 else d_vec)
        object.__setattr__(self, "_d_vec", d_vec)
        object.__setattr__(self, "v_max", positive("v_max", self.v_max, allow_inf=True))
        object.__setattr__(self, "omega_max", positive("omega_max", self.omega_max, allow_inf=True))
        object.__setattr__(self, "_J", extended_consensus_matrix(self.graph, self.alpha, self.k))
        K, a = consensus_linear_map(self.graph, self.gamma)
        object.__setattr__(self, "_K", K)
        object.__setattr__(self, "_a", a)

    @property
    def n_agents(self) -> int:
        return self.formation.n_agents

    @property
    def J(self) -> np.ndarray:
        """(n, n) error matrix J of (4.9) (corrected diagonal), read-only copy."""
        return self._J.copy()

    def design_report(self) -> DesignReport:
        """Eigenvalues of F and J, reachability and the largest sound step: see
        :func:`~optsample.robots.consensus.design_report`."""
        return design_report(self.graph, self.gamma, self.alpha, self.k)

    # ---- state helpers ------------------------------------------------------------------------
    def initial_state(self, centre, heading: float = 0.0, t: float = 0.0) -> FleetState:
        """Fleet with every sensor exactly at its formation position about ``centre`` (2,) m, every
        agent facing ``heading`` rad, and every estimate ``q_i = [centre, heading]``."""
        c = np.asarray(centre, dtype=float)
        sensors = self.formation.positions(c, heading)
        back = self._d_vec[:, None] * np.array([np.cos(heading), np.sin(heading)])[None, :]
        poses = np.column_stack([sensors - back, np.full(self.n_agents, float(heading))])
        q = np.tile(np.array([c[0], c[1], float(heading)]), (self.n_agents, 1))
        return FleetState(poses, q, t)

    def sensor_positions(self, state: FleetState) -> np.ndarray:
        """(n, 2) sensor positions in m, (5.2)."""
        if state.poses.shape != (self.n_agents, 3):
            return sensor_point(state.poses, self._d_vec)  # its error message
        return sensor_point_unchecked(state.poses, self._d_vec)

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
        d = self.d if np.ndim(self.d) == 0 else self._d_vec[keep]
        return FormationController(
            self.formation.remove_agent(i), graph, self.gamma, self.alpha[keep],
            self.k[np.ix_(keep, keep)], d, self.v_max, self.omega_max)

    def drop_agent(self, state: FleetState, i: int) -> tuple[FormationController, FleetState]:
        """Agent ``i`` drops out (its sensor stops, its edges go): the controller and the state of
        the remaining agents, which keep their offsets, gains and estimates.

        Raises ConfigError (naming the agents, in original indices) when the remaining graph no
        longer connects every agent to a leader."""
        return self.remove_agent(i), state.remove_agent(i)

    # ---- dynamics: the law of optsample.robots.law ---------------------------------------------
    def _checked(self, state: FleetState, dt) -> float:
        if state.n_agents != self.n_agents:
            raise ConfigError(f"state must have {self.n_agents} agents, got {state.n_agents}")
        return positive("dt", dt)

    def step(self, state: FleetState, q_d, qdot_d, dt: float) -> tuple[FleetState, StepInfo]:
        """Advance the fleet by ``dt`` s towards the reference: one evaluation of
        :func:`~optsample.robots.law.step_law`.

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
        dt = self._checked(state, dt)
        q_d = np.asarray(q_d, dtype=float)
        qdot_d = np.asarray(qdot_d, dtype=float)
        if q_d.shape != (3,) or qdot_d.shape != (3,):
            raise ConfigError(
                f"q_d and qdot_d must have shape (3,), got {q_d.shape} and {qdot_d.shape}")
        n = self.n_agents
        y = _evaluate(self, state, dt, 0, np.concatenate([q_d, qdot_d]))
        poses, vc = y[:6 * n].reshape(2, n, 3)
        v, omega, saturated = y[6 * n:9 * n].reshape(3, n)
        u_desired, u_achieved = y[9 * n:13 * n].reshape(2, n, 2)
        tracking_error, saturation_error = y[13 * n:].reshape(2, n)
        info = StepInfo(v, omega, saturated > 0.5, u_desired, u_achieved, tracking_error,
                        saturation_error, state.vc_estimates - q_d[None, :])
        return FleetState(poses, vc, state.t + dt), info

    def advance(self, state: FleetState, centre, velocity, heading: float, dt: float,
                substeps: int) -> tuple[FleetState, PeriodInfo]:
        """``substeps`` steps of :meth:`step` along a straight virtual-centre reference: step ``j``
        has ``q_d = [centre + j dt velocity, heading]`` and ``qdot_d = [velocity, 0]`` (a
        sampling period of a mission, its control period ``dt``), in one call of
        :func:`~optsample.robots.law.period_law` (the same law, compiled).

        Parameters
        ----------
        state : fleet state at the start.
        centre : (2,) m, reference position at the start; velocity : (2,) m/s, held.
        heading : reference heading, rad, held. dt : control period, s, > 0. substeps : >= 1.

        Returns
        -------
        (FleetState after ``substeps * dt``, PeriodInfo)
        """
        dt = self._checked(state, dt)
        substeps = integer("substeps", substeps, 1)
        n = self.n_agents
        y = _evaluate(self, state, dt, substeps,
                      (centre[0], centre[1], velocity[0], velocity[1], heading))
        t = state.t
        for _ in range(substeps):  # the same sum as the step-by-step clock
            t = t + dt
        v, omega, saturated, tracking_error = y[6 * n:].reshape(4, n)
        poses, vc = y[:6 * n].reshape(2, n, 3)
        return FleetState._trusted(poses, vc, t), PeriodInfo(v, omega, saturated > 0.5, tracking_error)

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
