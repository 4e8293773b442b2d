"""Greedy D-optimal gradient ascent of the formation's virtual centre, eqs. (6.4)-(6.6).

``J(chi) = log det( S (F_past + F_next(chi)) S + regularisation I )`` with

* ``F_past`` the Fisher information (6.2) of the samples taken so far, at the current estimate;
* ``F_next(chi)`` that of the next samples, one per agent at its formation position about ``chi``
  (rotated by the centre's heading, (4.8)) at the next sampling time;
* ``S = diag(s)`` the parameter scale (:func:`optsample.estimation.parameter_scale`), since
  ``C0 ~ 1e6`` beside ``D ~ 0.07``; ``log det`` for the thesis's ``det`` (the same maximiser,
  without overflow; docs/thesis-notes.md). ``regularisation`` keeps ``J`` finite while the samples
  do not identify every parameter.

The velocity is ``v = epsilon dJ/dchi`` saturated at ``v_sat`` (6.6), the gradient exact (CasADi
AD), from one graph per model and formation with the estimate, ``F_past``, the scale, the time,
the heading and the wind as inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from optsample.checks import positive
from optsample.estimation import fim_expression, logdet_expression, parameter_scale
from optsample.memo import per_object
from optsample.planning.protocol import PlanContext, PlanDecision
from optsample.robots import Formation

__all__ = ["GreedyDOptimal", "saturate", "greedy_function"]


def saturate(v: np.ndarray, v_sat: float) -> np.ndarray:
    """Eq. (6.6): ``v`` if ``|v| < v_sat``, else ``v / |v| * v_sat``. (2,) m/s -> (2,) m/s."""
    v = np.asarray(v, dtype=float)
    speed = float(np.linalg.norm(v))
    if speed >= v_sat and speed > 0:
        return v / speed * v_sat
    return v


def formation_points(formation: Formation, chi, heading, t):
    """Symbolic sample points ``(n_agents, 3)`` of the formation about centre ``chi`` (2,) m with
    its offsets rotated by ``heading`` (4.8), all at time ``t`` (s): rows ``[x, y, t]`` (3.10)."""
    off = formation.offsets
    n = formation.n_agents
    c, sn = ca.cos(heading), ca.sin(heading)
    xs = [chi[0] + c * off[i, 0] - sn * off[i, 1] for i in range(n)]
    ys = [chi[1] + sn * off[i, 0] + c * off[i, 1] for i in range(n)]
    return ca.horzcat(ca.vertcat(*xs), ca.vertcat(*ys), ca.repmat(t, n, 1))


def greedy_function(model, formation: Formation, *, noise_std: float, regularisation: float) -> ca.Function:
    """The CasADi function ``greedy_dopt`` of the criterion and its exact gradient.

    Inputs: ``chi`` (2,) m, ``heading`` rad, ``theta`` (p,), ``F_past`` (p, p) unscaled FIM of the
    samples so far, ``scale`` (p,), ``t`` (s) time of the next samples, ``wind`` (2,) m/s.
    Outputs: ``J`` (module docstring) and ``dJ_dchi`` (2,).
    """
    p = model.n_params
    chi = ca.SX.sym("chi", 2)
    heading = ca.SX.sym("heading")
    theta = ca.SX.sym("theta", p)
    F_past = ca.SX.sym("F_past", p, p)
    s = ca.SX.sym("scale", p)
    t = ca.SX.sym("t")
    wind = ca.SX.sym("wind", 2)
    q = formation_points(formation, chi, heading, t)
    F_next = fim_expression(model, q, theta, wind, noise_std=noise_std, scale=s)
    S = ca.diag(s)
    F_total = ca.mtimes([S, F_past, S]) + F_next + regularisation * ca.SX.eye(p)
    J = logdet_expression(F_total, floor=regularisation * 1e-6)
    grad = ca.gradient(J, chi)
    return ca.Function("greedy_dopt", [chi, heading, theta, F_past, s, t, wind], [J, grad],
                       ["chi", "heading", "theta", "F_past", "scale", "t", "wind"],
                       ["J", "dJ_dchi"])


@per_object
def _cached_greedy_function(model, offsets: bytes, n_agents: int, noise_std: float,
                            regularisation: float) -> ca.Function:
    """:func:`greedy_function` of the formation of ``offsets`` (its (n_agents, 2) float64 bytes),
    built once per model, formation, noise std and regularisation (a study makes a planner per
    mission; the graph is the same)."""
    formation = Formation(np.frombuffer(offsets).reshape(n_agents, 2))
    return greedy_function(model, formation, noise_std=noise_std, regularisation=regularisation)


def ascent_decision(J: float, g: np.ndarray, epsilon: float, v_sat: float,
                    **info) -> PlanDecision:
    """The decision of (6.6) for the criterion ``J`` and its gradient ``g`` (2,): ``epsilon g``
    saturated at ``v_sat`` m/s (mode "greedy"), or a hold when either is not finite."""
    if not (np.isfinite(J) and np.all(np.isfinite(g))):
        return PlanDecision(np.zeros(2), mode="hold", info={"J": J, "reason": "non-finite"})
    v_raw = epsilon * g
    return PlanDecision(saturate(v_raw, v_sat), mode="greedy",
                        info={"J": J, "grad_norm": float(np.linalg.norm(g)), **info,
                              "saturated": bool(np.linalg.norm(v_raw) >= v_sat)})


@dataclass(eq=False)
class GreedyDOptimal:
    """Greedy D-optimal planner of Section 6.1: ``v = epsilon dJ/dchi``, saturated at ``v_sat``.

    Parameters
    ----------
    model : PlumeModel the leader fits.
    formation : the formation whose sensor positions take the next samples.
    noise_std : measurement noise standard deviation (concentration units), > 0 — (6.2).
    epsilon : gain of (6.6), m^2/s per unit of J (J is dimensionless), > 0.
    v_sat : saturation speed of the virtual centre (6.6), m/s, > 0.
    Ts : sampling time in s: the next samples are taken at ``ctx.t + Ts``.
    regularisation : added to the scaled FIM before the log det, > 0.

    Examples
    --------
    Either side of the source, the ascent direction of log det points towards it (the plume is
    symmetric about its centre, so the gradients are mirror images):

    >>> import numpy as np
    >>> from optsample.models import plume_model
    >>> from optsample.robots import Formation
    >>> from optsample.planning.greedy import GreedyDOptimal
    >>> model = plume_model("advection-diffusion-2d")
    >>> planner = GreedyDOptimal(model, Formation.square(6.0), noise_std=0.1, epsilon=1.0,
    ...                          v_sat=1.0, Ts=1.0)
    >>> theta = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])
    >>> _, west = planner.objective([60.0, 80.0], 0.0, theta, np.zeros((7, 7)), t=300.0)
    >>> _, east = planner.objective([100.0, 80.0], 0.0, theta, np.zeros((7, 7)), t=300.0)
    >>> bool(west[0] > 0 > east[0]), bool(np.allclose(west, -east, rtol=1e-5))
    (True, True)
    """

    model: object
    formation: Formation
    noise_std: float
    epsilon: float
    v_sat: float
    Ts: float
    regularisation: float = 1e-6
    name: str = "greedy"
    _fn: ca.Function = field(init=False, repr=False)
    _scale_of: tuple | None = field(default=None, init=False, repr=False)
    _buf_slot: tuple | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        for key in ("noise_std", "epsilon", "v_sat", "Ts", "regularisation"):
            setattr(self, key, positive(f"greedy.{key}", getattr(self, key)))
        off = np.ascontiguousarray(self.formation.offsets, dtype=float)
        self._fn = _cached_greedy_function(self.model, off.tobytes(), len(off), self.noise_std,
                                           self.regularisation)

    @property
    def function(self) -> ca.Function:
        """The ``greedy_dopt`` CasADi function (built once)."""
        return self._fn

    def objective(self, chi, heading: float, theta, F_past, t: float, wind=None,
                  scale=None) -> tuple[float, np.ndarray]:
        """``(J, dJ/dchi)`` at centre ``chi`` (2,) m for next samples at time ``t`` (s)."""
        theta = np.asarray(theta, dtype=float)
        if scale is None:  # the estimate changes only at a fit: its scale is kept until then
            key = theta.tobytes()
            if self._scale_of is not None and self._scale_of[0] == key:
                s = self._scale_of[1]
            else:
                s = np.asarray(parameter_scale(self.model, theta), dtype=float)
                self._scale_of = (key, s)
        else:
            s = np.asarray(scale, float)
        w = np.zeros(2) if wind is None else np.asarray(wind, dtype=float)
        # a FunctionBuffer bound to these arrays: a Function call without its DM conversions
        buf, evaluate, args, J_out, g_out = self._buffer()
        args[0][:] = np.asarray(chi, float).reshape(2)
        args[1][0] = float(heading)
        args[2][:] = theta.reshape(-1)
        args[3][:] = np.asarray(F_past, float).reshape(-1, order="F")
        args[4][:] = np.asarray(s, float).reshape(-1)
        args[5][0] = float(t)
        args[6][:] = w.reshape(-1)
        evaluate()
        if buf.ret():
            raise RuntimeError("evaluation of the greedy criterion failed")
        return float(J_out[0]), g_out.copy()

    def _buffer(self):
        """(FunctionBuffer, evaluate, input arrays, J (1,), dJ_dchi (2,)), made once."""
        if self._buf_slot is None:
            fn = self._fn
            args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
            J_out, g_out = np.zeros(1), np.zeros(2)
            buf, evaluate = fn.buffer()
            for i, a in enumerate(args):
                buf.set_arg(i, memoryview(a))
            buf.set_res(0, memoryview(J_out))
            buf.set_res(1, memoryview(g_out))
            self._buf_slot = (buf, evaluate, args, J_out, g_out)  # keeps the bound arrays alive
        return self._buf_slot

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """Eq. (6.6) at the context's centre, estimate and FIM."""
        J, g = self.objective(ctx.centre, ctx.heading, ctx.theta_hat, ctx.fim, ctx.t + self.Ts,
                              ctx.wind_model)
        return ascent_decision(J, g, self.epsilon, self.v_sat)
