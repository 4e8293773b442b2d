"""Unicycle kinematics (5.1), sensor point (5.2), feedback linearisation (5.6)/(5.7)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from _bounds import central
from _kinematics import rk4_unicycle
from scipy.integrate import solve_ivp

from optsample.errors import ConfigError
from optsample.robots import (
    CommunicationGraph,
    FleetState,
    Formation,
    FormationController,
    feedback_linearise_function,
    sensor_point,
    sensor_point_function,
    sensor_velocity,
    unicycle_function,
    unicycle_step,
    unicycle_step_numpy,
    unicycle_step_rk4,
)


def _fine_rk4(state, control, dt, n_sub=2000):
    """Reference solution: n_sub RK4 substeps of (5.1) in NumPy (tests/_kinematics.py)."""
    return rk4_unicycle([state], [control[0]], [control[1]], dt, n_sub)[0]


@pytest.mark.parametrize("omega", [0.0, 1e-12, -1e-5, 3e-3, 0.7, -2.5])
def test_exact_step_matches_fine_rk4(omega):
    """Oracle: second method, 2000 RK4 substeps of (5.1) (error ~1e-13), incl. omega = 0, 1e-12."""
    state, control, dt = [1.0, -2.0, 0.4], [1.3, omega], 1.7
    exact = np.asarray(unicycle_step(state, control, dt)).ravel()
    assert np.all(np.isfinite(exact))
    np.testing.assert_allclose(exact, _fine_rk4(state, control, dt), atol=1e-11, rtol=0)


def test_rk4_step_is_fourth_order():
    """Oracle: property, one RK4 step's local error against the exact step scales as dt^5."""
    state, control = [0.0, 0.0, 0.3], [1.0, 1.2]
    errs = []
    for dt in (0.2, 0.1):
        e = np.asarray(unicycle_step_rk4(state, control, dt) - unicycle_step(state, control, dt))
        errs.append(np.linalg.norm(e))
    order = np.log2(errs[0] / errs[1])
    assert 4.6 < order < 5.4


@pytest.mark.parametrize("omega", [0.0, 1e-12, 1e-3, 0.9])
def test_exact_step_jacobian_finite_and_matches_differences(omega):
    """Oracle: second method, CasADi AD Jacobian against central differences, to their own error
    (truncation by Richardson, rounding eps |x| / h; tests/_bounds.py); finite at omega=0."""
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    dt = ca.SX.sym("dt")
    z = ca.vertcat(x, u, dt)
    jac = ca.Function("step_jacobian", [x, u, dt], [ca.jacobian(unicycle_step(x, u, dt), z)])
    z0 = np.array([0.5, -1.0, 0.8, 1.1, omega, 0.6])
    J = np.asarray(jac(z0[:3], z0[3:5], z0[5]))
    assert np.all(np.isfinite(J))
    J_fd, tol = central(lambda z: np.asarray(unicycle_step(z[:3], z[3:5], z[5])).ravel(), z0, 1e-6)
    assert np.all(np.abs(J - J_fd) <= tol[None, :]), np.abs(J - J_fd).max(axis=0) / tol


def test_step_usable_with_sx_and_mx():
    """Oracle: second method, the step called with SX and with MX symbols evaluates to the same
    numbers as the direct call, and its MX Jacobian at omega = 0 is finite."""
    state, control, dt = np.array([0.2, 0.1, -0.4]), np.array([0.8, 0.0]), 0.5
    direct = np.asarray(unicycle_step(state, control, dt)).ravel()
    for sym in (ca.SX, ca.MX):
        x = sym.sym("x", 3)
        u = sym.sym("u", 2)
        out = unicycle_step(x, u, dt)
        f = ca.Function("f", [x, u], [out, ca.jacobian(out, u)])
        val, jac = f(state, control)
        np.testing.assert_allclose(np.asarray(val).ravel(), direct, atol=1e-15)
        assert np.all(np.isfinite(np.asarray(jac)))
    assert unicycle_step.name_in() == ["state", "control", "dt"]
    assert unicycle_step.name_out() == ["state_next"]
    assert unicycle_function.name_in() == ["state", "control"]
    assert unicycle_function.name_out() == ["state_dot"]


def test_numpy_step_matches_casadi_step():
    """Oracle: second method, the NumPy twin against the CasADi function, omega 0 included."""
    rng = np.random.default_rng(3)
    poses = rng.normal(size=(6, 3))
    controls = rng.normal(size=(6, 2))
    controls[0, 1] = 0.0
    controls[1, 1] = 1e-12
    got = unicycle_step_numpy(poses, controls, 0.3)
    want = np.array([np.asarray(unicycle_step(p, c, 0.3)).ravel() for p, c in zip(poses, controls)])
    np.testing.assert_allclose(got, want, atol=1e-14)


def test_sensor_point_and_its_function():
    """Oracle: analytic (5.2), heading pi/2 puts the sensor d straight up; CasADi twin agrees."""
    poses = np.array([[1.0, 2.0, np.pi / 2], [0.0, 0.0, 0.0]])
    s = sensor_point(poses, 0.5)
    np.testing.assert_allclose(s, [[1.0, 2.5], [0.5, 0.0]], atol=1e-15)
    for p, d in zip(poses, (0.5, 0.5)):
        np.testing.assert_allclose(np.asarray(sensor_point_function(p, d)).ravel(),
                                   sensor_point(p[None, :], d)[0], atol=1e-15)


def test_feedback_linearisation_inverts_5_5():
    """Oracle: property, (5.5) applied to the (v, omega) of (5.6) returns u (round-off: a rotation
    and its inverse on O(1) values, ~1e-16; asserted 1e-13)."""
    rng = np.random.default_rng(0)
    poses = rng.normal(size=(5, 3))
    u = rng.normal(size=(5, 2))
    d = np.array([0.1, 0.2, 0.3, 0.5, 1.0])
    for i in range(5):
        control = np.asarray(feedback_linearise_function(poses[i], u[i], d[i])).ravel()
        np.testing.assert_allclose(sensor_velocity(poses[i:i + 1], control[None, :], d[i])[0],
                                   u[i], atol=1e-13)


@pytest.mark.parametrize("d", [0.0, -0.1, np.nan])
def test_sensor_offset_rejects_nonpositive_d(d):
    """Oracle: specification, d <= 0 makes (5.6) singular and must raise ConfigError naming d."""
    with pytest.raises(ConfigError, match="d must be > 0"):
        sensor_velocity(np.zeros((1, 3)), np.ones((1, 2)), d)
    with pytest.raises(ConfigError, match="d must be > 0"):
        FormationController(Formation.from_offsets([[0.0, 0.0]]), CommunicationGraph.chain(1),
                            gamma=1.0, alpha=1.0, k=1.0, d=d)


def test_saturation_keeps_direction_and_limits():
    """Oracle: property. The law scales (v, omega) of an agent by one factor, so both limits hold
    and the sensor velocity (5.5), linear in (v, omega), keeps its direction: u_achieved is
    parallel to u_desired (cross product ~eps |u|^2, asserted 1e-13 relative), shorter where
    saturated, and equal where not. Agent 0 starts 10 m off its slot (asks ~10 m/s), agent 1 in
    its slot hears agent 0 with k = 1e-3 (asks ~1e-2 m/s)."""
    ctrl = FormationController(Formation.line(2, 2.0), CommunicationGraph.chain(2), gamma=1.0,
                               alpha=1.0, k=1e-3, d=0.3, v_max=1.0, omega_max=0.4)
    s0 = ctrl.initial_state([0.0, 0.0], 0.3)
    s0 = FleetState(s0.poses + np.array([[6.0, -8.0, 0.0], [0.0, 0.0, 0.0]]), s0.vc_estimates)
    _, info = ctrl.step(s0, [0.0, 0.0, 0.3], [0.0, 0.0, 0.0], 0.1)
    assert info.saturated.tolist() == [True, False]
    assert np.all(np.abs(info.v) <= 1.0 * (1 + 1e-15))
    assert np.all(np.abs(info.omega) <= 0.4 * (1 + 1e-15))
    u, ua = info.u_desired, info.u_achieved
    cross = (u[:, 0] * ua[:, 1] - u[:, 1] * ua[:, 0]) / (np.linalg.norm(u, axis=1)
                                                          * np.linalg.norm(ua, axis=1))
    np.testing.assert_allclose(cross, 0.0, atol=1e-13)
    assert np.linalg.norm(ua[0]) < np.linalg.norm(u[0])
    np.testing.assert_allclose(ua[1], u[1], rtol=1e-13)


def _circle(t):
    """Circle of radius 3 m at 0.4 rad/s: position, velocity."""
    w, R = 0.4, 3.0
    return (np.array([R * np.cos(w * t), R * np.sin(w * t)]),
            np.array([-R * w * np.sin(w * t), R * w * np.cos(w * t)]))


def _figure_eight(t):
    """Gerono lemniscate x = 4 sin(wt), y = 2 sin(2wt), w = 0.3 rad/s."""
    w = 0.3
    return (np.array([4 * np.sin(w * t), 2 * np.sin(2 * w * t)]),
            np.array([4 * w * np.cos(w * t), 4 * w * np.cos(2 * w * t)]))


@pytest.mark.parametrize("reference", [_circle, _figure_eight], ids=["circle", "figure-eight"])
def test_continuous_tracking_error_follows_single_integrator(reference):
    """Oracle: analytic solution of (5.7) under u = rdot_d - alpha e: e(t) = exp(-alpha t) e(0).
    The closed loop (5.1) + (5.6) is integrated by DOP853 (rtol 1e-12); agreement to 1e-8 m."""
    alpha, d = 0.8, 0.25
    pose0 = np.array([1.0, -0.5, 2.0])

    def rhs(t, p):
        r_d, rdot_d = reference(t)
        e = sensor_point(p[None, :], d)[0] - r_d
        control = feedback_linearise_function(p, rdot_d - alpha * e, d)
        return np.asarray(unicycle_function(p, control)).ravel()

    t_eval = np.linspace(0.0, 12.0, 25)
    sol = solve_ivp(rhs, (0.0, 12.0), pose0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=t_eval)
    e0 = sensor_point(pose0[None, :], d)[0] - reference(0.0)[0]
    for t, p in zip(sol.t, sol.y.T):
        e = sensor_point(p[None, :], d)[0] - reference(t)[0]
        np.testing.assert_allclose(e, np.exp(-alpha * t) * e0, atol=1e-8)


@pytest.mark.parametrize("reference", [_circle, _figure_eight], ids=["circle", "figure-eight"])
def test_sampled_controller_converges_to_single_integrator_at_first_order(reference):
    """Oracle: analytic (5.7) e(t) = exp(-alpha t) e(0), approached by the zero-order-hold
    controller at first order in dt (property: each halving of dt halves the maximum deviation,
    ratios within 1.8-2.2, i.e. the deviation is integration error and vanishes with dt)."""
    alpha, d, t_end = 0.8, 0.25, 8.0
    ctrl = FormationController(Formation.from_offsets([[0.0, 0.0]]), CommunicationGraph.chain(1),
                               gamma=2.0, alpha=alpha, k=1.0, d=d)

    def ref(t):
        r, rdot = reference(t)
        return np.array([r[0], r[1], 0.0]), np.array([rdot[0], rdot[1], 0.0])

    deviations = []
    for dt in (0.05, 0.025, 0.0125):
        s0 = ctrl.initial_state(reference(0.0)[0])
        s0 = type(s0)(s0.poses + np.array([[1.0, -0.5, 0.7]]), s0.vc_estimates)
        e0 = ctrl.sensor_positions(s0)[0] - reference(0.0)[0]
        roll = ctrl.simulate(s0, ref, dt, int(round(t_end / dt)))
        dev = max(np.linalg.norm(ctrl.sensor_positions(s)[0] - reference(s.t)[0]
                                 - np.exp(-alpha * s.t) * e0) for s in roll.states)
        deviations.append(dev)
    ratios = np.array(deviations[:-1]) / np.array(deviations[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), (deviations, ratios)
