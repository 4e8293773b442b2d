"""The surrogate as a plume model of the package: fit, Fisher information and the C export use it."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from _bounds import central

import optsample
from optsample.codegen import compile_library, export_functions, find_compiler, write_sources
from optsample.estimation import fisher_information, fit

THETA = np.array([0.0, 80.0, 0.15, 128.0])  # x0, y0 m, direction rad, q0 = c_in V d^2 (c_in = 1)


def _samples(model, n=120, seed=0):
    """Samples over the jet's near field: 0-96 m along x, 40-120 m across (a 16 m inlet)."""
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(4, 96, n), rng.uniform(40, 120, n), np.zeros(n)])
    return q, model.value(q, THETA)


def test_fit_recovers_the_parameters_within_their_crlb():
    """Oracle: synthetic data from the model itself (the only case where the answer is known):
    a Levenberg-Marquardt fit from a start 8 m, 0.2 rad and 30 % off recovers every parameter
    within 4 of its Cramér–Rao standard deviations, and those are small (0.5 m, 0.02 rad)."""
    model = optsample.plume_model("surrogate")
    q, c = _samples(model)
    sd = 0.01
    y = c + np.random.default_rng(1).normal(0, sd, c.size)
    start = THETA + np.array([6.0, -5.0, 0.2, 0.3 * THETA[3]])
    est = fit(model, q, y, start, noise_std=sd, method="levenberg-marquardt")
    assert est.success
    assert np.all(np.abs(est.theta - THETA) <= 4 * est.std)
    assert est.std[0] < 0.5 and est.std[1] < 0.5 and est.std[2] < 0.02


def test_fisher_information_is_the_sensitivity_gram_matrix():
    """Oracle: (6.2) written out, J^T J / sigma^2 from the model's AD Jacobian; and the FIM of
    near-field samples is positive definite (all four parameters identifiable)."""
    model = optsample.plume_model("surrogate")
    q, _ = _samples(model, n=40)
    fim = fisher_information(model, q, THETA, noise_std=0.01)
    jac = model.jacobian(q, THETA)
    np.testing.assert_allclose(fim, jac.T @ jac / 0.01**2, rtol=1e-12)
    assert np.linalg.eigvalsh(fim).min() > 0


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_surrogate_exports_as_c_and_agrees(tmp_path):
    """Oracle: the model's CasADi value_and_jacobian from Python. The surrogate exports, compiles
    without warnings, and osm_plume_jac_batch agrees with Python to 1e-12 relative. (The library
    only, with one robust sample: the example program would compile the library a second time
    and nine samples repeat the same code; neither is what this test checks.)"""
    model = optsample.plume_model("surrogate")
    ex = export_functions(model, batch_size=8, include_rhc=False, robust_samples=1)
    write_sources(ex, tmp_path)
    lib_path, messages = compile_library(tmp_path)
    assert "warning" not in messages, messages
    lib = ctypes.CDLL(str(lib_path))
    q, _ = _samples(model, n=30, seed=3)
    q = np.ascontiguousarray(q)
    th = np.ascontiguousarray(THETA)
    wind = np.zeros(2)
    c, jac = np.empty(len(q)), np.empty((len(q), 4))

    def ptr(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    assert lib.osm_plume_jac_batch(len(q), ptr(q), ptr(th), ptr(wind), ptr(c), ptr(jac)) == 0
    c_py, j_py = model.value_and_jacobian(q, THETA)
    assert np.abs(c - c_py).max() <= 1e-12 * np.abs(c_py).max()
    assert np.abs(jac - j_py).max(axis=0).max() <= 1e-12 * np.abs(j_py).max()


def test_greedy_planner_gradient_with_the_surrogate():
    """Oracle: a second method. The greedy D-optimal planner (6.5) built on the surrogate gives
    the log det of the numpy FIM (6.2) of the formation's next samples (scaled, plus the ridge),
    and its CasADi gradient equals central differences of that numpy criterion (h = 1e-4 m), to a
    tolerance derived from the difference's truncation and rounding (tests/_bounds.py)."""
    from optsample.estimation import logdet_spd, parameter_scale, scale_fim
    from optsample.planning.greedy import GreedyDOptimal
    from optsample.robots import Formation

    model = optsample.plume_model("surrogate")
    form = Formation.square(8.0)
    ridge, sd = 1e-6, 0.01
    planner = GreedyDOptimal(model, form, noise_std=sd, epsilon=1.0, v_sat=1.0, Ts=1.0,
                             regularisation=ridge)
    q_past, _ = _samples(model, n=30, seed=5)
    f_past = fisher_information(model, q_past, THETA, noise_std=sd)
    s = parameter_scale(model, THETA)

    def j_numpy(chi):
        q = np.column_stack([form.positions(np.asarray(chi, float), 0.3), np.zeros(form.n_agents)])
        f = f_past + fisher_information(model, q, THETA, noise_std=sd)
        return logdet_spd(scale_fim(f, s) + ridge * np.eye(4))[0]

    chi = np.array([40.0, 90.0])
    J, grad = planner.objective(chi, 0.3, THETA, f_past, 0.0)
    assert J == pytest.approx(j_numpy(chi), rel=1e-10)
    # tolerance: 10 (truncation by Richardson + rounding eps |J| / h), tests/_bounds.py; at
    # h = 1e-4 m they are 6e-12 and 9e-11 (|J| ~ 41), the observed gap 2e-11
    fd, tol = central(j_numpy, chi, 1e-4, scale=abs(J))
    assert np.all(np.abs(grad - fd) <= tol), (grad, fd, tol)


def test_horizon_planner_runs_on_the_surrogate():
    """Oracles: the definitions. The receding-horizon D-optimal NLP (N = 4, Ipopt) built on the
    surrogate solves; its reported log det equals log det of the numpy FIM (6.2) of the past and
    the planned samples (scaled, plus the ridge); the planned samples add information
    (logdet > logdet_past); the plan keeps inside the 160 m square. (The planner may scale the
    parameters by its own reference; with theta_hat itself as the reference that is
    parameter_scale(model, theta).)"""
    from optsample.estimation import logdet_spd, parameter_scale, scale_fim
    from optsample.planning.horizon import HorizonPlanner
    from optsample.robots import Formation
    from optsample.world.region import Region

    model = optsample.plume_model("surrogate")
    form = Formation.square(8.0)
    region = Region.rectangle(160.0, 160.0)
    sd = 0.01
    hp = HorizonPlanner(model, form, horizon=4, Ts=2.0, noise_std=sd, v_max=1.0, omega_max=0.5,
                        region=region, solver="ipopt", max_iter=80)
    q_past, _ = _samples(model, n=30, seed=6)
    f_past = fisher_information(model, q_past, THETA, noise_std=sd)
    sol = hp.solve(np.array([50.0, 70.0, 0.0]), 0.0, THETA, f_past, u_prev=np.zeros(2))
    assert sol.success, sol.status
    assert sol.logdet > sol.logdet_past
    q_new = np.column_stack([sol.sensor_xy.reshape(-1, 2), np.repeat(sol.sample_times, form.n_agents)])
    f = f_past + fisher_information(model, q_new, THETA, noise_std=sd)
    ref = logdet_spd(scale_fim(f, parameter_scale(model, THETA)) + hp.regularisation * np.eye(4))[0]
    assert sol.logdet == pytest.approx(ref, rel=1e-6, abs=1e-6)
    assert region.contains(sol.sensor_xy.reshape(-1, 2)).all()
