"""The exported robust criterion ``osm_robust_logdet_grad`` (optsample.codegen) against Python."""

from __future__ import annotations

import ctypes
import shutil

import numpy as np
import pytest

from optsample import plume_model
from optsample.codegen import compile_library, export_functions, write_sources
from optsample.estimation import fisher_information, parameter_scale, scale_fim
from optsample.estimation.robust_design import laplace_samples, standard_draws
from optsample.planning.robust_greedy import robust_greedy_function
from optsample.robots import Formation

D = ctypes.POINTER(ctypes.c_double)
THETA = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1


def _ptr(a):
    return np.ascontiguousarray(a, dtype=float).ctypes.data_as(D)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_exported_robust_criterion_matches_the_planner(tmp_path):
    """Oracle: second method: the C function's ED and smoothed-maximin values and gradients equal
    the robust greedy planner's CasADi function (built independently in Python, from unscaled past
    FIMs and a ridge) on the same samples, to 1e-9 relative; the per-sample log dets equal numpy's
    slogdet of the same matrices to 1e-9 relative."""
    model = plume_model("advection-diffusion-2d")
    S = 5
    ex = export_functions(model, batch_size=8, n_agents=4, include_rhc=False, robust_samples=S)
    write_sources(ex, tmp_path)
    lib = ctypes.CDLL(str(compile_library(tmp_path)[0]))
    form = Formation.square(6.0)
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(60, 100, 80), rng.uniform(60, 100, 80),
                         rng.uniform(200, 900, 80)])
    F = fisher_information(model, q, THETA, noise_std=0.1, wind=[0, 0])
    thetas = laplace_samples(model, THETA, np.linalg.inv(F), standard_draws(S, 7, seed=1))
    s = parameter_scale(model, THETA)
    ridge = 1e-6
    F_pasts = np.array([fisher_information(model, q, th, noise_std=0.1, wind=[0, 0])
                        for th in thetas])
    scaled = [scale_fim(Fk, s) + ridge * np.eye(7) for Fk in F_pasts]
    scaled = [0.5 * (Fk + Fk.T) for Fk in scaled]
    centre, t, beta = np.array([86.0, 72.0]), np.array([950.0]), np.array([2.0])
    # CasADi reads matrices column-major: the (2, A) offsets are the (A, 2) rows in C order, the
    # (p, S) samples the (S, p) rows, and
    # the (p, p S) past FIMs are the blocks one after the other (each symmetric)
    offsets = np.ascontiguousarray(form.offsets)
    fim_pasts = np.concatenate([Fk.ravel(order="F") for Fk in scaled])
    out = {k: np.empty(n) for k, n in (("ed", 1), ("g_ed", 2), ("mm", 1), ("g_mm", 2), ("ld", S))}
    rc = lib.osm_robust_logdet_grad_eval(
        _ptr(centre), _ptr(offsets), _ptr(t), _ptr(thetas), _ptr(np.zeros(2)),
        _ptr(np.array([0.1])), _ptr(s), _ptr(fim_pasts), _ptr(beta),
        out["ed"].ctypes.data_as(D), out["g_ed"].ctypes.data_as(D), out["mm"].ctypes.data_as(D),
        out["g_mm"].ctypes.data_as(D), out["ld"].ctypes.data_as(D))
    assert rc == 0
    for kind, key, gkey in (("ED", "ed", "g_ed"), ("maximin", "mm", "g_mm")):
        fn = robust_greedy_function(model, form, noise_std=0.1, ridge=ridge, n_samples=S,
                                    criterion=kind, smoothing=float(beta[0]))
        J, g, lds = fn(centre, 0.0, thetas.T, np.hstack(list(F_pasts)), s, t[0], np.zeros(2))
        assert out[key][0] == pytest.approx(float(J), rel=1e-9)
        np.testing.assert_allclose(out[gkey], np.asarray(g).ravel(), rtol=1e-8, atol=1e-12)
    qa = np.column_stack([centre + form.offsets, np.full(4, t[0])])
    for k in range(S):
        Fk = scaled[k] + scale_fim(fisher_information(model, qa, thetas[k], noise_std=0.1,
                                                      wind=[0, 0]), s)
        assert out["ld"][k] == pytest.approx(np.linalg.slogdet(Fk)[1], rel=1e-9)
