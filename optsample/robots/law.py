"""The formation control law, written once as CasADi functions.

:func:`step_law` is one control period for ``n`` agents: the consensus (4.1) and its exact
step, the extended consensus (4.8)/(4.9), the feedback linearisation (5.6) with the speed limits,
and the exact unicycle step (5.1) under a zero-order hold. :func:`period_law` chains
``substeps`` of it along a straight reference (compiled by :func:`optsample.jitcache.jit_or_vm`);
:func:`flat_step_law` is the law on flat arrays. The matrices are inputs, so one function serves
every controller with the same ``n``.

Inputs of :func:`step_law`
--------------------------
poses (n, 3) [rx, ry, heading] m, m, rad; vc_estimates (n, 3) ``q_i``; q_d (3,) reference at the
start of the step; qdot_d (3,) its derivative, held; then the parameters :data:`PARAMS`:
K (n, n) 1/s and a (n,) of (4.1) as ``qdot = K q + a (qdot_d + gamma q_d)^T``; Phi (n, n), g0 (n,)
s, g1 (n,) s^2 its exact step (:func:`~optsample.robots.consensus.consensus_step_matrices`);
J (n, n) 1/s of (4.9); offsets (n, 2) m; d (n,) m; gamma 1/s; v_max m/s; omega_max rad/s; dt s.

Outputs: poses_next, vc_next (n, 3); v, omega (n,) applied (after saturation); saturated (n,) 0/1;
u_desired, u_achieved (n, 2) m/s; tracking_error (n,) m, ``|sensor - r^d(q_next)|`` at the end;
saturation_error (n,) m, distance between the sensor and where the unsaturated controls would
have put it.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from optsample.jitcache import jit_or_vm

__all__ = ["step_law", "flat_step_law", "period_law", "pack_parameters", "PARAMS"]

#: The parameter inputs shared by :func:`step_law` and :func:`period_law`, in order.
PARAMS = ("K", "a", "Phi", "g0", "g1", "J", "offsets", "d", "gamma", "v_max", "omega_max", "dt")

_STEP_OUT = ("poses_next", "vc_next", "v", "omega", "saturated", "u_desired", "u_achieved",
             "tracking_error", "saturation_error")


def _shapes(n: int) -> dict[str, tuple[int, int]]:
    shapes = {"K": (n, n), "a": (n, 1), "Phi": (n, n), "g0": (n, 1), "g1": (n, 1), "J": (n, n),
              "offsets": (n, 2), "d": (n, 1)}
    return {name: shapes.get(name, (1, 1)) for name in PARAMS}


def pack_parameters(values: dict) -> np.ndarray:
    """The ``parameters`` input of :func:`period_law`: the :data:`PARAMS` of ``values`` (NumPy
    arrays of the shapes above, or floats) flattened column-major, one after the other."""
    return np.concatenate([np.asarray(values[name], dtype=float).ravel(order="F")
                           for name in PARAMS])


def _unicycle(px, py, th, v, omega, dt):
    """Exact step of (5.1) with (v, omega) held over dt: chord ``v dt sinc(omega dt / 2)`` at the
    mid-step heading; sinc computed as ``np.sinc`` does (``eps`` stands in for 0)."""
    half = omega * (dt / 2)
    xs = math.pi * (half / math.pi)
    ys = ca.if_else(xs == 0, float(np.finfo(float).eps) * ca.DM.ones(xs.shape[0]), xs)
    chord = v * dt * (ca.sin(ys) / ys)
    ang = th + half
    return px + chord * ca.cos(ang), py + chord * ca.sin(ang), th + omega * dt


@functools.cache
def step_law(n: int) -> ca.Function:
    """One control period for ``n`` agents (inputs and outputs in the module docstring)."""
    p = {name: ca.SX.sym(name, *shape) for name, shape in _shapes(n).items()}
    poses, q = ca.SX.sym("poses", n, 3), ca.SX.sym("vc_estimates", n, 3)
    q_d, qdot_d = ca.SX.sym("q_d", 3), ca.SX.sym("qdot_d", 3)
    gamma, d, dt, J = p["gamma"], p["d"], p["dt"], p["J"]
    offx, offy = p["offsets"][:, 0], p["offsets"][:, 1]
    # (4.1): qdot = K q + a c0 and its exact step with the reference q_d + s qdot_d
    c0 = (qdot_d + gamma * q_d).T
    qdot = ca.mtimes(p["K"], q) + ca.mtimes(p["a"], c0)
    q_next = (ca.mtimes(p["Phi"], q) + ca.mtimes(p["g0"], c0)
              + ca.mtimes(p["g1"], gamma * qdot_d.T))
    # (4.8): r_i^d = q_i,xy + R(theta_i) off_i and its derivative; u = rdot^d + J (r - r^d)
    cq, sq = ca.cos(q[:, 2]), ca.sin(q[:, 2])
    rox, roy = cq * offx - sq * offy, sq * offx + cq * offy
    rdx, rdy = q[:, 0] + rox, q[:, 1] + roy
    rddx, rddy = qdot[:, 0] - qdot[:, 2] * roy, qdot[:, 1] + qdot[:, 2] * rox
    px, py, th = poses[:, 0], poses[:, 1], poses[:, 2]
    ch, sh = ca.cos(th), ca.sin(th)
    ux = rddx + ca.mtimes(J, px + d * ch - rdx)
    uy = rddy + ca.mtimes(J, py + d * sh - rdy)
    # (5.6), then one common scale per agent for the limits (keeps the direction of u)
    v_free = ux * ch + uy * sh
    omega_free = (uy * ch - ux * sh) / d
    ones = ca.DM.ones(n)
    av, ao = ca.fabs(v_free), ca.fabs(omega_free)
    scale = ca.fmin(ca.if_else(av > p["v_max"], p["v_max"] / av, ones),
                    ca.if_else(ao > p["omega_max"], p["omega_max"] / ao, ones))
    v, omega = v_free * scale, omega_free * scale
    nx, ny, nth = _unicycle(px, py, th, v, omega, dt)
    sx, sy = nx + d * ca.cos(nth), ny + d * ca.sin(nth)
    fx, fy, fth = _unicycle(px, py, th, v_free, omega_free, dt)
    cq, sq = ca.cos(q_next[:, 2]), ca.sin(q_next[:, 2])
    ex = sx - (q_next[:, 0] + cq * offx - sq * offy)
    ey = sy - (q_next[:, 1] + sq * offx + cq * offy)
    outs = [ca.horzcat(nx, ny, nth), q_next, v, omega, scale < 1, ca.horzcat(ux, uy),
            ca.horzcat(ch * v - sh * d * omega, sh * v + ch * d * omega),
            ca.sqrt(ex**2 + ey**2),
            ca.sqrt((fx + d * ca.cos(fth) - sx)**2 + (fy + d * ca.sin(fth) - sy)**2)]
    return ca.Function(f"formation_step_{n}", [poses, q, q_d, qdot_d, *p.values()], outs,
                       ["poses", "vc_estimates", "q_d", "qdot_d", *PARAMS], list(_STEP_OUT))


def _flat_inputs(n: int):
    """``state`` (6n,) symbol (poses then vc_estimates, each (n, 3) row-major), the flat
    ``parameters`` symbol (:func:`pack_parameters`), and the poses, estimates and parameters
    as the matrices :func:`step_law` takes."""
    state = ca.SX.sym("state", 6 * n)
    flat = ca.SX.sym("parameters", sum(r * c for r, c in _shapes(n).values()))
    p, i = {}, 0
    for name, (r, c) in _shapes(n).items():
        p[name] = ca.reshape(flat[i:i + r * c], r, c)
        i += r * c
    return state, flat, p, ca.reshape(state[:3 * n], 3, n).T, ca.reshape(state[3 * n:], 3, n).T


@functools.cache
def flat_step_law(n: int) -> ca.Function:
    """:func:`step_law` on flat arrays, so that a caller binds its arrays once
    (``Function.buffer``): inputs ``state`` (6n,) as in :func:`period_law`, ``reference`` (6,)
    ``[q_d, qdot_d]`` and ``parameters``; output ``step`` (15n,), the outputs of :func:`step_law`
    in their order, each flattened row-major. Evaluated by CasADi's virtual machine (a step is
    for simulations and tests; a mission's periods go through :func:`period_law`)."""
    state, flat, p, poses, q = _flat_inputs(n)
    reference = ca.SX.sym("reference", 6)
    out = step_law(n)(poses=poses, vc_estimates=q, q_d=reference[:3], qdot_d=reference[3:], **p)
    step = ca.vertcat(*(ca.vec(out[name].T) for name in _STEP_OUT))
    return ca.Function(f"formation_flat_step_{n}", [state, reference, flat], [step],
                       ["state", "reference", "parameters"], ["step"])


@functools.cache
def period_law(n: int, substeps: int) -> ca.Function:
    """``substeps`` calls of :func:`step_law` along a straight reference, compiled.

    Flat inputs, so that a mission binds its arrays once (``Function.buffer``): ``state`` (6n,),
    poses then vc_estimates, each (n, 3) row-major; ``reference`` (5,), centre (2,) m and
    velocity (2,) m/s at the start and heading rad (step ``j`` has ``q_d = [centre + j dt
    velocity, heading]``, ``qdot_d = [velocity, 0]``); ``parameters``, :func:`pack_parameters`.
    Output ``period`` (10n,): poses and vc_estimates after the period (6n, as ``state``), the last
    step's v and omega (2n), saturated in any step as 0/1 (n), the last step's tracking_error (n) m.
    """
    law = step_law(n)
    state, flat, p, poses, q = _flat_inputs(n)
    reference = ca.SX.sym("reference", 5)
    centre, velocity, heading = reference[0:2], reference[2:4], reference[4]
    qdot_d = ca.vertcat(velocity, 0)
    sat, out = ca.SX.zeros(n), {}
    for j in range(int(substeps)):
        q_d = ca.vertcat(centre + (j * p["dt"]) * velocity, heading)
        out = law(poses=poses, vc_estimates=q, q_d=q_d, qdot_d=qdot_d, **p)
        poses, q = out["poses_next"], out["vc_next"]
        sat = ca.fmax(sat, out["saturated"])
    period = ca.vertcat(ca.vec(poses.T), ca.vec(q.T), out["v"], out["omega"], sat,
                        out["tracking_error"])
    fn, _ = jit_or_vm(f"formation_period_{n}_{substeps}", [state, reference, flat], [period],
                      ["state", "reference", "parameters"], ["period"], None)
    return fn
