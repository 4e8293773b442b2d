"""Plume models: the public API, the release-time rule, robustness, errors, and agreement with the
independent numpy truth field (optsample.world.analytic.ImpulsePlumeField)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import optsample
from optsample.errors import ConfigError
from optsample.models import MODELS, plume_model
from optsample.world.analytic import ImpulsePlumeField

TABLE_7_1 = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])

ALL_MODELS = [
    ("advection-diffusion-2d", {}),
    ("advection-diffusion-2d", {"normalisation": "physical"}),
    ("diffusion-2d", {}),
    ("diffusion-2d", {"normalisation": "physical"}),
    ("advection-diffusion-3d", {}),
    ("continuous-source", {"form": "thesis"}),
    ("continuous-source", {"form": "point-3d"}),
    ("continuous-source", {"form": "line-2d"}),
]
IDS = [f"{n}{'/' + '/'.join(map(str, o.values())) if o else ''}" for n, o in ALL_MODELS]


def _nominal(model):
    """A nominal admissible theta and wind for each model family."""
    if model.name == "advection-diffusion-3d":
        theta = np.array([0.07, 0.06, 0.05, -0.01, 0.005, 0.002, 5e6, 80.0, 80.0, 2.0, 30.0])
        return theta, np.array([0.2, -0.1, 0.05])
    if model.name == "continuous-source":
        return np.array([0.1, 3.0, 80.0, 80.0, 30.0]), np.array([0.2, -0.1])
    return TABLE_7_1.copy(), np.array([0.2, -0.1])


# ----------------------------------------------------------------------------- the public API

def test_public_api_names_and_shapes():
    """Oracle: the API contract (docs/api.md): names, param_names of (3.9), q_dim, shapes."""
    assert optsample.plume_model is plume_model
    assert set(MODELS) == {"advection-diffusion-2d", "advection-diffusion-3d", "diffusion-2d",
                           "continuous-source", "surrogate"}
    m = plume_model("advection-diffusion-2d")
    assert m.param_names == ("Dxx", "Dyy", "Dxy", "C0", "x0", "y0", "t0")
    assert m.q_dim == 3 and m.options["normalisation"] == "thesis"
    assert plume_model("advection-diffusion-3d").q_dim == 4
    q = np.array([[85.0, 78.0, 200.0], [90.0, 70.0, 500.0], [0.0, 0.0, 10.0]])
    c = m.value(q, TABLE_7_1, [0.1, 0.0])
    jac = m.jacobian(q, TABLE_7_1, [0.1, 0.0])
    c2, jac2 = m.value_and_jacobian(q, TABLE_7_1, [0.1, 0.0])
    assert c.shape == (3,) and jac.shape == (3, 7)
    np.testing.assert_array_equal(c, c2)
    np.testing.assert_array_equal(jac, jac2)
    assert [m.function.name_in(i) for i in range(3)] == ["q", "theta", "wind"]
    assert m.jacobian_function.name_out(1) == "dc_dtheta"
    # the same model object is reused, not rebuilt
    assert plume_model("advection-diffusion-2d") is m
    assert plume_model("advection-diffusion-2d", normalisation="physical") is not m


@pytest.mark.parametrize("name,options", ALL_MODELS, ids=IDS)
def test_batch_equals_rows_and_dict_theta(name, options):
    """Oracle: a second evaluation path. A batch of samples gives, row by row, what each sample
    alone gives (value and Jacobian, so the (n, p) reshaping is right), and theta as a dict keyed by
    name gives the same as the array.
    """
    model = plume_model(name, **options)
    theta, wind = _nominal(model)
    rng = np.random.default_rng(1)
    n = 6
    q = np.empty((n, model.q_dim))
    src = theta[list(model.param_names).index("x0"):][: model.q_dim - 1]
    q[:, :-1] = src + rng.normal(0, 6, (n, model.q_dim - 1))
    q[:, -1] = theta[-1] + rng.uniform(-20, 800, n)
    c, jac = model.value_and_jacobian(q, theta, wind)
    for i in range(n):
        ci, ji = model.value_and_jacobian(q[i], theta, wind)
        np.testing.assert_array_equal(c[i], ci[0])
        np.testing.assert_array_equal(jac[i], ji[0])
    as_dict = dict(zip(model.param_names, theta))
    np.testing.assert_array_equal(model.value(q, as_dict, wind), c)
    assert model.value(np.zeros((0, model.q_dim)), theta, wind).shape == (0,)
    assert model.jacobian(np.zeros((0, model.q_dim)), theta, wind).shape == (0, model.n_params)


def test_functions_embed_symbolically():
    """Oracle: the numeric path. The casadi.Function called on MX symbols (as planners do) gives
    the same value and Jacobian as value()/jacobian()."""
    model = plume_model("advection-diffusion-2d")
    q = ca.MX.sym("q", 3)
    th = ca.MX.sym("th", 7)
    c, dc = model.jacobian_function(q, th, ca.DM([0.2, -0.1]))
    f = ca.Function("embedded", [q, th], [c, dc])
    pt = np.array([85.0, 78.0, 200.0])
    ce, de = f(pt, TABLE_7_1)
    cv, jv = model.value_and_jacobian(pt, TABLE_7_1, [0.2, -0.1])
    assert float(ce) == pytest.approx(cv[0], rel=1e-14)
    np.testing.assert_allclose(np.asarray(de).ravel(), jv[0], rtol=1e-14)


# --------------------------------------------------------------------- before the release

@pytest.mark.parametrize("name,options", ALL_MODELS, ids=IDS)
def test_zero_before_release_with_finite_jacobian(name, options):
    """Oracle: the model's rule (nothing released yet). At t <= t0 (t = t0 exactly, a hair and
    far before, at the source and away from it; also within DT_MIN = 1e-6 s after, which counts as
    not yet released) the value is exactly 0 and the Jacobian finite (and 0); 1 s after the
    release the value at the source is positive.
    """
    model = plume_model(name, **options)
    theta, wind = _nominal(model)
    t0 = theta[-1]
    src = theta[list(model.param_names).index("x0"):][: model.q_dim - 1]
    times = [t0, t0 - 1e-12, t0 - 1e-3, t0 - 1e6, t0 + 5e-7]
    q = np.array([[*src, t] for t in times] + [[*(src + 50.0), t0 - 1.0]])
    c, jac = model.value_and_jacobian(q, theta, wind)
    assert np.all(c == 0.0)
    assert np.all(np.isfinite(jac)) and np.all(jac == 0.0)
    after = model.value(np.array([[*src, t0 + 1.0]]), theta, np.zeros_like(wind))
    assert after[0] > 0


# ------------------------------------------------------------- no NaN / inf, anywhere admissible

@pytest.mark.parametrize("name,options", ALL_MODELS, ids=IDS)
def test_far_field_underflows_cleanly(name, options):
    """Oracle: property. Far from the plume (1e4 m, and 1e3 m a second after the release) the
    exponential underflows: the value is 0 or subnormal-small, never NaN, and the Jacobian is
    finite. (The hypothesis test below covers the whole admissible box; this pins the case.)
    """
    model = plume_model(name, **options)
    theta, wind = _nominal(model)
    t0 = theta[-1]
    src = theta[list(model.param_names).index("x0"):][: model.q_dim - 1]
    q = np.array([[*(src + 1e4), t0 + 100.0], [*(src - 1e3), t0 + 1.0], [*(src + 1e3), t0 + 1e-5]])
    c, jac = model.value_and_jacobian(q, theta, wind)
    assert np.all(np.isfinite(c)) and np.all(np.isfinite(jac))
    assert np.all(c <= 1e-300)
    assert np.any(c == 0.0)  # the underflow really happens

def _spd_from(lams, angles, dim):
    if dim == 2:
        c, s = math.cos(angles[0]), math.sin(angles[0])
        rot = np.array([[c, -s], [s, c]])
    else:
        a, b, g = angles
        rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
        rx = np.array([[1, 0, 0], [0, math.cos(g), -math.sin(g)], [0, math.sin(g), math.cos(g)]])
        rot = rz @ ry @ rx
    return rot @ np.diag(lams) @ rot.T


_log_d = st.floats(-4, 2)            # D eigenvalues 1e-4 .. 1e2 m^2/s (condition up to 1e6)
_angle = st.floats(0, math.pi)
_coord = st.floats(-1e4, 1e4)        # far field included: up to 2e4 m from the source
_log_c0 = st.floats(-3, 9)
_time = st.floats(-1e5, 1e5)
_dt = st.one_of(st.floats(-1e5, 1e5), st.floats(-1e-5, 1e-5), st.just(0.0))
_wind = st.floats(-20, 20)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
@pytest.mark.parametrize("name,options", ALL_MODELS, ids=IDS)
def test_no_nan_or_inf_for_admissible_input(name, options, data):
    """Oracle: property: no NaN or inf from value or Jacobian for any admissible input.
    Admissible here: D positive definite with eigenvalues 1e-4..1e2 m^2/s in any orientation,
    K in 1e-4..1e2, C0/q0 1e-3..1e9, coordinates +-1e4 m (the far field, where exp underflows),
    t0 +-1e5 s, t - t0 anywhere in +-1e5 s including 0 and +-1e-5 s, wind +-20 m/s. Also the
    source point itself (the continuous forms' singular point, regularised by the core).
    """
    model = plume_model(name, **options)
    dim = 3 if model.name == "advection-diffusion-3d" else 2
    coords = np.array([data.draw(_coord) for _ in range(dim)])
    src = np.array([data.draw(_coord) for _ in range(dim)])
    t0 = data.draw(_time)
    c0 = 10 ** data.draw(_log_c0)
    wind = np.array([data.draw(_wind) for _ in range(model.wind_dim)])
    if model.name == "continuous-source":
        theta = np.array([10 ** data.draw(_log_d), c0, *src, t0])
    else:
        d = _spd_from([10 ** data.draw(_log_d) for _ in range(dim)],
                      [data.draw(_angle) for _ in range(1 if dim == 2 else 3)], dim)
        if dim == 2:
            theta = np.array([d[0, 0], d[1, 1], d[0, 1], c0, *src, t0])
        else:
            theta = np.array([d[0, 0], d[1, 1], d[2, 2], d[0, 1], d[0, 2], d[1, 2], c0, *src, t0])
    if not model.is_admissible(theta):   # rounding at condition ~1e6 can break PD: not admissible
        with pytest.raises(ConfigError):
            model.value(np.zeros((1, model.q_dim)), theta, wind)
        return
    dts = [data.draw(_dt) for _ in range(3)]
    q = np.array([[*coords, t0 + dts[0]], [*src, t0 + dts[1]], [*(src + 1e-3), t0 + dts[2]]])
    c, jac = model.value_and_jacobian(q, theta, wind)
    assert np.all(np.isfinite(c)) and np.all(np.isfinite(jac))
    assert np.all(c >= 0)


# --------------------------------------------------------------------------------- errors

@pytest.mark.parametrize("theta,needle", [
    ([-0.07, 0.07, 0.0, 5e6, 80, 80, 30], "Dxx=-0.07"),
    ([0.07, -0.02, 0.0, 5e6, 80, 80, 30], "Dyy=-0.02"),
    ([0.07, 0.07, 0.08, 5e6, 80, 80, 30], "Dxy=0.08"),
    ([0.07, 0.07, 0.07, 5e6, 80, 80, 30], "det D = 0"),
])
def test_non_pd_dispersion_raises_config_error_naming_the_value(theta, needle):
    """Oracle: the error contract (docs/design.md): a D that is not positive definite raises
    ConfigError (a ValueError), one line, naming the offending value; from value(), jacobian() and
    check_theta() alike, for both 2-D models.
    """
    q = np.array([[80.0, 80.0, 100.0]])
    for name in ("advection-diffusion-2d", "diffusion-2d"):
        model = plume_model(name)
        for call in (lambda m=model: m.value(q, theta), lambda m=model: m.jacobian(q, theta),
                     lambda m=model: m.check_theta(theta)):
            with pytest.raises(ConfigError, match="positive definite") as info:
                call()
            msg = str(info.value)
            assert needle in msg and "\n" not in msg and isinstance(info.value, ValueError)
        assert not model.is_admissible(np.asarray(theta, dtype=float))


def test_non_pd_3d_and_bad_diffusivity():
    """Oracle: the error contract. 3-D: positive diagonal but an indefinite D (Dxy^2 > Dxx Dyy in
    a 3 x 3) names the values and the failing minor; continuous source: K <= 0 names K."""
    m3 = plume_model("advection-diffusion-3d")
    theta = np.array([0.07, 0.07, 0.05, 0.09, 0.0, 0.0, 5e6, 0, 0, 0, 30])
    with pytest.raises(ConfigError, match=r"Dxy=0\.09.*minors") as info:
        m3.value(np.array([[0.0, 0.0, 0.0, 100.0]]), theta, np.zeros(3))
    assert "\n" not in str(info.value)
    mc = plume_model("continuous-source")
    with pytest.raises(ConfigError, match=r"K must be > 0, got -0\.1"):
        mc.value(np.array([[0.0, 0.0, 100.0]]), [-0.1, 1.0, 0, 0, 0])


@pytest.mark.parametrize("call,pattern", [
    (lambda: plume_model("advection-diffusion-2D"), r"did you mean 'advection-diffusion-2d'\?"),
    (lambda: plume_model("difusion-2d"), r"did you mean 'diffusion-2d'\?"),
    (lambda: plume_model("gaussian-puff"), r"model must be one of \['advection-diffusion-2d'"),
    (lambda: plume_model("advection-diffusion-2d", normalization="physical"),
     r"no option 'normalization'.*did you mean 'normalisation'\?"),
    (lambda: plume_model("advection-diffusion-2d", normalisation="phys"),
     r"normalisation must be one of \['thesis', 'physical'\], got 'phys'; did you mean 'physical'"),
    (lambda: plume_model("continuous-source", form="point3d"), r"did you mean 'point-3d'\?"),
    (lambda: plume_model("continuous-source", shape="line-2d"), r"no option 'shape'"),
    (lambda: plume_model("continuous-source", core_radius=0.0), r"core_radius must be .* got 0"),
    (lambda: plume_model("continuous-source", core_radius=[1.0]), r"core_radius.*got \[1\.0\]"),
    (lambda: plume_model("advection-diffusion-3d", normalisation="thesis"),
     r"no option 'normalisation'"),
])
def test_unknown_names_and_options_give_clear_errors(call, pattern):
    """Oracle: the error contract. Unknown model names, options and option values raise one-line
    ConfigErrors that list what is valid and suggest the closest match where there is one."""
    with pytest.raises(ConfigError, match=pattern) as info:
        call()
    assert "\n" not in str(info.value)


def test_bad_shapes_and_values_of_inputs():
    """Oracle: the error contract, for q, theta and wind of the wrong size or non-finite."""
    m = plume_model("advection-diffusion-2d")
    with pytest.raises(ConfigError, match=r"q must be an \(n, 3\) array"):
        m.value(np.zeros((2, 4)), TABLE_7_1)
    with pytest.raises(ConfigError, match="theta must have 7 entries"):
        m.value(np.zeros((1, 3)), TABLE_7_1[:6])
    with pytest.raises(ConfigError, match=r"theta.C0 must be finite, got nan"):
        m.value(np.zeros((1, 3)), np.where(np.arange(7) == 3, np.nan, TABLE_7_1))
    with pytest.raises(ConfigError, match="unknown parameter 'D'"):
        m.value(np.zeros((1, 3)), {"D": 0.1})
    with pytest.raises(ConfigError, match="missing parameter 't0'"):
        m.value(np.zeros((1, 3)), dict(zip(m.param_names[:6], TABLE_7_1[:6])))
    with pytest.raises(ConfigError, match="wind must have 2 entries"):
        m.value(np.zeros((1, 3)), TABLE_7_1, [1.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="wind must be finite"):
        m.value(np.zeros((1, 3)), TABLE_7_1, [np.inf, 0.0])


# ---------------------------------------------------------- the second implementation (numpy)

@pytest.mark.parametrize("normalisation", ["thesis", "physical"])
@pytest.mark.parametrize("name", ["advection-diffusion-2d", "diffusion-2d"])
def test_model_agrees_with_analytic_field(name, normalisation):
    """Oracle: optsample.world.analytic.ImpulsePlumeField, an independent numpy implementation of
    (3.7). Values agree to 1e-12 relative at 300 points spread over the plume, before and after the
    release, at Table 7.1 and at 4 random parameter sets; the Jacobian agrees to 1e-6 (the
    test_models_jacobian.py measure: entrywise, floored at 1e-3 of its scaled row) with central
    differences of the field over its constructor parameters (step 1e-5 of each scale).
    diffusion-2d is the field with zero wind (the wind given to the model is ignored).
    """
    model = plume_model(name, normalisation=normalisation)
    rng = np.random.default_rng(21)
    sets = [TABLE_7_1]
    for _ in range(4):
        lam = 10 ** rng.uniform(-2, 0, 2)
        d = _spd_from(lam, [rng.uniform(0, math.pi)], 2)
        sets.append(np.array([d[0, 0], d[1, 1], d[0, 1], 10 ** rng.uniform(0, 7),
                              *rng.uniform(-100, 100, 2), rng.uniform(-100, 100)]))
    for theta in sets:
        wind = rng.uniform(-0.5, 0.5, 2)
        vel = tuple(wind) if name == "advection-diffusion-2d" else (0.0, 0.0)

        def field(th, vel=vel):
            return ImpulsePlumeField(*th, velocity=vel, normalisation=normalisation)

        f = field(theta)
        dt = np.concatenate([rng.uniform(-50, 0, 20), 10 ** rng.uniform(0, 3, 40)])
        chol = np.linalg.cholesky(2 * np.array([[theta[0], theta[2]], [theta[2], theta[1]]]))
        spread = np.sqrt(np.abs(dt))[:, None] * (rng.normal(0, 1.2, (60, 2)) @ chol.T)
        xy = theta[4:6] + np.asarray(vel) * np.maximum(dt, 0)[:, None] + spread
        q = np.column_stack([xy, theta[6] + dt])
        c, jac = model.value_and_jacobian(q, theta, wind)
        ref = f.concentration(q[:, :2], q[:, 2])
        live = ref > 0
        assert np.all(c[~live] == 0) and np.all(ref[dt <= 0] == 0)
        np.testing.assert_allclose(c[live], ref[live], rtol=1e-12, atol=0)
        # Jacobian: central differences of the numpy field, per parameter scale
        lam_min = np.linalg.eigvalsh(np.array([[theta[0], theta[2]], [theta[2], theta[1]]]))[0]
        peak = np.array([f.concentration(f.maximum(t)[None, :], t)[0] for t in q[:, 2]])
        keep = live & (c > 1e-3 * peak)   # not vanishingly small beside the plume's own peak
        assert keep.sum() >= 15
        for i in np.flatnonzero(keep)[:15]:
            dti = q[i, 2] - theta[6]
            width = math.sqrt(2 * lam_min * dti)
            speed = max(math.hypot(*vel), 1e-12)
            scales = np.array([lam_min] * 3 + [theta[3], width, width, min(dti, width / speed)])
            fd = np.empty(7)
            for j in range(7):
                h = 1e-5 * scales[j]
                tp, tm = theta.copy(), theta.copy()
                tp[j] += h
                tm[j] -= h
                fd[j] = (field(tp).concentration(q[i:i + 1, :2], q[i, 2])[0]
                         - field(tm).concentration(q[i:i + 1, :2], q[i, 2])[0]) / (2 * h)
            s_ad, s_fd = jac[i] * scales, fd * scales
            floor = 1e-3 * np.max(np.abs(s_ad))
            err = np.abs(s_fd - s_ad) / np.maximum(np.abs(s_ad), floor)
            assert err.max() <= 1e-6, (theta, q[i], err)
