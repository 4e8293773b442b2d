"""``osm_rhc``: the receding-horizon planner's sqpmethod + qrqp solver exported to C whole.

The C of the solver is large (horizon 2, 4 agents: about 1 MB), so this file generates it with
horizon N = 2 and compiles it with ``-O1`` (``optsample.codegen.RHC_CFLAGS``, the Makefile's
``RHC_CFLAGS``): about 20 s here where ``-O2`` takes about twice that; the rest of the library
still gets ``-std=c99 -O2 -Wall``. Skipped where there is no C compiler.
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np
import pytest

from optsample.codegen import (
    RHC_CFLAGS,
    compile_library,
    export_functions,
    find_compiler,
    rhc_planner,
    write_sources,
)
from optsample.models import plume_model

pytestmark = pytest.mark.skipif(find_compiler("gcc") is None,
                                reason="no C compiler: gcc is not on PATH (shutil.which)")

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
HORIZON = 2
N_RANDOM = 30
D = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    model = plume_model("advection-diffusion-2d")
    out = tmp_path_factory.mktemp("codegen_rhc")
    ex = export_functions(model, batch_size=4, n_agents=4, rhc_options={"horizon": HORIZON})
    assert "osm_rhc" in ex.functions, ex.skipped
    write_sources(ex, out)
    lib_path, messages = compile_library(out)
    planner, _ = rhc_planner(model, 4, {"horizon": HORIZON})
    return {"ex": ex, "out": out, "lib_path": str(lib_path), "messages": messages,
            "planner": planner, "model": model}


def _problem(planner, model, rng):
    """A random planning problem near the plume: estimate, past samples, centre state, start."""
    from optsample.estimation import fisher_information

    th = TRUTH * rng.uniform(0.9, 1.1, 7)
    t = rng.uniform(150.0, 500.0)
    radius = np.sqrt(4 * th[0] * (t - th[6]))
    q_past = np.column_stack([th[4] + rng.normal(0, radius, 8), th[5] + rng.normal(0, radius, 8),
                              t - rng.uniform(0, 60, 8)])
    fim = fisher_information(model, q_past, th, noise_std=planner.noise_std)
    state = np.array([*(th[4:6] + rng.normal(0, radius, 2)), rng.uniform(-np.pi, np.pi)])
    params = planner.parameters(state, t, th, fim)
    lbx, ubx = planner.control_bounds()
    m = planner.margin + planner.radius
    lbg = np.tile([0.0 + m, 0.0 + m], HORIZON)
    ubg = np.tile([160.0 - m, 160.0 - m], HORIZON)
    x0 = rng.uniform(lbx, ubx)
    return {"x0": x0, "p": params, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}


def test_rhc_compiles_without_warnings(built):
    """Oracle: the compiler. The library with osm_rhc (``-std=c99 -Wall``, -O2 for the model's
    functions and -O1 for the solver's unit) compiles with no warning."""
    assert "-Wall" in RHC_CFLAGS and "-std=c99" in RHC_CFLAGS
    assert "warning" not in built["messages"], built["messages"]
    header = (built["out"] / "optsample_gen.h").read_text()
    assert "#define OSM_HAS_RHC 1" in header and f"#define OSM_RHC_HORIZON {HORIZON}" in header
    assert "int osm_rhc_eval(" in header


def test_rhc_matches_python_sqpmethod(built):
    """Oracle: the same NLP solved from Python by the planner's own sqpmethod + qrqp
    (``HorizonPlanner.solver_function("sqpmethod")``), from the same start, on 30 random
    problems. The C solver (loaded with ``casadi.external``) returns the same controls and
    objective to 1e-8 relative (controls scaled by their bounds)."""
    planner = built["planner"]
    py = planner.solver_function("sqpmethod", graph="mx")  # the Function exported
    c = ca.external("osm_rhc", built["lib_path"])
    rng = np.random.default_rng(21)
    scale = np.tile([planner.v_max, planner.omega_max], HORIZON)
    worst_x = worst_f = 0.0
    for _ in range(N_RANDOM):
        prob = _problem(planner, built["model"], rng)
        ref = py(**prob)
        got = c(**prob)
        worst_x = max(worst_x, float(np.max(np.abs(np.asarray(got["x"] - ref["x"]).ravel())
                                            / scale)))
        f_ref = float(ref["f"])
        worst_f = max(worst_f, abs(float(got["f"]) - f_ref) / max(abs(f_ref), 1.0))
    print(f"osm_rhc vs Python sqpmethod: controls {worst_x:.3g}, objective {worst_f:.3g}")
    assert worst_x <= 1e-8, worst_x
    assert worst_f <= 1e-8, worst_f


def test_rhc_plain_wrapper(built):
    """Oracle: ``casadi.external`` of the same library. The plain-array wrapper ``osm_rhc_eval``
    (ctypes) gives the same controls as the CasADi calling convention, bit for bit."""
    planner = built["planner"]
    lib = ctypes.CDLL(built["lib_path"])
    c = ca.external("osm_rhc", built["lib_path"])
    f = built["ex"].functions["osm_rhc"]
    rng = np.random.default_rng(4)
    for _ in range(5):
        prob = _problem(planner, built["model"], rng)
        ref = c(**prob)
        args = [np.ascontiguousarray(prob[k], dtype=float) for k in
                ("x0", "p", "lbx", "ubx", "lbg", "ubg")]
        args += [np.zeros(2 * HORIZON), np.zeros(args[4].size)]
        outs = [np.zeros(f.sparsity_out(i).numel()) for i in range(f.n_out())]
        assert lib.osm_rhc_eval(*[a.ctypes.data_as(D) for a in args + outs]) == 0
        assert np.array_equal(outs[0], np.asarray(ref["x"]).ravel())


def test_rhc_sequence_matches_python_solvers(built):
    """Oracles: two second methods on the bench's sequence of 8 warm-started steps
    (optsample.bench.codegen.rhc_sequence, the planner's own bounds): the C solver reaches the
    objective of the planner's Python sqpmethod and of Python Ipopt (an interior-point method)
    to 1e-6 relative at every step. At the module's horizon (N = 2), so the one compiled library
    serves; ``optsample bench --section codegen`` runs the same sequence at N = 5 and 10."""
    from optsample.bench.codegen import rhc_sequence

    planner, model = built["planner"], built["model"]
    solvers = {"c": ca.external("osm_rhc", built["lib_path"]),
               "python_sqpmethod": planner.solver_function("sqpmethod"),
               "python_ipopt": planner.solver_function("ipopt")}
    seq = rhc_sequence(planner, model, solvers, 8, repeat=1)
    ob = seq["objectives"]
    for other in ("python_sqpmethod", "python_ipopt"):
        rel = np.abs(ob["c"] - ob[other]) / np.maximum(np.abs(ob[other]), 1.0)
        assert np.max(rel) <= 1e-6, (other, rel)
    assert all(s == "Solve_Succeeded" for s in seq["status"]["python_ipopt"])
