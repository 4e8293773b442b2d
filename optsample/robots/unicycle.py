"""Unicycle kinematics, the sensor point ahead of the wheel axis and its feedback linearisation.

Chapter 5 of the thesis. A unicycle's state is ``[rx, ry, heading]`` (m, m, rad) of the wheel axis
and its control is ``[v, omega]`` (m/s, rad/s), eq. (5.1). The sensor sits a distance ``d > 0`` ahead
of the wheel axis, eq. (5.2); the map from ``(v, omega)`` to the sensor's velocity (5.5) is invertible
exactly when ``d != 0``, and its inverse (5.6) makes the sensor a single integrator (5.7).

The CasADi functions (built once, SX, plain expressions) can be embedded and exported to C.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optsample.checks import positive_array
from optsample.errors import ConfigError

__all__ = [
    "unicycle_function",
    "unicycle_step",
    "unicycle_step_rk4",
    "unicycle_step_numpy",
    "sensor_point_unchecked",
    "sensor_point",
    "sensor_point_function",
    "feedback_linearise_function",
    "sensor_velocity",
]

# Below this |omega dt / 2| the sinc factor uses its Taylor series; the first neglected term,
# a^6 / 5040, is then below 2e-16, and sin(a) / a is accurate to ~1e-14 above it.
_SINC_SERIES_BELOW = 1e-2


def _unicycle_rhs(state, control):
    """Right-hand side of (5.1) for CasADi symbols."""
    heading = state[2]
    v, omega = control[0], control[1]
    return ca.vertcat(v * ca.cos(heading), v * ca.sin(heading), omega)


def _sinc(a):
    """sin(a) / a for CasADi symbols, smooth and NaN-free at a = 0 (value and derivatives).

    The argument of the division is guarded so that neither branch of the ``if_else`` produces a
    NaN, which keeps AD derivatives and generated C finite as well.
    """
    small = ca.fabs(a) < _SINC_SERIES_BELOW
    a_safe = ca.if_else(small, 1.0, a)
    a2 = a * a
    series = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
    return ca.if_else(small, series, ca.sin(a_safe) / a_safe)


def _build_functions() -> tuple[ca.Function, ca.Function, ca.Function]:
    state = ca.SX.sym("state", 3)
    control = ca.SX.sym("control", 2)
    dt = ca.SX.sym("dt")

    f = ca.Function(
        "unicycle", [state, control], [_unicycle_rhs(state, control)],
        ["state", "control"], ["state_dot"],
    )

    # Exact solution for constant (v, omega) over dt:
    # r(dt) = r + v dt sinc(omega dt / 2) [cos, sin](heading + omega dt / 2).
    half = control[1] * dt / 2.0
    chord = control[0] * dt * _sinc(half)
    mid = state[2] + half
    exact = ca.vertcat(
        state[0] + chord * ca.cos(mid),
        state[1] + chord * ca.sin(mid),
        state[2] + control[1] * dt,
    )
    step = ca.Function(
        "unicycle_step", [state, control, dt], [exact],
        ["state", "control", "dt"], ["state_next"],
    )

    k1 = _unicycle_rhs(state, control)
    k2 = _unicycle_rhs(state + dt / 2 * k1, control)
    k3 = _unicycle_rhs(state + dt / 2 * k2, control)
    k4 = _unicycle_rhs(state + dt * k3, control)
    rk4 = ca.Function(
        "unicycle_step_rk4", [state, control, dt], [state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
        ["state", "control", "dt"], ["state_next"],
    )
    return f, step, rk4


unicycle_function, unicycle_step, unicycle_step_rk4 = _build_functions()
# unicycle_function:  "unicycle"  ["state" (3,), "control" (2,)] -> ["state_dot" (3,)], eq. (5.1).
# unicycle_step:      "unicycle_step" ["state", "control", "dt"] -> ["state_next"], exact for
#                     constant (v, omega); sinc form with a series branch, finite at omega = 0.
# unicycle_step_rk4:  same signature, one classical RK4 step of (5.1).


def unicycle_step_numpy(poses: np.ndarray, controls: np.ndarray, dt: float) -> np.ndarray:
    """Exact unicycle step for constant (v, omega), vectorised over agents (NumPy twin of
    :data:`unicycle_step`).

    Parameters
    ----------
    poses : (n, 3) array of [rx, ry, heading] in m, m, rad.
    controls : (n, 2) array of [v, omega] in m/s, rad/s, held constant over the step.
    dt : step in s.

    Returns
    -------
    (n, 3) array of the poses after ``dt`` — exact solution of eq. (5.1).
    """
    poses = np.asarray(poses, dtype=float)
    controls = np.asarray(controls, dtype=float)
    half = controls[:, 1] * dt / 2.0
    chord = controls[:, 0] * dt * np.sinc(half / np.pi)  # np.sinc(x) = sin(pi x) / (pi x)
    mid = poses[:, 2] + half
    return np.column_stack([
        poses[:, 0] + chord * np.cos(mid),
        poses[:, 1] + chord * np.sin(mid),
        poses[:, 2] + controls[:, 1] * dt,
    ])


def check_d(d, n: int) -> np.ndarray:
    """The sensor offsets d of (5.2) as an (n,) array (a copy); scalar broadcast; ConfigError
    unless finite and > 0."""
    return positive_array("d", d, n, why=" (the feedback linearisation (5.6) is singular at d = 0)")


def _check_poses(poses) -> np.ndarray:
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ConfigError(f"poses must have shape (n, 3) [rx, ry, heading], got shape {p.shape}")
    return p


def sensor_point(poses: np.ndarray, d) -> np.ndarray:
    """Sensor positions a distance ``d`` ahead of the wheel axis, eq. (5.2).

    Parameters
    ----------
    poses : (n, 3) array of [rx, ry, heading] in m, m, rad.
    d : float or (n,) array, sensor offset in m (> 0).

    Returns
    -------
    (n, 2) array of sensor positions [x, y] in m.
    """
    p = _check_poses(poses)
    return sensor_point_unchecked(p, check_d(d, p.shape[0]))


def sensor_point_unchecked(poses: np.ndarray, d: np.ndarray) -> np.ndarray:
    """:func:`sensor_point` for poses (n, 3) and offsets d (n,) already checked (the formation
    controller's own state, at every step of a mission, where the checks cost more than (5.2))."""
    head = np.empty((poses.shape[0], 2))
    np.cos(poses[:, 2], out=head[:, 0])
    np.sin(poses[:, 2], out=head[:, 1])
    return poses[:, :2] + d[:, None] * head


def sensor_velocity(poses: np.ndarray, controls: np.ndarray, d) -> np.ndarray:
    """Sensor-point velocity for given (v, omega), eq. (5.3)/(5.5).

    Parameters
    ----------
    poses : (n, 3) array of [rx, ry, heading] in m, m, rad.
    controls : (n, 2) array of [v, omega] in m/s, rad/s.
    d : float or (n,) array, sensor offset in m (> 0).

    Returns
    -------
    (n, 2) array of sensor velocities [xdot, ydot] in m/s.
    """
    p = _check_poses(poses)
    d_arr = check_d(d, p.shape[0])
    c = np.asarray(controls, dtype=float)
    cos_h, sin_h = np.cos(p[:, 2]), np.sin(p[:, 2])
    v, omega = c[:, 0], c[:, 1]
    return np.column_stack([
        v * cos_h - d_arr * sin_h * omega,
        v * sin_h + d_arr * cos_h * omega,
    ])


def _build_sensor_functions() -> tuple[ca.Function, ca.Function]:
    state = ca.SX.sym("state", 3)
    d = ca.SX.sym("d")
    u = ca.SX.sym("u", 2)
    sensor = ca.vertcat(state[0] + d * ca.cos(state[2]), state[1] + d * ca.sin(state[2]))
    sp = ca.Function("sensor_point", [state, d], [sensor], ["state", "d"], ["sensor"])
    c, s = ca.cos(state[2]), ca.sin(state[2])
    control = ca.vertcat(c * u[0] + s * u[1], (-s * u[0] + c * u[1]) / d)
    fl = ca.Function(
        "feedback_linearise", [state, u, d], [control], ["state", "u", "d"], ["control"])
    return sp, fl


sensor_point_function, feedback_linearise_function = _build_sensor_functions()
