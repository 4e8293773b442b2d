"""Formations of feedback-linearised unicycles following a moving virtual centre: shapes, shape
holding with a derived tolerance, agent dropout, saturation, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from _kinematics import rk4_unicycle

from optsample.errors import ConfigError
from optsample.robots import (
    CommunicationGraph,
    FleetState,
    Formation,
    FormationController,
    extended_consensus_matrix,
    sensor_point,
)

# ---- references for the virtual centre: q_d(t) = [x, y, heading along the path] ---------------


def circle(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Circle of radius 15 m at 1 m/s, counter-clockwise, heading tangent (omega_c = 1/15 rad/s)."""
    w, R = 1.0 / 15.0, 15.0
    q = np.array([R * np.sin(w * t), R * (1 - np.cos(w * t)), w * t])
    qdot = np.array([R * w * np.cos(w * t), R * w * np.sin(w * t), w])
    return q, qdot


def sine(t: float) -> tuple[np.ndarray, np.ndarray]:
    """x = t, y = 5 sin(0.2 t) (m, t in s), heading atan(cos(0.2 t)) in (-pi/4, pi/4)."""
    c, s = np.cos(0.2 * t), np.sin(0.2 * t)
    q = np.array([t, 5.0 * s, np.arctan(c)])
    qdot = np.array([1.0, c, -0.2 * s / (1.0 + c * c)])
    return q, qdot


def _max_second_derivatives(reference, formation: Formation, t_end: float, h: float = 1e-3):
    """Max over [0, t_end] of |q_d''| (xy, m/s^2), |theta_d''| (rad/s^2) and of every agent's
    |d^2/dt^2 r_i^d(q_d(t))| (m/s^2), by central differences of the analytic q_d on a 0.05 s grid."""
    ts = np.arange(h, t_end, 0.05)
    qs = np.array([[reference(t + s)[0] for s in (-h, 0.0, h)] for t in ts])  # (m, 3, 3)
    acc = (qs[:, 2] - 2 * qs[:, 1] + qs[:, 0]) / h**2
    rd = np.array([[formation.positions(q[:2], q[2]) for q in trip] for trip in qs])
    acc_r = (rd[:, 2] - 2 * rd[:, 1] + rd[:, 0]) / h**2
    return (np.linalg.norm(acc[:, :2], axis=1).max(), np.abs(acc[:, 2]).max(),
            np.linalg.norm(acc_r, axis=2).max())


CASES = {
    "3-triangle-circle": (Formation.triangle(3.0), CommunicationGraph.chain(3), circle),
    "4-square-sine": (Formation.square(2.5), CommunicationGraph.ring(4), sine),
    "6-hexagon-circle": (Formation.polygon(6, 2.0), CommunicationGraph.ring(6, leaders=(0, 3)),
                         circle),
    "6-hexagon-sine": (Formation.polygon(6, 2.0), CommunicationGraph.complete(6), sine),
}


@pytest.mark.parametrize("name", list(CASES))
def test_formation_follows_moving_centre_within_derived_tolerance(name):
    """Oracle: an error bound derived from (4.9) and the zero-order hold, checked step by step.

    Sensor errors e_i = r_i - r_i^d(q_i). Over one held step the sensor's velocity R(theta(s)) [v,
    d omega] turns by omega s, so it moves dt u_i up to |u_i||omega_i| dt^2 / 2, while r_i^d moves
    dt rdot_i^d up to A dt^2 / 2 (A = max |r_i^d''| along the reference; the O(gamma^2 |q - q_d|)
    term from the estimates is ~1e-4 of it here). Hence e_{k+1} = (I + dt J) e_k + delta_k with
    |delta_k,i| <= (|u_i||omega_i| + A) dt^2 / 2, and with dt (alpha_i + sum_j g_ij k_ij) <= 1 the
    agent-wise max norm of I + dt J is <= 1 - dt alpha_min, so
        E_{k+1} = (1 - dt alpha_min) E_k + max_i delta_k,i   bounds   max_i |e_i(t_k)|.
    The estimates obey |q_i - q_d| <= |q_d''| dt^2 / (2 (1 - exp(-gamma dt))) (exact (4.1) step
    with the reference extrapolated linearly over a step), so the shape error against the ideal
    formation about q_d, |r_i - r_i^d(q_d)|, is at most E + b_xy + rho b_theta (rho = largest
    offset). Start: sensors 0.4 m off their slots, headings 0.3 rad off.

    Stated tolerance (what "holds its shape" means): after 8 s, shape error below this bound
    evaluated with steady values (U Omega ~ A, so E_ss = A dt / alpha_min):
    tol = A dt / alpha + b_xy + rho b_theta. dt = 0.1 s, alpha = 1, k = 0.5, gamma = 1. It is a
    worst case: circle tol 1.1 cm (0.6 % of rho), measured ~1e-14 m (a held (v, omega) moves the
    sensor on an exact arc, and its lag behind r_i^d(q_i) cancels the estimates' lag); sine tol
    4.1-4.2 cm (2.3 % of rho), measured 0.6-0.7 cm. Asserted: tol < 3 % of rho, so it means
    something."""
    formation, graph, reference = CASES[name]
    n, dt, t_end, alpha, gamma = formation.n_agents, 0.1, 40.0, 1.0, 1.0
    ctrl = FormationController(formation, graph, gamma=gamma, alpha=alpha, k=0.5, d=0.3)
    J = extended_consensus_matrix(graph, alpha, 0.5)
    assert np.all(dt * (-np.diag(J)) <= 1.0)  # precondition of the norm bound

    q0, _ = reference(0.0)
    s0 = ctrl.initial_state(q0[:2], q0[2])
    rng = np.random.default_rng(n)
    push = rng.normal(size=(n, 2))
    push *= 0.4 / np.linalg.norm(push, axis=1, keepdims=True)
    s0 = FleetState(s0.poses + np.column_stack([push, np.full(n, 0.3)]), s0.vc_estimates)
    roll = ctrl.simulate(s0, reference, dt, int(round(t_end / dt)))

    acc_xy, acc_theta, A = _max_second_derivatives(reference, formation, t_end)
    rho = np.linalg.norm(formation.offsets, axis=1).max()
    b_xy = acc_xy * dt**2 / (2 * (1 - np.exp(-gamma * dt)))
    b_theta = acc_theta * dt**2 / (2 * (1 - np.exp(-gamma * dt)))

    # step-by-step envelope of the sensor errors about each agent's own r_i^d(q_i)
    E = np.max(np.linalg.norm(ctrl.sensor_positions(s0) - ctrl.desired_positions(s0.vc_estimates),
                              axis=1))
    for k, info in enumerate(roll.infos):
        speed = np.linalg.norm(info.u_desired, axis=1)
        delta = np.max((speed * np.abs(info.omega) + A) * dt**2 / 2)
        E = (1 - dt * alpha) * E + delta
        assert not info.saturated.any()
        assert info.tracking_error.max() <= E * (1 + 1e-9), (k, info.tracking_error.max(), E)
        assert np.all(np.linalg.norm(info.vc_error[:, :2], axis=1) <= b_xy * (1 + 1e-6) + 1e-12)
        assert np.all(np.abs(info.vc_error[:, 2]) <= b_theta * (1 + 1e-6) + 1e-12)

    tol = A * dt / alpha + b_xy + rho * b_theta
    assert tol < 0.03 * rho, (tol, rho)
    shape_err = []
    for s in roll.states:
        if s.t >= 8.0:
            q_d = reference(s.t)[0]
            ideal = formation.positions(q_d[:2], q_d[2])
            shape_err.append(np.linalg.norm(ctrl.sensor_positions(s) - ideal, axis=1).max())
    assert max(shape_err) <= tol, (max(shape_err), tol)


@pytest.mark.parametrize("kind, n, expected_side", [
    ("triangle", 3, 3.0), ("square", 4, 2.5), ("polygon", 6, 2.0),
])
def test_shapes_have_analytic_side_lengths_and_centroid_at_centre(kind, n, expected_side):
    """Oracle: analytic geometry. Triangle of side 3 and square of side 2.5 have those sides;
    a regular hexagon's side equals its circumradius 2; each centroid is the virtual centre; and
    positions() rotates rigidly by the heading (pairwise distances kept, (4.8))."""
    formation = {"triangle": lambda: Formation.triangle(3.0), "square": lambda: Formation.square(2.5),
                 "polygon": lambda: Formation.polygon(6, 2.0)}[kind]()
    off = formation.offsets
    assert off.shape == (n, 2)
    sides = np.linalg.norm(off - np.roll(off, -1, axis=0), axis=1)
    np.testing.assert_allclose(sides, expected_side, rtol=1e-12)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)
    p = formation.positions([3.0, -1.0], 0.7)
    np.testing.assert_allclose(p.mean(axis=0), [3.0, -1.0], atol=1e-12)
    dist = lambda x: np.linalg.norm(x[:, None] - x[None, :], axis=2)  # noqa: E731
    np.testing.assert_allclose(dist(p), dist(off), atol=1e-12)
    # heading pi/2 turns "ahead" (+x in the centre frame) into +y
    np.testing.assert_allclose(Formation.from_offsets([[1.0, 0.0]]).positions([0, 0], np.pi / 2),
                               [[0.0, 1.0]], atol=1e-15)


def test_line_formation_is_abreast_and_centred():
    """Oracle: analytic, 4 agents abreast with spacing 1.5: offsets y = -2.25, -0.75, 0.75, 2.25."""
    np.testing.assert_allclose(Formation.line(4, 1.5).offsets,
                               [[0, -2.25], [0, -0.75], [0, 0.75], [0, 2.25]], atol=1e-15)


def test_dropout_with_spanning_tree_left_keeps_the_rest_in_formation():
    """Oracle: property. A hexagon on the complete graph (leader 0) runs 10 s on the circle, then
    agent 2 drops out (its edges removed, its sensor gone). The remaining 5 keep every agent
    reachable, so after a 0.36 m jolt at the dropout the survivors' shape error about their slots,
    from 8 s after the
    dropout on, stays under the same tolerance as the full formation (test above:
    A dt / alpha + consensus bound, 1.1 cm here); the dropped agent's row is gone."""
    formation, graph, reference = Formation.polygon(6, 2.0), CommunicationGraph.complete(6), circle
    dt, alpha, gamma = 0.1, 1.0, 1.0
    ctrl = FormationController(formation, graph, gamma=gamma, alpha=alpha, k=0.3, d=0.3)
    q0, _ = reference(0.0)
    roll = ctrl.simulate(ctrl.initial_state(q0[:2], q0[2]), reference, dt, 100)
    ctrl5, s5 = ctrl.drop_agent(roll.states[-1], 2)
    assert ctrl5.n_agents == 5 and s5.n_agents == 5
    np.testing.assert_allclose(ctrl5.formation.offsets, np.delete(formation.offsets, 2, axis=0))
    np.testing.assert_allclose(s5.poses, np.delete(roll.states[-1].poses, 2, axis=0))
    # the dropout jolts the survivors 0.3 m off their slots; they must recover on the smaller graph
    s5 = FleetState(s5.poses + np.array([0.3, -0.2, 0.0]), s5.vc_estimates, s5.t)
    roll5 = ctrl5.simulate(s5, reference, dt, 200)
    acc_xy, acc_theta, A = _max_second_derivatives(reference, formation, 30.0)
    c = 2 * (1 - np.exp(-gamma * dt))
    tol = A * dt / alpha + acc_xy * dt**2 / c + 2.0 * acc_theta * dt**2 / c
    worst = 0.0
    for s in roll5.states:
        if s.t >= 18.0:
            q_d = reference(s.t)[0]
            ideal = ctrl5.formation.positions(q_d[:2], q_d[2])
            worst = max(worst, np.linalg.norm(ctrl5.sensor_positions(s) - ideal, axis=1).max())
    assert worst <= tol < 0.02, (worst, tol)


def test_dropout_that_cuts_the_graph_says_which_agents_are_lost():
    """Oracle: analytic, on a directed ring 0 -> 1 -> ... -> 5 -> 0 led by 0, agent 2 dropping out
    leaves 3, 4, 5 without a path from the leader; the error names them and says the remaining
    spanning tree is rooted at a non-leader (3)."""
    ctrl = FormationController(Formation.polygon(6, 2.0), CommunicationGraph.ring(6), gamma=1.0,
                               alpha=1.0, k=0.5, d=0.3)
    state = ctrl.initial_state([0.0, 0.0])
    with pytest.raises(ConfigError, match=r"agents \[3, 4, 5\] \(original indices\) would have no"):
        ctrl.drop_agent(state, 2)


def test_saturation_is_applied_logged_and_its_error_reported():
    """Oracle: property. A line of 3 told to follow a straight reference at 2 m/s with v_max =
    1 m/s: every step is saturated, |v| <= v_max, and the sensor's speed sqrt(v^2 + d^2 omega^2)
    is at most s_max = sqrt(v_max^2 + d^2 omega_max^2), so the tracking error after T s is at
    least (2 - s_max) T - e0: it grows, is logged, and each step's saturation_error is > 0. The
    same run without limits has saturation_error exactly 0 and tracking error < 1e-9 m."""
    formation, graph = Formation.line(3, 2.0), CommunicationGraph.chain(3)
    v_max, omega_max, d, dt, T = 1.0, 0.5, 0.3, 0.05, 10.0
    qdot = np.array([2.0, 0.0, 0.0])

    def reference(t):
        return np.array([2.0 * t, 0.0, 0.0]), qdot

    limited = FormationController(formation, graph, gamma=1.0, alpha=1.0, k=0.5, d=d,
                                  v_max=v_max, omega_max=omega_max)
    roll = limited.simulate(limited.initial_state([0.0, 0.0]), reference, dt, int(T / dt))
    assert roll.saturated.all()
    assert np.all(np.abs(np.stack([i.v for i in roll.infos])) <= v_max * (1 + 1e-12))
    assert np.all(np.abs(np.stack([i.omega for i in roll.infos])) <= omega_max * (1 + 1e-12))
    assert np.all(roll.saturation_error > 0)
    s_max = np.hypot(v_max, d * omega_max)
    assert np.all(roll.tracking_error[-1] >= (2.0 - s_max) * T - 1e-9)
    # the logged achieved velocity is (5.5) applied to the saturated controls
    info, state = roll.infos[5], roll.states[5]
    from optsample.robots import sensor_velocity  # noqa: PLC0415
    np.testing.assert_allclose(
        info.u_achieved, sensor_velocity(state.poses, np.column_stack([info.v, info.omega]), d))
    assert np.all(np.linalg.norm(info.u_achieved, axis=1)
                  < np.linalg.norm(info.u_desired, axis=1))

    free = FormationController(formation, graph, gamma=1.0, alpha=1.0, k=0.5, d=d)
    roll_free = free.simulate(free.initial_state([0.0, 0.0]), reference, dt, int(T / dt))
    assert not roll_free.saturated.any()
    assert np.all(roll_free.saturation_error == 0.0)
    assert roll_free.tracking_error.max() < 1e-9


def _controller(**over):
    args = dict(formation=Formation.polygon(4, 1.0), graph=CommunicationGraph.ring(4), gamma=1.0,
                alpha=1.0, k=0.5, d=0.3)
    args.update(over)
    return FormationController(**args)


@pytest.mark.parametrize("make, match", [
    (lambda: _controller(gamma=-1.0), r"^gamma must be > 0, got -1.0$"),
    (lambda: _controller(gamma=0.0), r"^gamma must be > 0, got 0.0$"),
    (lambda: _controller(alpha=-0.5), r"^alpha must be > 0, got -0.5$"),
    (lambda: _controller(alpha=[1.0, 1.0, -2.0, 1.0]), r"^alpha\[2\] must be > 0, got -2.0$"),
    (lambda: _controller(k=-0.1), r"^k must be > 0, got -0.1$"),
    (lambda: _controller(k=np.eye(4)), r"^k\[0, 3\] must be > 0, got 0.0$"),  # edge 3 -> 0
    (lambda: _controller(d=0.0), r"^d must be > 0 .*got 0.0$"),
    (lambda: _controller(d=-0.2), r"^d must be > 0 .*got -0.2$"),
    (lambda: _controller(v_max=-1.0), r"^v_max must be > 0, got -1.0$"),
    (lambda: _controller(omega_max=0.0), r"^omega_max must be > 0, got 0.0$"),
    (lambda: _controller(formation=Formation.polygon(5, 1.0)),
     r"^formation.offsets must have one row per agent of the graph \(4\), got 5$"),
    (lambda: _controller(graph=CommunicationGraph(np.zeros((4, 3)), np.ones(4, bool))),
     r"^adjacency must be a square"),
    (lambda: Formation.from_offsets([[0.0, 1.0, 2.0]]), r"^offsets must have shape \(n, 2\)"),
    (lambda: Formation.polygon(2, 1.0), r"^n must be >= 3 for a polygon, got 2$"),
    (lambda: Formation.triangle(-1.0), r"^size must be > 0, got -1.0$"),
    (lambda: sensor_point(np.zeros((2, 3)), 0.0), r"^d must be > 0"),
    (lambda: _controller().step(_controller().initial_state([0, 0]), [0, 0], [0, 0, 0], 0.1),
     r"^q_d and qdot_d must have shape \(3,\)"),
    (lambda: _controller().step(_controller().initial_state([0, 0]), [0, 0, 0], [0, 0, 0], 0.0),
     r"^dt must be > 0, got 0.0$"),
])
def test_bad_input_raises_one_line_config_error(make, match):
    """Oracle: specification (docs/design.md), negative or zero gains, d <= 0, a non-square
    adjacency, offsets not matching the agents, bad shapes: ConfigError, one line, naming the
    field and the value that arrived."""
    with pytest.raises(ConfigError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


# ---- advance: a mission's sampling period, the law of optsample.robots.law chained and compiled --


def _square(**over) -> FormationController:
    return FormationController(Formation.square(6.0), CommunicationGraph.ring(4), gamma=1.0,
                               alpha=1.0, k=0.5, d=0.5, **over)


def test_advance_in_formation_along_the_heading_translates_rigidly():
    """Oracle: analytic. Every sensor in its slot, agents and reference facing the reference
    velocity, estimates at q_d: (4.8) asks u_i = velocity, (5.6) gives omega = 0 and v = |velocity|,
    the exact step (5.1) is then a straight chord, and (4.1) (K = -gamma I, a = 1) keeps
    q_i = q_d. After m periods of 5 x 0.2 s the poses are the start moved by velocity t and the
    estimates are [centre + velocity t, heading]. Round-off: omega is eps-sized, not 0, and each of
    the 40 substeps adds a few ulp of the <= 40 m coordinates (~1e-14 m each); 1e-11 bounds it."""
    ctrl, vel = _square(), np.array([0.6, 0.8])
    heading = float(np.arctan2(vel[1], vel[0]))
    centre = np.array([20.0, 10.0])
    s0 = ctrl.initial_state(centre, heading)
    state = s0
    for m in range(1, 9):
        state, info = ctrl.advance(state, centre + (m - 1) * vel, vel, heading, 0.2, 5)
        np.testing.assert_allclose(state.poses[:, :2], s0.poses[:, :2] + m * vel, rtol=0,
                                   atol=1e-11)
        np.testing.assert_allclose(state.poses[:, 2], heading, rtol=0, atol=1e-11)
        np.testing.assert_allclose(state.vc_estimates, [[*(centre + m * vel), heading]] * 4,
                                   rtol=0, atol=1e-11)
        np.testing.assert_allclose(info.v, 1.0, rtol=0, atol=1e-12)
        assert np.abs(info.omega).max() < 1e-12 and not info.saturated.any()
        assert info.tracking_error.max() < 1e-11
    assert state.t == pytest.approx(8.0, abs=1e-12)


def test_advance_estimates_decay_at_exactly_gamma_towards_a_still_reference():
    """Oracle: analytic. With every agent reachable from a leader, (4.1) reduces to
    qdot_i = qdot_d - gamma (q_i - q_d) (module doc of consensus), so towards a still reference
    q_i(t) - q_d = exp(-gamma t) (q_i(0) - q_d) whatever the robots do. Ring of 4, gamma = 0.7,
    10 periods of 5 x 0.2 s. Tolerance: expm(K dt) is accurate to ~1e-15 relative (scipy's Pade
    approximant), so 50 steps on O(1) errors about a reference of O(1) coordinates stay below
    1e-13; asserted 1e-12."""
    ctrl = FormationController(Formation.square(2.0), CommunicationGraph.ring(4), gamma=0.7,
                               alpha=1.0, k=0.5, d=0.3)
    rng = np.random.default_rng(3)
    q_d = np.array([1.0, -2.0, 0.4])
    s0 = ctrl.initial_state(q_d[:2], q_d[2])
    e0 = rng.normal(size=(4, 3))
    state = FleetState(s0.poses, s0.vc_estimates + e0)
    for m in range(1, 11):
        state, _ = ctrl.advance(state, q_d[:2], np.zeros(2), q_d[2], 0.2, 5)
        np.testing.assert_allclose(state.vc_estimates - q_d, np.exp(-0.7 * m) * e0, rtol=0,
                                   atol=1e-12)


def test_step_moves_each_unicycle_as_fine_rk4_with_the_applied_controls():
    """Oracle: second method. The pose after a step is (5.1) integrated with the logged
    (v, omega) held over dt: 2000 RK4 substeps (error ~1e-13 m, test_robots_unicycle).
    Saturating limits (v_max 0.5 m/s, omega_max 0.8 rad/s) and sensors pushed off their slots, so
    that both branches of the scale and turning arcs are exercised. Asserted 1e-11 m."""
    ctrl = _square(v_max=0.5, omega_max=0.8)
    rng = np.random.default_rng(4)
    s0 = ctrl.initial_state([5.0, 5.0], 0.2)
    state = FleetState(s0.poses + rng.normal(0.0, 0.5, (4, 3)), s0.vc_estimates)
    n_sat = 0
    for _ in range(5):
        nxt, info = ctrl.step(state, [5.0, 5.0, 0.2], [1.0, -0.5, 0.0], 0.3)
        n_sat += int(info.saturated.sum())
        assert np.all(np.abs(info.v) <= 0.5 * (1 + 1e-12))
        assert np.all(np.abs(info.omega) <= 0.8 * (1 + 1e-12))
        np.testing.assert_allclose(nxt.poses, rk4_unicycle(state.poses, info.v, info.omega, 0.3, 2000),
                                   rtol=0, atol=1e-11)
        # the logged tracking error is |sensor - r^d(q_i)| of the new state (its definition)
        np.testing.assert_allclose(
            info.tracking_error, np.linalg.norm(ctrl.sensor_positions(nxt)
                                                - ctrl.desired_positions(nxt.vc_estimates), axis=1),
            rtol=0, atol=1e-12)
        state = nxt
    assert n_sat > 0


def test_advance_is_its_substeps_of_step():
    """Oracle: definition (advance's docstring). ``substeps`` calls of :meth:`step` along the
    straight reference, saturation included (v_max 1 m/s against up to ~2 m/s asked): the same
    law, evaluated by CasADi's virtual machine step by step, against the period compiled to C.
    Both are IEEE double evaluations of one graph; a compiler that contracts a * b + c into a fused
    multiply-add changes a result by 1 ulp, and 15 steps of a contracting loop keep that below
    1e-13 m on 30 m coordinates; asserted 1e-10."""
    ctrl = _square(v_max=1.0, omega_max=1.5)
    rng = np.random.default_rng(0)
    state, chi, n_sat = ctrl.initial_state([20.0, 20.0]), np.array([20.0, 20.0]), 0
    for _ in range(3):
        v = rng.normal(0.0, 1.5, 2)
        a, sat = state, np.zeros(4, dtype=bool)
        for j in range(5):
            c = chi + (j * 0.2) * v
            a, info = ctrl.step(a, [c[0], c[1], 0.0], [v[0], v[1], 0.0], 0.2)
            sat |= info.saturated
        b, binfo = ctrl.advance(state, chi, v, 0.0, 0.2, 5)
        np.testing.assert_allclose(b.poses, a.poses, rtol=0, atol=1e-10)
        np.testing.assert_allclose(b.vc_estimates, a.vc_estimates, rtol=0, atol=1e-10)
        np.testing.assert_allclose(binfo.v, info.v, rtol=0, atol=1e-10)
        np.testing.assert_allclose(binfo.tracking_error, info.tracking_error, rtol=0, atol=1e-10)
        np.testing.assert_array_equal(binfo.saturated, sat)
        assert a.t == b.t
        n_sat += int(sat.sum())
        state, chi = a, chi + v
    assert n_sat > 0
