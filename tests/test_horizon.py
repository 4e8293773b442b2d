"""Tests of the receding-horizon D-optimal planner (optsample.planning.horizon, issue 6).

Each test names its oracle in its docstring.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.estimation import fisher_information, logdet_spd, parameter_scale, scale_fim
from optsample.mission import PlanContext
from optsample.models import plume_model
from optsample.models.base import build_model
from optsample.planning.greedy import GreedyDOptimal, saturate
from optsample.planning.horizon import (
    HorizonPlanner,
    NoFlyZone,
    gauss_newton_logdet_hessian,
    rectangle_bounds,
)
from optsample.robots import FleetState, Formation
from optsample.robots.unicycle import unicycle_step_numpy
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
NOISE = 0.5
TS = 5.0


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


def _bump_model(a: float, b: float, width: float):
    """c = A exp(-|chi - (a, b)|^2 / (2 w^2)): one parameter A; its FIM is sum g^2 / sigma^2."""
    def body(q, theta, wind):
        r2 = (q[0] - a) ** 2 + (q[1] - b) ** 2
        return theta[0] * ca.exp(-r2 / (2 * width**2))

    return build_model(name="bump", param_names=("A",), q_names=("x", "y", "t"),
                       wind_names=("Vx", "Vy"), expression=body, equation="test bump",
                       typical_scale=(1.0,))


def _past_fim(model, form, theta, t, centre0, n=10):
    q = []
    for k in range(n):
        c = np.asarray(centre0, float) + np.array([0.5 * k, 0.0])
        for p in form.positions(c, 0.0):
            q.append([p[0], p[1], t - (n - k) * TS])
    return fisher_information(model, np.array(q), theta, noise_std=NOISE)


def test_one_parameter_known_optimum():
    """Oracle: analytic maximiser. For c = A g(chi) with one parameter the FIM is
    sum_k g(chi_k)^2 / sigma^2, and g decreases with the distance to the bump's peak; the distance
    after k steps is at least max(L - k v_max Ts, 0). So, with no effort term, the unique optimal
    sample positions lie on the straight line to the peak at exactly those distances (full speed,
    then stop on the peak), and the optimal value is log(delta + s^2 sum g^2 / sigma^2) there, s
    the parameter scale (the planner works in scaled parameters)."""
    peak = np.array([50.0, 40.0])
    width = 12.0
    bump = _bump_model(*peak, width)
    form = Formation.from_offsets([[0.0, 0.0]])
    v_max, N, L = 1.0, 8, 3.5 * 1.0 * TS
    heading = 0.7
    start = peak - L * np.array([np.cos(heading), np.sin(heading)])
    hp = HorizonPlanner(bump, form, horizon=N, Ts=TS, noise_std=NOISE, v_max=v_max,
                        omega_max=0.3, effort_weight=0.0,
                        solver_options={"ipopt": {"ipopt.tol": 1e-10}})  # tight: test the optimum
    sol = hp.solve(np.array([start[0], start[1], heading]), 0.0, np.array([2.0]), np.zeros((1, 1)))
    assert sol.status == "Solve_Succeeded", sol.status  # converged to tol, not an acceptable stop
    k = np.arange(1, N + 1)
    dist = np.maximum(L - k * v_max * TS, 0.0)
    expected = peak[None, :] - dist[:, None] * np.array([np.cos(heading), np.sin(heading)])
    g2 = np.exp(-dist**2 / width**2)
    # Ipopt stops with a KKT error below tol = 1e-10 after scaling the dual infeasibility by at
    # most s_max = 100, so the objective's gradient is below 1e-8. The steps at bounds (full
    # speed) are exact; the samples stopped on the peak sit at a maximum of J of curvature
    # 2 / (w^2 sum g^2) = 1.7e-3 per m^2 (sum g^2 = 8), so within 1e-8 / 1.7e-3 = 6e-6 m of it
    # (observed 1e-7 m; the chain rule through the controls only tightens this), and J within
    # 0.5 * 1.7e-3 * (6e-6)^2 < 1e-13 of its maximum, plus its rounding.
    np.testing.assert_allclose(sol.sensor_xy[:, 0, :], expected, rtol=0, atol=6e-6)
    s = parameter_scale(bump, np.array([2.0]))[0]
    best = np.log(hp.regularisation + s**2 * np.sum(g2) / NOISE**2)
    assert abs(sol.logdet - best) <= 1e-13 + 10 * np.finfo(float).eps * abs(best)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod"])
def test_trajectory_exact_kinematics_and_limits(model, solver):
    """Oracles: the exact unicycle solution (5.1) for constant inputs, recomputed by the NumPy
    rollout (a second implementation of the sinc form), and the definitions of the limits: speed,
    turn rate, acceleration, the rectangle (every sensor of the formation) and a no-fly circle."""
    form = Formation.square(8.0)
    region = Region.rectangle(160.0, 160.0)
    zone = NoFlyZone(75.0, 55.0, 6.0)
    hp = HorizonPlanner(model, form, horizon=6, Ts=TS, noise_std=NOISE, v_max=0.8,
                        omega_max=0.3, region=region, no_fly=[zone], margin=1.0, accel_max=0.1,
                        omega_accel_max=0.05, solver=solver, max_iter=60)
    rng = np.random.default_rng(3)
    F = _past_fim(model, form, TRUTH, 700.0, (50.0, 55.0))
    n_checked = 0
    for _ in range(3):
        state = np.array([rng.uniform(55, 70), rng.uniform(45, 65), rng.uniform(-np.pi, np.pi)])
        theta = TRUTH * (1 + 0.1 * rng.standard_normal(7) * np.array([1, 1, 1, 1, 0.1, 0.1, 0.1]))
        u_prev = np.array([0.2, 0.0])
        sol = hp.solve(state, 700.0, theta, F, u_prev=u_prev)
        if not sol.success:
            continue
        n_checked += 1
        u = sol.controls
        np.testing.assert_allclose(sol.states, hp.rollout(state, u), atol=1e-9)
        x = state.reshape(1, 3)
        for k in range(hp.horizon):
            x = unicycle_step_numpy(x, u[k:k + 1], TS)
            np.testing.assert_allclose(sol.states[k + 1], x[0], atol=1e-9)
        assert np.all(np.abs(u[:, 0]) <= 0.8 + 1e-9)
        assert np.all(np.abs(u[:, 1]) <= 0.3 + 1e-9)
        du = np.diff(np.vstack([u_prev, u]), axis=0)
        assert np.all(np.abs(du[:, 0]) <= 0.1 * TS + 1e-6)
        assert np.all(np.abs(du[:, 1]) <= 0.05 * TS + 1e-6)
        for k in range(hp.horizon):
            pts = form.positions(sol.states[k + 1, :2], 0.0)
            assert region.contains(pts).all()
            assert np.all(region.signed_distance(pts) >= 1.0 - 1e-6)
            assert np.all(np.hypot(pts[:, 0] - zone.x, pts[:, 1] - zone.y) >= zone.radius)
        np.testing.assert_allclose(sol.sensor_xy,
                                   np.array([form.positions(s[:2], 0.0) for s in sol.states[1:]]),
                                   atol=1e-9)
    assert n_checked >= 2


def _greedy_plan(model, form, greedy, theta, F, chi, t, N):
    """N greedy steps (6.5)-(6.6) at a fixed estimate; returns centres (N, 2) and the F after.

    On the symmetry axis y = chi[1] the exact gradient has no y component; the computed one has
    a rounding-level one (checked below 1e-8 |g|), which the unstable axis would amplify over the
    steps, so it is set to its exact value 0."""
    centres = []
    for _ in range(N):
        _, g = greedy.objective(chi, 0.0, theta, F, t + TS)
        assert abs(g[1]) <= 1e-8 * np.linalg.norm(g)
        g = np.array([g[0], 0.0])
        v = saturate(greedy.epsilon * g, greedy.v_sat)
        chi = chi + TS * v
        t = t + TS
        centres.append(chi.copy())
        q = np.column_stack([form.positions(chi, 0.0), np.full(form.n_agents, t)])
        F = F + fisher_information(model, q, theta, noise_std=NOISE)
    return np.array(centres), F


@pytest.mark.parametrize("N", [5, 10])
def test_horizon_at_least_greedy(N):
    """Oracle: feasibility + optimality. On the symmetry axis of a plume with Dxy = 0 and a
    formation symmetric about that axis, the greedy ascent (6.5)-(6.6) moves along the axis (its
    gradient has no cross component), so with heading 0 its N steps are the unicycle controls
    (v_k = greedy speed along the axis, omega_k = 0), a feasible point of the horizon NLP when
    v_sat <= v_max. Started from it, the NLP's local optimum is at least as good: the horizon's
    log det after N steps >= the greedy steps' log det minus the effort term (<= rho)."""
    model = plume_model("advection-diffusion-2d")
    theta = np.array([0.07, 0.07, 0.0, 5.0e6, 80.0, 80.0, 30.0])
    form = Formation.from_offsets([[3.0, 4.0], [3.0, -4.0], [-4.0, 0.0]])
    v_max = 1.0
    greedy = GreedyDOptimal(model=model, formation=form, noise_std=NOISE, epsilon=0.5,
                            v_sat=v_max, Ts=TS, regularisation=1e-6)
    hp = HorizonPlanner(model, form, horizon=N, Ts=TS, noise_std=NOISE, v_max=v_max,
                        omega_max=0.3, region=(0, 0, 160, 160), regularisation=1e-6)
    t = 800.0
    chi0 = np.array([55.0, 80.0])
    q = []
    for k in range(6):
        for p in form.positions(chi0 - np.array([0.8 * (6 - k), 0.0]), 0.0):
            q.append([p[0], p[1], t - (6 - k) * TS])
    F = fisher_information(model, np.array(q), theta, noise_std=NOISE)
    centres, F_greedy = _greedy_plan(model, form, greedy, theta, F, chi0.copy(), t, N)
    assert np.all(centres[:, 1] == 80.0)
    steps = np.diff(np.vstack([chi0, centres]), axis=0)
    u_greedy = np.column_stack([steps[:, 0] / TS, np.zeros(N)])
    assert np.all(np.abs(u_greedy[:, 0]) <= v_max + 1e-12)
    state = np.array([chi0[0], chi0[1], 0.0])
    params = hp.parameters(state, t, theta, F)
    ev = hp.evaluate(u_greedy, params)
    np.testing.assert_allclose(ev["states"][1:, :2], centres, atol=1e-6)
    s = parameter_scale(model, theta)
    ld_greedy, ok = logdet_spd(scale_fim(F_greedy, s) + 1e-6 * np.eye(7))
    assert ok and ev["logdet"] == pytest.approx(ld_greedy, rel=1e-6)
    lo, hi = hp.constraint_bounds(state)
    assert hp.problem.violation(ev["g"], lo, hi) == 0.0  # the greedy plan is feasible
    sol = hp.solve(state, t, theta, F, initial_guess=u_greedy)
    assert sol.success, sol.status
    assert sol.objective >= ev["logdet"] - ev["effort"] - 1e-6
    assert sol.logdet >= ld_greedy - hp.effort_weight - 1e-6
    # the plain warm-start/primitive start is a heuristic, not a guarantee; log it, do not assert
    free = hp.solve(state, t, theta, F)
    print(f"N={N}: greedy {ld_greedy:.4f}, horizon from greedy {sol.logdet:.4f}, "
          f"from primitives {free.logdet:.4f} ({free.start})")


def _ctx(centre, heading, t, step, theta, F, form, region):
    sensors = form.positions(centre, heading)
    n = form.n_agents
    fleet = FleetState(np.column_stack([sensors, np.full(n, heading)]),
                       np.tile([centre[0], centre[1], heading], (n, 1)), t)
    return PlanContext(t=t, step=step, centre=np.asarray(centre, float), heading=heading,
                       fleet=fleet, sensor_xy=sensors, q=np.zeros((0, 3)), y=np.zeros(0),
                       theta_hat=theta, estimate=None, fim=F, wind_at_agents=np.zeros((n, 2)),
                       concentration_at_agents=np.zeros(n), region=region)


def test_receding_horizon_never_leaves_region(model):
    """Oracle: Region.contains / signed_distance on every sensor point. A receding-horizon loop
    through plan() (apply the first step, add its samples' FIM, re-plan) starting 9 m from the
    region's lower-left corner while the plume sits outside the region beyond that corner (the
    information pulls the formation out): no planned or applied formation position ever leaves
    the rectangle, and the planner takes its own steps (no fallback)."""
    theta = np.array([0.07, 0.07, -0.01, 5.0e6, -10.0, -10.0, 30.0])
    form = Formation.square(6.0)
    region = Region.rectangle(100.0, 100.0)
    hp = HorizonPlanner(model, form, horizon=5, Ts=TS, noise_std=NOISE, v_max=1.0,
                        omega_max=0.4, region=region)
    assert rectangle_bounds(region) == (0.0, 0.0, 100.0, 100.0)
    hp.reset()
    centre, t = np.array([15.0, 12.0]), 600.0
    F = np.zeros((7, 7))
    modes = []
    for k in range(25):
        dec = hp.plan(_ctx(centre, 0.0, t, k, theta, F, form, region))
        modes.append(dec.mode)
        if dec.mode == "horizon":
            for st in dec.info["states"]:
                assert region.contains(form.positions(st[:2], 0.0)).all()
        centre = centre + TS * np.asarray(dec.velocity)
        t += TS
        pts = form.positions(centre, 0.0)
        assert region.contains(pts).all()
        assert np.all(region.signed_distance(pts) >= -1e-6)
        F = F + fisher_information(model, np.column_stack([pts, np.full(4, t)]), theta,
                                   noise_std=NOISE)
    assert modes.count("horizon") == len(modes)
    # it did go for the corner: within 2 m of the closest admissible centre position
    assert np.linalg.norm(centre - np.array([3.0, 3.0])) < 2.0


def test_failed_solve_falls_back_to_greedy(model):
    """Oracle: the documented fallback. With a CPU-time limit of 1e-12 s Ipopt stops before its
    first step (Maximum_CpuTime_Exceeded, no improvement over the start): a failed solve. plan()
    must then return the greedy planner's own decision and log the failure."""
    form = Formation.square(6.0)
    greedy = GreedyDOptimal(model=model, formation=form, noise_std=NOISE, epsilon=0.5, v_sat=1.0,
                            Ts=TS)
    hp = HorizonPlanner(model, form, horizon=5, Ts=TS, noise_std=NOISE, v_max=1.0, omega_max=0.4,
                        fallback=greedy,
                        solver_options={"ipopt": {"ipopt.max_cpu_time": 1e-12}})
    F = _past_fim(model, form, TRUTH, 700.0, (30.0, 60.0))
    hp.reset()
    ctx = _ctx(np.array([40.0, 60.0]), 0.0, 700.0, 0, TRUTH, F, form, None)
    dec = hp.plan(ctx)
    ref = greedy.plan(ctx)
    assert dec.info["fallback"] is True
    assert dec.mode == ref.mode == "greedy"
    np.testing.assert_allclose(dec.velocity, ref.velocity)
    assert "CpuTime" in dec.info["solver_status"]


def test_bad_input_raises_config_error(model):
    """Oracle: the contract — bad user input raises ConfigError naming the field."""
    form = Formation.square(6.0)
    kw = dict(Ts=TS, noise_std=NOISE, v_max=1.0, omega_max=0.4)
    with pytest.raises(ConfigError, match="horizon"):
        HorizonPlanner(model, form, horizon=0, **kw)
    with pytest.raises(ConfigError, match="solver"):
        HorizonPlanner(model, form, horizon=3, solver="snopt", **kw)
    with pytest.raises(ConfigError, match="v_max"):
        HorizonPlanner(model, form, horizon=3, Ts=TS, noise_std=NOISE, v_max=-1.0, omega_max=0.4)
    with pytest.raises(ConfigError, match="walls"):
        walls = [np.array([[10, 10], [20, 10], [20, 20], [10, 20]], float)]
        HorizonPlanner(model, form, horizon=3, region=Region.rectangle(100, 100, walls), **kw)
    with pytest.raises(ConfigError, match="no_fly"):
        HorizonPlanner(model, form, horizon=3, no_fly=[(1.0, 2.0)], **kw)
    with pytest.raises(ConfigError, match="sqp_hessian"):
        HorizonPlanner(model, form, horizon=3, sqp_hessian="bfgs", **kw)


def test_gauss_newton_hessian_exact_for_affine_fim():
    """Oracle: CasADi's exact AD Hessian. For F(u) = A0 + sum_i u_i A_i (affine, d2F = 0) the
    Hessian of -log det F is exactly tr(F^-1 A_i F^-1 A_j), the Gauss-Newton matrix; it is
    also PSD (a Gram matrix) for any F."""
    rng = np.random.default_rng(5)
    p, n = 4, 3
    u = ca.SX.sym("u", n)
    B = rng.standard_normal((p, p))
    A = [B @ B.T + p * np.eye(p)] + [(lambda M: M + M.T)(rng.standard_normal((p, p)))
                                     for _ in range(n)]
    F = ca.DM(A[0]) + sum(u[i] * ca.DM(A[i + 1]) for i in range(n))
    H_gn = ca.Function("gn", [u], [gauss_newton_logdet_hessian(F, u)])
    H_ex = ca.Function("ex", [u], [ca.hessian(-ca.log(ca.det(F)), u)[0]])
    for _ in range(3):
        u0 = 0.1 * rng.standard_normal(n)
        assert np.all(np.linalg.eigvalsh(A[0] + sum(u0[i] * A[i + 1] for i in range(n))) > 0)
        gn, ex = np.array(H_gn(u0)), np.array(H_ex(u0))
        np.testing.assert_allclose(gn, ex, rtol=1e-9, atol=1e-12)
        assert np.linalg.eigvalsh(gn).min() >= -1e-12


def test_unreachable_bounds_dropped(model):
    """Oracle: the reach bound |centre_k - centre_0| <= k v_max Ts of the unicycle (5.1). The
    region / no-fly bounds constraint_bounds drops (+-inf) are exactly those further than that
    from the start, and random admissible controls (NumPy rollout) never violate one of them."""
    form = Formation.square(6.0)
    hp = HorizonPlanner(model, form, horizon=4, Ts=TS, noise_std=NOISE, v_max=1.0,
                        omega_max=0.4, region=(0.0, 0.0, 100.0, 100.0),
                        no_fly=[(40.0, 30.0, 3.0), (80.0, 80.0, 3.0)])
    state = np.array([20.0, 25.0, 0.3])
    lo, hi = hp.constraint_bounds(state)
    lo_all, hi_all = hp.constraint_bounds(state, drop_unreachable=False)
    assert np.all(np.isfinite(lo_all[:16]))
    m = hp.radius
    reach = np.arange(1, 5) * 1.0 * TS
    # x lower bound (m) within reach from step 4 on (20 - m = 15.76 > 15 at k=3, < 20 at k=4)
    np.testing.assert_array_equal(np.isfinite(lo[0:8:2]), 20.0 - m <= reach * (1 + 1e-3))
    assert np.all(np.isinf(hi[:8]))  # the far sides (100 - m) are out of reach
    d1 = np.hypot(20.0 - 40.0, 25.0 - 30.0) - (3.0 + m)
    np.testing.assert_array_equal(np.isfinite(lo[8:12]), d1 <= reach * (1 + 1e-3))
    assert np.all(np.isinf(lo[12:16]))  # the zone at (80, 80) is out of reach
    rng = np.random.default_rng(2)
    lbx, ubx = hp.control_bounds()
    for _ in range(200):
        u = rng.uniform(lbx, ubx).reshape(4, 2)
        X = hp.rollout(state, u)[1:]
        g_reg = X[:, :2].reshape(-1)
        dropped = np.isinf(lo[:8])
        assert np.all(g_reg[dropped] >= lo_all[:8][dropped])
        assert np.all(g_reg <= hi_all[:8])
        g_z2 = (X[:, 0] - 80.0) ** 2 + (X[:, 1] - 80.0) ** 2
        assert np.all(g_z2 >= lo_all[12:16])


def test_sqpmethod_converges_like_ipopt(model):
    """Oracle: a second method (Ipopt on the same NLP from the same start) and the solver's own
    KKT test. On the bench problem (Problem 1 plume, 4 agents, past samples) sqpmethod with the
    eigen-reflect Hessian converges on the first try (Solve_Succeeded, no regularize retry) and
    ends within 1e-4 of Ipopt's objective, or above it."""
    form = Formation.square(10.0)
    hp = HorizonPlanner(model, form, horizon=5, Ts=TS, noise_std=1e-3, v_max=1.0,
                        omega_max=0.2, region=(0.0, 0.0, 160.0, 160.0), solver="sqpmethod")
    t = 1500.0
    q = [[p[0], p[1], t - (20 - k) * TS] for k in range(20)
         for p in form.positions(np.array([55.0 + k, 60.0]), 0.0)]
    F = fisher_information(model, np.array(q), TRUTH, noise_std=1e-3)
    for state in (np.array([75.0, 60.0, 0.0]), np.array([70.0, 66.0, 1.0])):
        sqp = hp.solve(state, t, TRUTH, F)
        ipo = hp.solve(state, t, TRUTH, F, solver="ipopt")
        assert sqp.status == "Solve_Succeeded", sqp.status
        assert ipo.success, ipo.status
        assert sqp.objective >= ipo.objective - 1e-4, (sqp.objective, ipo.objective)
