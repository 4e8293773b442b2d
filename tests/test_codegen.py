"""The C export (optsample.codegen): generated C against the Python functions it came from.

The library is generated once per module (batch size 64, no osm_rhc: that one has its own file,
test_codegen_rhc.py) and compiled with ``gcc -std=c99 -O2 -Wall`` exactly as ``--compile`` does
(about 1-3 s here). Skipped only where there is no C compiler.
"""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from optsample.bench.codegen import plume_jac_numpy
from optsample.codegen import (
    CFLAGS,
    compile_example,
    compile_library,
    export_functions,
    find_compiler,
    generate,
    write_sources,
)
from optsample.errors import ConfigError
from optsample.estimation import fisher_information, fit, logdet_spd, parameter_scale, scale_fim
from optsample.models import plume_model

pytestmark = pytest.mark.skipif(find_compiler("gcc") is None,
                                reason="no C compiler: gcc is not on PATH (shutil.which)")

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
BATCH = 64
N_RANDOM = 120
D = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


@pytest.fixture(scope="module")
def built(tmp_path_factory, model):
    out = tmp_path_factory.mktemp("codegen")
    ex = export_functions(model, batch_size=BATCH, n_agents=4, include_rhc=False)
    write_sources(ex, out)
    lib_path, lib_msgs = compile_library(out)
    exe_path, exe_msgs = compile_example(out)
    lib = ctypes.CDLL(str(lib_path))
    return {"out": out, "ex": ex, "lib": lib, "lib_path": str(lib_path), "exe": exe_path,
            "messages": lib_msgs + exe_msgs}


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(D)


def _random_theta(rng, n):
    """Admissible parameters scattered around Table 7.1 (det D > 0 by construction)."""
    dxx = rng.uniform(0.03, 0.15, n)
    dyy = rng.uniform(0.03, 0.15, n)
    dxy = rng.uniform(-0.6, 0.6, n) * np.sqrt(dxx * dyy)
    return np.column_stack([dxx, dyy, dxy, rng.uniform(1e6, 1e7, n), rng.uniform(60, 100, n),
                            rng.uniform(60, 100, n), rng.uniform(0, 60, n)])


def _random_q(rng, n, theta):
    """Points near the source, mostly after the release, some before it (c = 0 there)."""
    t = theta[6] + rng.uniform(-20.0, 800.0, n)
    return np.column_stack([theta[4] + rng.normal(0, 15, n), theta[5] + rng.normal(0, 15, n), t])


def _informative_q(rng, n, theta):
    """Samples spread over the plume and over time (they identify every parameter, so the FIM is
    well conditioned: D and t0 trade off unless the times differ, docs/thesis-notes.md)."""
    t = theta[6] + rng.uniform(60.0, 700.0, n)
    spread = np.sqrt(4 * 0.1 * (t - theta[6]))  # about the plume's 1/e radius
    return np.column_stack([theta[4] + rng.normal(0, 1, n) * spread,
                            theta[5] + rng.normal(0, 1, n) * spread, t])


def _rel(a, b) -> float:
    """max |a - b| / max |b| over all entries (shapes flattened, never broadcast)."""
    a, b = np.asarray(a, float).reshape(-1), np.asarray(b, float).reshape(-1)
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_compiles_without_warnings(built):
    """Oracle: the compiler. ``gcc -std=c99 -O2 -Wall`` on the library and the example prints no
    warning (and no error, or the fixture would have raised)."""
    assert "-Wall" in CFLAGS and "-std=c99" in CFLAGS and "-O2" in CFLAGS
    assert "warning" not in built["messages"], built["messages"]


def test_header_documents_every_function(built, model):
    """Oracle: the header's own promise. Each exported function has a documentation block naming
    every input and output, the wrappers are declared, and the model's sizes are macros."""
    header = (built["out"] / "optsample_gen.h").read_text()
    for name, f in built["ex"].functions.items():
        block = header.split(f"/* ---- {name} ", 1)[1].split("*/", 1)[0]
        for i in range(f.n_in()):
            assert re.search(rf"\n \*\s+{i}\s+{f.name_in(i)}\s", block), (name, f.name_in(i))
        for i in range(f.n_out()):
            assert re.search(rf"\n \*\s+{i}\s+{f.name_out(i)}\s", block), (name, f.name_out(i))
        assert f"int {name}_eval(" in header
    assert f"#define OSM_N_PARAMS {model.n_params}" in header
    assert f"#define OSM_BATCH_SIZE {BATCH}" in header
    assert "#define OSM_HAS_RHC 0" in header
    assert "osm_rhc: not exported" in header


def test_plume_and_jacobian_match_python(built, model):
    """Oracle: the model's CasADi functions evaluated from Python (``value_and_jacobian``) and the
    hand-written numpy derivatives, at 120 random admissible (theta, q) pairs x 16 points; the C
    (``osm_plume_eval`` and ``osm_plume_jac_batch`` through ctypes) agrees to 1e-12 relative,
    Jacobian columns scaled by the parameter scale so that C0's small column counts."""
    lib = built["lib"]
    rng = np.random.default_rng(7)
    thetas = _random_theta(rng, N_RANDOM)
    wind = np.zeros(2)
    worst = 0.0
    for k in range(N_RANDOM):
        th = np.ascontiguousarray(thetas[k])
        wind = rng.uniform(-0.2, 0.2, 2)
        q = np.ascontiguousarray(_random_q(rng, 16, th))
        c, J = np.empty(16), np.empty((16, model.n_params))
        assert lib.osm_plume_jac_batch(16, _ptr(q), _ptr(th), _ptr(wind), _ptr(c), _ptr(J)) == 0
        c_py, J_py = model.value_and_jacobian(q, th, wind)
        s = parameter_scale(model, th)
        c_np, J_np = plume_jac_numpy(q, th, wind)
        one = np.empty(1)
        assert lib.osm_plume_eval(_ptr(np.ascontiguousarray(q[0])), _ptr(th), _ptr(wind),
                                  _ptr(one)) == 0
        worst = max(worst, _rel(c, c_py), _rel(J * s, J_py * s), _rel(one, c_py[:1]))
        assert _rel(c_np, c_py) <= 1e-10 and _rel(J_np * s, J_py * s) <= 1e-10
        if np.any(q[:, 2] <= th[6]):
            assert np.all(c[q[:, 2] <= th[6]] == 0.0)
    print(f"plume/plume_jac: worst relative error C vs Python {worst:.3g}")
    assert worst <= 1e-12, worst


def test_casadi_external_loads_the_library(built):
    """Oracle: the same CasADi Function from Python. ``casadi.external`` of each ``osm_*`` symbol
    (CasADi's calling convention) gives the values of the Function it was generated from, to
    1e-12 relative, at admissible inputs."""
    rng = np.random.default_rng(3)
    th = _random_theta(rng, 1)[0]
    q = _random_q(rng, BATCH, th)
    w = (rng.uniform(size=BATCH) > 0.2).astype(float)
    y = rng.uniform(0, 50, BATCH)
    s = parameter_scale(plume_model("advection-diffusion-2d"), th)
    inputs = {
        "osm_plume": [q[0], th, np.zeros(2)],
        "osm_plume_jac": [q[0], th, np.zeros(2)],
        "osm_fim": [q.T, th, np.zeros(2), 0.7, s, w],
        "osm_gn_step": [th, q.T, y, w, np.zeros(2), s, 1e-3],
    }
    for name, args in inputs.items():
        ext = ca.external(name, built["lib_path"])
        ref = built["ex"].functions[name].call(args)
        got = ext.call(args)
        for a, b in zip(got, ref):
            assert _rel(a, b) <= 1e-12, name


def test_fim_matches_fisher_information(built, model):
    """Oracle: ``optsample.estimation.fisher_information`` (6.2) scaled by ``scale_fim``, on 120
    random weighted batches (weights in {0, 0.5, 1, 2}; a weight w is noise_std / sqrt(w), a
    weight 0 drops the row); ``osm_fim_eval`` agrees to 1e-12 relative (Frobenius)."""
    lib = built["lib"]
    rng = np.random.default_rng(11)
    thetas = _random_theta(rng, N_RANDOM)
    worst = 0.0
    for k in range(N_RANDOM):
        th = np.ascontiguousarray(thetas[k])
        q = np.ascontiguousarray(_random_q(rng, BATCH, th))
        wind = rng.uniform(-0.2, 0.2, 2)
        weight = rng.choice([0.0, 0.5, 1.0, 2.0], BATCH)
        sigma = np.array([rng.uniform(0.1, 3.0)])
        s = np.ascontiguousarray(parameter_scale(model, th))
        F = np.empty((model.n_params, model.n_params))
        assert lib.osm_fim_eval(_ptr(q), _ptr(th), _ptr(wind), _ptr(sigma), _ptr(s),
                                _ptr(weight), _ptr(F)) == 0
        keep = weight > 0
        ref = scale_fim(fisher_information(model, q[keep], th, wind=wind,
                                           noise_std=sigma[0] / np.sqrt(weight[keep])), s)
        worst = max(worst, np.linalg.norm(F - ref) / np.linalg.norm(ref))
    print(f"fim: worst relative error C vs fisher_information {worst:.3g}")
    assert worst <= 1e-12, worst


def _agents_fim(model, centre, offsets, t, th, wind, sigma, s):
    q = np.column_stack([centre[0] + offsets[:, 0], centre[1] + offsets[:, 1],
                         np.full(len(offsets), t)])
    return scale_fim(fisher_information(model, q, th, wind=wind, noise_std=sigma), s)


def _logdet_difference(F_past, F_plus, F_minus) -> float:
    """``log det(F_past + F_plus) - log det(F_past + F_minus)`` without the cancellation of two
    large log dets: ``log det(I + L^-1 (F_plus - F_minus) L^-T)`` with ``L L^T = F_past +
    F_minus``. The difference of the new samples' FIMs is formed first (``F_past`` cancels
    exactly), so its rounding is relative to that small difference, not to ``|log det F|``."""
    L = np.linalg.cholesky(F_past + F_minus)
    X = np.linalg.solve(L, F_plus - F_minus)
    M = np.linalg.solve(L, X.T)
    lam = np.linalg.eigvalsh(0.5 * (M + M.T))
    return float(np.sum(np.log1p(lam)))


def _central_difference(model, F_past, centre, h, *args) -> np.ndarray:
    """Central difference of ``c -> log det(F_past + F_new(c))`` with step ``h`` m, (2,)."""
    out = []
    for e in np.eye(2):
        plus = _agents_fim(model, centre + h * e, *args)
        minus = _agents_fim(model, centre - h * e, *args)
        out.append(_logdet_difference(F_past, plus, minus) / (2 * h))
    return np.array(out)


def test_logdet_fim_grad_matches_python(built, model):
    """Oracles, at 120 random centres, times, estimates and past FIMs (informative samples plus a
    unit prior in scaled parameters):

    * the exported CasADi Function evaluated from Python: value and gradient to 1e-12 relative
      (they agree to the last bit: same operations);
    * ``logdet_spd`` (numpy's Cholesky of the unit-diagonal matrix, a different algorithm) of the
      past FIM plus ``fisher_information`` of the four new samples: two backward-stable log dets
      differ by up to about ``p eps cond(F)`` (first-order perturbation of log det), so the
      bound is ``10 p eps cond(F)``; with cond(F) up to 1e9 here a fixed 1e-12 relative is not a
      property of either method;
    * central differences (numpy, independent of CasADi's AD) for the gradient, with a tolerance
      derived per case from the difference's own error (the comment in the loop)."""
    lib = built["lib"]
    rng = np.random.default_rng(5)
    fn = built["ex"].functions["osm_logdet_fim_grad"]
    offsets = np.ascontiguousarray(np.array([[4.0, 0.0], [0.0, 4.0], [-4.0, 0.0], [0.0, -4.0]]))
    eps, p = np.finfo(float).eps, 7
    worst_v = worst_g = worst_fd = 0.0
    for _ in range(N_RANDOM):
        th = np.ascontiguousarray(_random_theta(rng, 1)[0])
        t = np.array([th[6] + rng.uniform(50, 600)])
        wind = rng.uniform(-0.05, 0.05, 2)
        radius = np.sqrt(4 * th[0] * (t[0] - th[6]))  # the plume's 1/e radius, m
        # within about one radius of the advected source: the new samples see the plume
        centre = th[4:6] + wind * (t[0] - th[6]) + rng.normal(0, 0.7 * radius, 2)
        sigma = np.array([rng.uniform(0.5, 2.0)])
        s = np.ascontiguousarray(parameter_scale(model, th))
        q_past = _informative_q(rng, 30, th)
        F_past = scale_fim(fisher_information(model, q_past, th, wind=wind, noise_std=sigma[0]), s)
        # a unit prior in scaled parameters (prior std = s); exactly symmetric, since the C reads
        # one triangle and numpy's scale_fim is symmetric only to rounding
        F_past = F_past + np.eye(7)
        F_past = np.ascontiguousarray(0.5 * (F_past + F_past.T))
        val, grad, ok = np.empty(1), np.empty(2), np.empty(1)
        assert lib.osm_logdet_fim_grad_eval(_ptr(centre), _ptr(offsets), _ptr(t), _ptr(th),
                                            _ptr(wind), _ptr(sigma), _ptr(s), _ptr(F_past),
                                            _ptr(val), _ptr(grad), _ptr(ok)) == 0
        assert ok[0] == 1.0
        args = (offsets, t[0], th, wind, sigma[0], s)
        F_tot = F_past + _agents_fim(model, centre, *args)
        cond = np.linalg.cond(F_tot)
        worst_v = max(worst_v, abs(val[0] - logdet_spd(F_tot)[0]) / (10 * p * eps * cond))
        py = fn(centre, offsets.T, t, th, wind, sigma, s, F_past)
        worst_g = max(worst_g, _rel(grad, py[1]), abs(val[0] - float(py[0])) / abs(float(py[0])))
        # The central difference is D(h) = f' + h^2 f'''/6 + O(h^4) (truncation) plus rounding.
        # Rounding: the log det difference is taken without cancelling two large log dets
        # (_logdet_difference, from F_new(c+h) - F_new(c-h) formed first), so its error is
        # relative to that difference, about p eps sqrt(cond F) (the triangular solves with
        # the Cholesky factor), instead of eps |f| / h. Truncation, estimated from the data with
        # a second step (Richardson): D(h) - D(h/2) = (3/4) h^2 f'''/6 + O(h^4), so the error of
        # D(h/2) is |D(h) - D(h/2)| / 3 (measured here: truncation dominates, the ratio of the
        # two errors is 4 to the digits shown); twice that is allowed. The exported gradient is exact
        # up to its own rounding, about p eps cond(F) |grad| like the log det it differentiates
        # (first-order perturbation of tr(F^-1 dF)), allowed 10 times as for the value above.
        # h = 1e-2 m against plume radii of 2.4 m and more keeps h^2 |f'''| / 6 far below |f'|.
        h = 1e-2
        d1 = _central_difference(model, F_past, centre, h, *args)
        d2 = _central_difference(model, F_past, centre, h / 2, *args)
        size = max(np.linalg.norm(grad), np.linalg.norm(d2))
        tol = (2 * np.linalg.norm(d1 - d2) / 3 + p * eps * np.sqrt(cond) * size
               + 10 * p * eps * cond * np.linalg.norm(grad))
        worst_fd = max(worst_fd, np.linalg.norm(grad - d2) / tol)
    print(f"logdet_fim_grad: C vs CasADi {worst_g:.3g}, vs numpy (in units of the bound) "
          f"{worst_v:.3g}, gradient vs central differences (in units of the bound) {worst_fd:.3g}")
    assert worst_v <= 1.0, worst_v
    assert worst_g <= 1e-12, worst_g
    assert worst_fd <= 1.0, worst_fd


def test_logdet_fim_grad_singular_is_minus_inf(built, model):
    """Oracle: ``logdet_spd``'s convention (-inf and ok False on a singular FIM). Samples taken
    before the release (t < t0) carry no information (c = 0 with a zero Jacobian) and there is no
    past information: the C gives -inf, ok = 0 and a zero (finite) gradient, never NaN."""
    lib = built["lib"]
    th = np.ascontiguousarray(TRUTH)
    centre, t = np.array([82.0, 79.0]), np.array([10.0])
    offsets = np.ascontiguousarray(np.array([[4.0, 0.0], [0.0, 4.0], [-4.0, 0.0], [0.0, -4.0]]))
    s = np.ascontiguousarray(parameter_scale(model, th))
    zeros = np.zeros((7, 7))
    val, grad, ok = np.empty(1), np.empty(2), np.empty(1)
    lib.osm_logdet_fim_grad_eval(_ptr(centre), _ptr(offsets), _ptr(t), _ptr(th), _ptr(np.zeros(2)),
                                 _ptr(np.array([1.0])), _ptr(s), _ptr(zeros), _ptr(val),
                                 _ptr(grad), _ptr(ok))
    ref, ref_ok = logdet_spd(_agents_fim(model, centre, offsets, 10.0, th, np.zeros(2), 1.0, s))
    assert not ref_ok and ref == -np.inf
    assert val[0] == -np.inf and ok[0] == 0.0
    assert np.all(grad == 0.0)


def _gn_step_numpy(model, th, q, y, w, wind, s, mu):
    c, J = model.value_and_jacobian(q, th, wind)
    Js = J * s
    r = c - y
    A = Js.T @ (w[:, None] * Js)
    g = Js.T @ (w * r)
    dz = np.linalg.solve(A + mu * np.diag(np.diag(A)), -g)
    return th + s * dz, 0.5 * np.sum(w * r**2), g


def test_gn_step_matches_numpy(built, model):
    """Oracles: the exported CasADi Function from Python (1e-12 relative) and an independent numpy
    step (``value_and_jacobian``, ``np.linalg.solve``) for the damped Gauss-Newton step at 120
    random batches; numpy's LU and the generated Cholesky differ by rounding amplified by the
    condition number of the normal matrix, so that comparison is at 1e-8 relative. The normal
    equations ``osm_gn_normal`` (no solve) match numpy's ``J_s^T W J_s`` and the step's own
    gradient and cost to 1e-12."""
    lib = built["lib"]
    fn = built["ex"].functions["osm_gn_step"]
    rng = np.random.default_rng(13)
    worst_py = worst_np = worst_normal = 0.0
    for _ in range(N_RANDOM):
        truth = _random_theta(rng, 1)[0]
        th = np.ascontiguousarray(truth * rng.uniform(0.9, 1.1, 7))
        q = np.ascontiguousarray(_random_q(rng, BATCH, truth))
        y = model.value(q, truth) + rng.normal(0, 1.0, BATCH)
        w = np.ascontiguousarray((rng.uniform(size=BATCH) > 0.1).astype(float))
        wind = np.zeros(2)
        s = np.ascontiguousarray(parameter_scale(model, th))
        mu = np.array([rng.choice([0.0, 1e-3, 1.0])])
        nxt, cost, grad, ok = np.empty(7), np.empty(1), np.empty(7), np.empty(1)
        assert lib.osm_gn_step_eval(_ptr(th), _ptr(q), _ptr(y), _ptr(w), _ptr(wind), _ptr(s),
                                    _ptr(mu), _ptr(nxt), _ptr(cost), _ptr(grad), _ptr(ok)) == 0
        assert ok[0] == 1.0
        py = fn(th, q.T, y, w, wind, s, mu)
        worst_py = max(worst_py, _rel(nxt, py[0]), _rel(cost, py[1]), _rel(grad, py[2]))
        A, g2, c2 = np.empty((7, 7)), np.empty(7), np.empty(1)
        assert lib.osm_gn_normal_eval(_ptr(th), _ptr(q), _ptr(y), _ptr(w), _ptr(wind), _ptr(s),
                                      _ptr(A), _ptr(g2), _ptr(c2)) == 0
        c_np, J_np = model.value_and_jacobian(q, th, wind)
        Js = J_np * s
        A_np = Js.T @ (w[:, None] * Js)
        worst_normal = max(worst_normal, _rel(A, A_np), _rel(g2, grad), _rel(c2, cost))
        ref_next, ref_cost, ref_grad = _gn_step_numpy(model, th, q, y, w, wind, s, mu[0])
        worst_np = max(worst_np, np.max(np.abs(nxt - ref_next) / s) / max(np.max(np.abs(th / s)), 1),
                       _rel(cost, ref_cost), _rel(grad, ref_grad))
    print(f"gn_step: C vs CasADi {worst_py:.3g}, vs numpy {worst_np:.3g}; gn_normal vs numpy "
          f"and gn_step {worst_normal:.3g}")
    assert worst_py <= 1e-12, worst_py
    assert worst_normal <= 1e-12, worst_normal
    assert worst_np <= 1e-8, worst_np


def _write_csv(path, q, y, *, nan_rows=()):
    rows = np.column_stack([q, y])
    lines = ["x,y,t,c"]
    for i, r in enumerate(rows):
        lines.append("nan,1,2,3" if i in nan_rows else ",".join(repr(float(v)) for v in r))
    path.write_text("\n".join(lines) + "\n")


def _parse(stdout: str) -> dict:
    out = {}
    for line in stdout.splitlines():
        key, _, val = line.partition(" = ")
        out[key.strip()] = float(val)
    return out


def test_example_program_fits_like_optsample_fit(built, model, tmp_path):
    """Oracle: ``optsample.fit`` (Gauss-Newton from Python) on the same CSV from the same start.
    60 noisy samples (sigma 1) of the Table 7.1 plume around the source, start 20% off (source
    2% off); the example program's estimate (``osm_gn_step`` iterated) agrees with it to 1e-6
    relative per parameter (both stop at the minimiser to within their own tolerances), and its
    cost to 1e-9. Two NaN rows are dropped and counted."""
    rng = np.random.default_rng(1)
    n = 62
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n), rng.uniform(100, 600, n)])
    y = model.value(q, TRUTH) + rng.normal(0, 1.0, n)
    csv = tmp_path / "samples.csv"
    _write_csv(csv, q, y, nan_rows=(3, 40))
    th0 = TRUTH * np.array([1.2, 1.2, 1.2, 1.2, 1.02, 0.98, 1.2])
    proc = subprocess.run([str(built["exe"]), str(csv), ",".join(repr(float(v)) for v in th0)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    res = _parse(proc.stdout)
    assert res["converged"] == 1 and res["n_samples"] == 60 and res["n_dropped"] == 2
    keep = np.ones(n, bool)
    keep[[3, 40]] = False
    est = fit(model, q[keep], y[keep], th0, noise_std=1.0, method="gauss-newton")
    assert est.success
    got = np.array([res[k] for k in model.param_names])
    rel = np.abs(got - est.theta) / np.maximum(np.abs(est.theta), model.typical_scale)
    print(f"example_fit vs optsample.fit: worst relative difference {np.max(rel):.3g}, "
          f"cost {abs(res['cost'] - est.cost) / est.cost:.3g}")
    assert np.max(rel) <= 1e-6, rel
    assert abs(res["cost"] - est.cost) <= 1e-9 * est.cost


def test_example_program_rejects_bad_input(built, tmp_path):
    """Oracle: the program's documented exit status 2 and one-line message for a wrong start
    vector, a malformed row and too few samples."""
    exe = str(built["exe"])
    csv = tmp_path / "s.csv"
    csv.write_text("x,y,t,c\n" + "\n".join("80,80,100,1" for _ in range(10)) + "\n")
    bad = subprocess.run([exe, str(csv), "1,2,3"], capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and "THETA0 needs 7" in bad.stderr
    short = tmp_path / "short.csv"
    short.write_text("x,y,t,c\n80,80,100,1\n80,81,100\n")
    res = subprocess.run([exe, str(short), ",".join(["1"] * 7)], capture_output=True, text=True,
                         timeout=30)
    assert res.returncode == 2 and "line 3: expected 4 numbers" in res.stderr
    few = tmp_path / "few.csv"
    few.write_text("x,y,t,c\n80,80,100,1\n")
    res = subprocess.run([exe, str(few), ",".join(["1"] * 7)], capture_output=True, text=True,
                         timeout=30)
    assert res.returncode == 2 and "need at least 7" in res.stderr


def test_example_program_fits_more_samples_than_a_batch(built, model, tmp_path):
    """Oracle: ``optsample.fit`` on the same data and start. 150 samples, more than the batch
    size N = 64: the example sums ``osm_gn_normal`` over three batches (the last padded with
    weight 0) and lands on the same estimate to 1e-6 relative per parameter."""
    rng = np.random.default_rng(2)
    n = 150
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n), rng.uniform(100, 600, n)])
    wind = np.array([0.02, -0.01])
    y = model.value(q, TRUTH, wind) + rng.normal(0, 1.0, n)
    csv = tmp_path / "samples.csv"
    _write_csv(csv, q, y)
    th0 = TRUTH * np.array([0.8, 1.2, 0.8, 0.8, 1.03, 0.97, 0.8])
    proc = subprocess.run([str(built["exe"]), str(csv), ",".join(repr(float(v)) for v in th0),
                           ",".join(repr(float(v)) for v in wind)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    res = _parse(proc.stdout)
    assert res["n_batches"] == 3 and res["n_samples"] == n and res["converged"] == 1
    est = fit(model, q, y, th0, wind=wind, noise_std=1.0, method="gauss-newton")
    assert est.success
    got = np.array([res[k] for k in model.param_names])
    rel = np.abs(got - est.theta) / np.maximum(np.abs(est.theta), model.typical_scale)
    print(f"example_fit (3 batches) vs optsample.fit: worst relative difference {np.max(rel):.3g}")
    assert np.max(rel) <= 1e-6, rel


def test_cli_writes_the_library_without_rhc(tmp_path, capsys):
    """Oracle: the CLI's contract. ``optsample codegen --out DIR --no-rhc`` writes the C, header
    and Makefile; osm_rhc is reported as not exported with the reason and every other function
    is still written."""
    from optsample.cli import main

    out = tmp_path / "gen"
    assert main(["codegen", "--out", str(out), "--no-rhc", "--batch-size", "8"]) == 0
    text = capsys.readouterr().out
    assert "not exported: osm_rhc: not requested" in text
    header = (out / "optsample_gen.h").read_text()
    for name in ("osm_plume", "osm_plume_jac", "osm_fim", "osm_logdet_fim_grad", "osm_gn_step"):
        assert f"int {name}(const casadi_real** arg" in header
    assert "#define OSM_HAS_RHC 0" in header
    assert (out / "Makefile").exists() and (out / "optsample_gen.c").exists()
    assert not (out / "optsample_gen_rhc.c").exists()


def test_bad_options_raise_config_error(tmp_path):
    """Oracle: the input rules (ConfigError naming the field and value)."""
    with pytest.raises(ConfigError, match="batch_size must be an integer >= 1, got 0"):
        generate(tmp_path, batch_size=0, include_rhc=False)
    with pytest.raises(ConfigError, match="model must be one of"):
        generate(tmp_path, model="no-such-model", include_rhc=False)
    with pytest.raises(ConfigError, match="rhc option 'horizn' is unknown"):
        export_functions("advection-diffusion-2d", rhc_options={"horizn": 3})


@pytest.mark.skipif(shutil.which("make") is None, reason="no make on PATH")
def test_makefile_builds_library_and_example(tmp_path, model):
    """Oracle: the Makefile's own targets. ``make`` in a freshly generated folder builds
    liboptsample_gen.so and example_fit with the documented flags, without warnings, and the
    example runs (usage message, exit status 2, when called without arguments)."""
    generate(tmp_path, model=model, batch_size=16, include_rhc=False)
    proc = subprocess.run(["make"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr and "-std=c99 -O2 -Wall" in proc.stdout
    assert (tmp_path / "liboptsample_gen.so").exists()
    run = subprocess.run([str(tmp_path / "example_fit")], capture_output=True, text=True,
                         timeout=30)
    assert run.returncode == 2 and "usage" in run.stderr and "Dxx" in run.stderr


_REFERENCE = {  # an admissible reference theta per model, in its param_names order
    "advection-diffusion-3d": [0.07, 0.06, 0.05, -0.01, 0.005, 0.004, 5e6, 80.0, 80.0, 2.0, 30.0],
    "diffusion-2d": list(TRUTH),
    "continuous-source": [0.1, 2.0, 80.0, 80.0, 30.0],
}


@pytest.mark.parametrize("name", sorted(_REFERENCE))
def test_other_models_export_and_agree(name, tmp_path):
    """Oracle: each model's CasADi ``value_and_jacobian`` from Python. The 3-D impulse response,
    the diffusion-only response and the continuous source export and compile without warnings,
    and ``osm_plume_jac_batch`` agrees with Python to 1e-12 relative (columns scaled) at 100
    random points about a reference 10% perturbed; the 3-D model has no osm_logdet_fim_grad
    (its samples are not planar) and says so."""
    mdl = plume_model(name)
    # the library alone (not the example program, which compiles it a second time), with one
    # robust sample: the oracle is the model's Jacobian, and the C of every function still compiles
    ex = export_functions(mdl, batch_size=8, include_rhc=False, robust_samples=1)
    write_sources(ex, tmp_path)
    lib_path, messages = compile_library(tmp_path)
    assert "warning" not in messages, messages
    if mdl.q_dim != 3:
        assert "osm_logdet_fim_grad" in ex.skipped
    lib = ctypes.CDLL(str(lib_path))
    rng = np.random.default_rng(17)
    ref = np.array(_REFERENCE[name])
    th = np.ascontiguousarray(ref * rng.uniform(0.9, 1.1, ref.size))
    n = 100
    i0 = mdl.param_names.index("x0")
    it0 = mdl.param_names.index("t0")
    q = np.empty((n, mdl.q_dim))
    q[:, : mdl.q_dim - 1] = th[i0:i0 + mdl.q_dim - 1] + rng.normal(0, 8, (n, mdl.q_dim - 1))
    q[:, -1] = th[it0] + rng.uniform(1.0, 600.0, n)
    q = np.ascontiguousarray(q)
    wind = np.ascontiguousarray(rng.uniform(-0.1, 0.1, mdl.wind_dim))
    c, J = np.empty(n), np.empty((n, mdl.n_params))
    assert lib.osm_plume_jac_batch(n, _ptr(q), _ptr(th), _ptr(wind), _ptr(c), _ptr(J)) == 0
    c_py, J_py = mdl.value_and_jacobian(q, th, wind)
    s = parameter_scale(mdl, th)
    assert _rel(c, c_py) <= 1e-12 and _rel(J * s, J_py * s) <= 1e-12


def test_logdet_fim_grad_matches_the_greedy_planner(built, model):
    """Oracle: the greedy planner's own CasADi function (``optsample.planning.greedy``,
    ``greedy_dopt``: log det of ``S F_past S + F_next + regularisation I`` and its gradient, built from
    ``fim_expression`` and ``logdet_expression`` by another author). With the offsets rotated by
    the heading and ``fim_past = S F_past S + regularisation I``, the C gives the same value and gradient
    at 100 random centres, to 1e-10 relative (two Cholesky variants, LL^T and LDL^T; the past
    FIMs here are well conditioned, cond < 1e8)."""
    from optsample.planning import greedy
    from optsample.robots import Formation

    lib = built["lib"]
    formation = Formation.polygon(4, 4.0)
    regularisation = 1e-6
    rng = np.random.default_rng(8)
    worst = 0.0
    n_checked = 0
    for _ in range(100):
        th = np.ascontiguousarray(_random_theta(rng, 1)[0])
        sigma = rng.uniform(0.5, 2.0)
        fn = greedy.greedy_function(model, formation, noise_std=sigma, regularisation=regularisation)
        t = th[6] + rng.uniform(50, 600)
        radius = np.sqrt(4 * th[0] * (t - th[6]))
        centre = th[4:6] + rng.normal(0, 0.7 * radius, 2)
        heading = rng.uniform(-np.pi, np.pi)
        s = np.ascontiguousarray(parameter_scale(model, th))
        F_past = fisher_information(model, _informative_q(rng, 30, th), th, noise_std=sigma)
        F_past = F_past + np.diag(1.0 / s**2)  # unit prior in scaled parameters
        Fs = scale_fim(F_past, s) + regularisation * np.eye(7)
        Fs = np.ascontiguousarray(0.5 * (Fs + Fs.T))
        if np.linalg.cond(Fs) > 1e8:
            continue
        n_checked += 1
        c, sn = np.cos(heading), np.sin(heading)
        offsets = np.ascontiguousarray(formation.offsets @ np.array([[c, sn], [-sn, c]]))
        val, grad, ok = np.empty(1), np.empty(2), np.empty(1)
        lib.osm_logdet_fim_grad_eval(_ptr(centre), _ptr(offsets), _ptr(np.array([t])), _ptr(th),
                                     _ptr(np.zeros(2)), _ptr(np.array([sigma])), _ptr(s), _ptr(Fs),
                                     _ptr(val), _ptr(grad), _ptr(ok))
        J, dJ = fn(centre, heading, th, F_past, s, t, np.zeros(2))
        worst = max(worst, abs(val[0] - float(J)) / abs(float(J)), _rel(grad, dJ))
    print(f"logdet_fim_grad vs greedy_dopt: worst relative difference {worst:.3g} "
          f"({n_checked} cases)")
    assert n_checked >= 50
    assert worst <= 1e-10, worst


def test_example_program_reports_failure_from_an_uninformative_start(built, model, tmp_path):
    """Oracle: ``optsample.fit`` from the same start, which reports failure. From the thesis's
    a-priori source position (1, 1), about 110 m from a plume that the samples see, the predicted
    plume misses every sample and the data carry no gradient towards the source
    (docs/thesis-notes.md): the example accepts no step, prints converged = 0 and exits with 1 instead
    of wandering off to a meaningless estimate."""
    rng = np.random.default_rng(1)
    n = 40
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n), rng.uniform(100, 600, n)])
    y = model.value(q, TRUTH) + rng.normal(0, 1.0, n)
    csv = tmp_path / "samples.csv"
    _write_csv(csv, q, y)
    th0 = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])  # Table 7.1's a-priori values
    proc = subprocess.run([str(built["exe"]), str(csv), ",".join(repr(float(v)) for v in th0)],
                          capture_output=True, text=True, timeout=60)
    res = _parse(proc.stdout)
    assert proc.returncode == 1 and res["converged"] == 0
    assert np.allclose([res[k] for k in model.param_names], th0, rtol=0, atol=0)
    assert not fit(model, q, y, th0, noise_std=1.0, method="gauss-newton").success
