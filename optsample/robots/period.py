"""One sampling period of the formation controller as a compiled CasADi function.

:meth:`~optsample.robots.controller.FormationController.advance` runs ``substeps`` control periods
of :meth:`~optsample.robots.controller.FormationController.step` along a straight reference. In
NumPy that is about 60 small array operations per control period, whose call overhead (not their
arithmetic) dominates a mission's time with 4 agents. Here the same equations, (4.1), (4.8)/(4.9),
(5.6) with the speed limits and the exact unicycle step (5.1), are written once in real arithmetic
(``exp(i a) = cos a + i sin a``) as an SX graph for ``n`` agents and ``substeps`` periods and
JIT-compiled to C: one C call per sampling period. The controller's matrices are inputs, so one
compiled function serves every controller with the same ``n`` and ``substeps`` (cached per
process). The numbers equal the NumPy ones up to rounding (libm against NumPy's own ``exp``,
``sin``, ``cos``; a different order of the sums in the matrix products): tests/test_speed.py.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["period_function", "pack_params", "N_SCALARS"]

_CACHE: dict[tuple[int, int], ca.Function | None] = {}

#: Scalars at the end of the parameter vector: gamma, v_max, omega_max, dt.
N_SCALARS = 4


def _eps() -> float:
    return float(np.finfo(float).eps)


def pack_params(K, a, Phi, g0, g1, J, offsets, d, gamma, v_max, omega_max, dt) -> np.ndarray:
    """The parameter vector of :func:`period_function`: ``K, Phi, J`` (n, n) row-major, ``a, g0,
    g1`` (n,), offsets (n, 2) as x then y, ``d`` (n,), then the scalars."""
    off = np.asarray(offsets, dtype=float)
    parts = [np.asarray(K, float).ravel(), np.asarray(a, float), np.asarray(Phi, float).ravel(),
             np.asarray(g0, float), np.asarray(g1, float), np.asarray(J, float).ravel(),
             off[:, 0], off[:, 1], np.asarray(d, float),
             np.array([gamma, min(v_max, 1e300), min(omega_max, 1e300), dt], dtype=float)]
    return np.ascontiguousarray(np.concatenate(parts))


def period_function(n: int, substeps: int) -> ca.Function | None:
    """``(x, u, par) -> y``, or None when no C compiler works.

    ``x`` (6n,): poses (n, 3) then vc_estimates (n, 3), row-major; ``u`` (5,): centre (2,) m,
    velocity (2,) m/s, heading rad; ``par``: :func:`pack_params`. ``y`` (10n,): poses and
    vc_estimates after ``substeps`` periods (6n), the last period's ``v`` and ``omega`` (2n),
    saturated in any period as 0/1 (n), and the final tracking error (n) in m.
    """
    key = (int(n), int(substeps))
    if key in _CACHE:
        return _CACHE[key]
    from optsample.jitcache import jit_or_vm as _jit_or_vm

    x = ca.SX.sym("x", 6 * n)
    u = ca.SX.sym("u", 5)
    npar = 3 * n * n + 3 * n + 3 * n + N_SCALARS
    par = ca.SX.sym("par", npar)
    i = 0

    def take(m):
        nonlocal i
        out = par[i:i + m]
        i += m
        return out

    K = ca.reshape(take(n * n), n, n).T  # row-major in par
    a = take(n)
    Phi = ca.reshape(take(n * n), n, n).T
    g0 = take(n)
    g1 = take(n)
    J = ca.reshape(take(n * n), n, n).T
    offx, offy, d = take(n), take(n), take(n)
    gamma, v_max, omega_max, dt = (par[i + k] for k in range(N_SCALARS))
    poses = ca.reshape(x[:3 * n], 3, n).T
    q = ca.reshape(x[3 * n:], 3, n).T
    chi, vel, hd = u[0:2], u[2:4], u[4]
    qdot_d = ca.vertcat(vel, 0)
    px, py, th = poses[:, 0], poses[:, 1], poses[:, 2]
    sat = ca.SX.zeros(n)
    ones = ca.DM.ones(n)
    eps = _eps()
    v = omega = None
    for j in range(int(substeps)):
        c_j = chi + (j * dt) * vel
        c0 = (qdot_d + gamma * ca.vertcat(c_j, hd)).T  # (1, 3)
        qdot = ca.mtimes(K, q) + ca.mtimes(a, c0)
        q_next = ca.mtimes(Phi, q) + ca.mtimes(g0, c0) + ca.mtimes(g1, gamma * qdot_d.T)
        cq, sq = ca.cos(q[:, 2]), ca.sin(q[:, 2])
        rox, roy = cq * offx - sq * offy, sq * offx + cq * offy
        rdx, rdy = q[:, 0] + rox, q[:, 1] + roy
        rddx, rddy = qdot[:, 0] - qdot[:, 2] * roy, qdot[:, 1] + qdot[:, 2] * rox
        ch, sh = ca.cos(th), ca.sin(th)
        rx, ry = px + d * ch, py + d * sh
        ux = rddx + ca.mtimes(J, rx - rdx)
        uy = rddy + ca.mtimes(J, ry - rdy)
        v = ux * ch + uy * sh
        omega = (uy * ch - ux * sh) / d
        av, ao = ca.fabs(v), ca.fabs(omega)
        sv = ca.if_else(av > v_max, v_max / av, ones)
        so = ca.if_else(ao > omega_max, omega_max / ao, ones)
        scale = ca.fmin(sv, so)
        sat = ca.fmax(sat, scale < 1)
        v, omega = v * scale, omega * scale
        half = omega * (dt / 2)
        xs = math.pi * (half / math.pi)
        ys = ca.if_else(xs == 0, eps * ones, xs)
        chord = v * dt * (ca.sin(ys) / ys)
        ang = th + half
        px, py = px + chord * ca.cos(ang), py + chord * ca.sin(ang)
        th = th + omega * dt
        q = q_next
    sx, sy = px + d * ca.cos(th), py + d * ca.sin(th)
    cq, sq = ca.cos(q[:, 2]), ca.sin(q[:, 2])
    ex = sx - (q[:, 0] + cq * offx - sq * offy)
    ey = sy - (q[:, 1] + sq * offx + cq * offy)
    err = ca.sqrt(ex**2 + ey**2)
    poses_out = ca.horzcat(px, py, th)
    y = ca.vertcat(ca.vec(poses_out.T), ca.vec(q.T), v, omega, sat, err)
    fn, compiled = _jit_or_vm(f"controller_period_{n}_{substeps}", [x, u, par], [y],
                              ["x", "u", "par"], ["y"], None)
    _CACHE[key] = fn if compiled else None
    return _CACHE[key]
