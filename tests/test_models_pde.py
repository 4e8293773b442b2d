"""The plume models against the equations they claim to solve.

* 2-D impulse response (3.7), physical normalisation: the residual of (3.5),
  ``dC/dt + V.grad C - div(D grad C)``, computed by CasADi AD of the model's own symbolic
  expression (first and second derivatives in x, y, t), vanishes; the plane integral is C0.
* Thesis normalisation: the residual is exactly ``-C / (2 (t - t0))`` and the plane integral is
  ``C0 / sqrt(4 pi (t - t0))`` (both follow from N_thesis = N_physical * sqrt(4 pi dt)).
* 3-D response (3.6): residual of the 3-D equation vanishes; the space integral is C0.
* Continuous source (6.7): the point-3d form solves the 3-D diffusion equation away from the
  source, the line-2d form the 2-D one, each with source strength q0; the thesis's form is
  reproduced as printed. special.erfc and special.exp1 against scipy.special.

Points are drawn as in test_models_jacobian.py: within Mahalanobis distance 2.5 of the advected
source, where the plume is not vanishingly small.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy import integrate, special

from optsample.models import plume_model
from optsample.models.special import erfc, exp1

N_PDE = 100


def _spd(rng, dim):
    lam_min = 10 ** rng.uniform(-2, 0)
    lam = lam_min * np.concatenate([[1.0], 10 ** rng.uniform(0, np.log10(5), dim - 1)])
    rot, _ = np.linalg.qr(rng.standard_normal((dim, dim)))
    return rot @ np.diag(lam) @ rot.T


def _z(rng, dim, zmax=2.5):
    z = rng.standard_normal(dim)
    nz = np.linalg.norm(z)
    return z if nz <= zmax else z * (zmax * rng.uniform() / nz)


def _draw_2d(rng, advect=True):
    d = _spd(rng, 2)
    c0 = 10 ** rng.uniform(0, 7)
    x0, y0, t0 = rng.uniform(-100, 100, 3)
    dt = 10 ** rng.uniform(0, 3)
    wind = rng.uniform(-1, 1, 2) if advect else np.zeros(2)
    xy = np.array([x0, y0]) + wind * dt + np.linalg.cholesky(2 * d * dt) @ _z(rng, 2)
    theta = np.array([d[0, 0], d[1, 1], d[0, 1], c0, x0, y0, t0])
    return np.array([xy[0], xy[1], t0 + dt]), theta, wind


def _draw_3d(rng):
    d = _spd(rng, 3)
    c0 = 10 ** rng.uniform(0, 7)
    src = rng.uniform(-100, 100, 3)
    t0 = rng.uniform(-100, 100)
    dt = 10 ** rng.uniform(0, 3)
    wind = rng.uniform(-1, 1, 3)
    xyz = src + wind * dt + np.linalg.cholesky(2 * d * dt) @ _z(rng, 3)
    theta = np.array([d[0, 0], d[1, 1], d[2, 2], d[0, 1], d[0, 2], d[1, 2], c0, *src, t0])
    return np.array([*xyz, t0 + dt]), theta, wind


def _residual_function_2d(model):
    """CasADi Function (q, theta, wind) -> (C, dC/dt, V.grad C, div(D grad C)) by AD of the model."""
    q = ca.SX.sym("q", 3)
    th = ca.SX.sym("theta", 7)
    w = ca.SX.sym("wind", 2)
    c = model.function(q, th, w)
    g = ca.gradient(c, q)
    h, _ = ca.hessian(c, q)
    dxx, dyy, dxy = th[0], th[1], th[2]
    div = dxx * h[0, 0] + 2 * dxy * h[0, 1] + dyy * h[1, 1]
    adv = w[0] * g[0] + w[1] * g[1]
    return ca.Function("residual_terms", [q, th, w], [c, g[2], adv, div])


def _residual_function_3d(model):
    q = ca.SX.sym("q", 4)
    th = ca.SX.sym("theta", 11)
    w = ca.SX.sym("wind", 3)
    c = model.function(q, th, w)
    g = ca.gradient(c, q)
    h, _ = ca.hessian(c, q)
    dxx, dyy, dzz, dxy, dxz, dyz = (th[i] for i in range(6))
    div = (dxx * h[0, 0] + dyy * h[1, 1] + dzz * h[2, 2]
           + 2 * (dxy * h[0, 1] + dxz * h[0, 2] + dyz * h[1, 2]))
    adv = w[0] * g[0] + w[1] * g[1] + w[2] * g[2]
    return ca.Function("residual_terms", [q, th, w], [c, g[3], adv, div])


def _relative_residuals(fn, draw, rng, expected):
    """Max over N_PDE points of the relative residual

    ``|dC/dt + V.grad C - div - expected(C, dt)| / (|dC/dt| + |V.grad C| + |div|)``.
    """
    worst = 0.0
    for _ in range(N_PDE):
        q, theta, wind = draw(rng)
        c, ct, adv, div = (float(v) for v in fn(q, theta, wind))
        dt = q[-1] - theta[-1]
        res = ct + adv - div - expected(c, dt)
        worst = max(worst, abs(res) / (abs(ct) + abs(adv) + abs(div)))
    return worst


@pytest.mark.parametrize("name", ["advection-diffusion-2d", "diffusion-2d"])
def test_physical_2d_solves_pde_3_5(name):
    """Oracle: the PDE (3.5) itself. With the physical normalisation the AD residual
    dC/dt + V.grad C - div(D grad C) vanishes (relative to its terms, <= 1e-9) at 100 random points
    (V = 0 for diffusion-2d, which ignores the wind: the residual is taken with V = 0 there).
    """
    model = plume_model(name, normalisation="physical")
    fn = _residual_function_2d(model)
    rng = np.random.default_rng(3)
    advect = name != "diffusion-2d"
    worst = _relative_residuals(fn, lambda r: _draw_2d(r, advect), rng, lambda c, dt: 0.0)
    assert worst <= 1e-9, f"relative PDE residual {worst:.3g}"


def test_thesis_2d_residual_is_minus_c_over_2dt():
    """Oracle: analytic. (3.7) with the thesis's prefactor sqrt((4 pi)^3 dt^3 det D) is the physical
    solution times 1 / sqrt(4 pi dt), so its residual in (3.5) is exactly d/dt(1/sqrt(dt)) *
    sqrt(dt) * C = -C / (2 (t - t0)) (docs/thesis-notes.md): checked at 100 random points to 1e-9
    relative, and shown to be far from zero (it is the whole discrepancy, on record).
    """
    model = plume_model("advection-diffusion-2d", normalisation="thesis")
    fn = _residual_function_2d(model)
    worst = _relative_residuals(fn, _draw_2d, np.random.default_rng(4), lambda c, dt: -c / (2 * dt))
    assert worst <= 1e-9, f"relative deviation from -C/(2 dt): {worst:.3g}"
    # and the residual is not zero: it is the whole -C/(2 dt)
    q, theta, wind = _draw_2d(np.random.default_rng(5))
    c, ct, adv, div = (float(v) for v in fn(q, theta, wind))
    assert abs(ct + adv - div) > 1e-3 * (abs(ct) + abs(adv) + abs(div))


def _grid_integral_2d(model, theta, wind, t, *, n_sigma=10.0, per_sigma=2.0):
    """Uniform-grid (trapezoid) sum of C over the plane around the advected source.

    For a Gaussian the uniform-grid sum converges spectrally: spacing sigma_min / 2 gives a
    relative error ~ exp(-8 pi^2) and +-10 sigma_max truncates ~ exp(-50).
    """
    d = np.array([[theta[0], theta[2]], [theta[2], theta[1]]])
    dt = t - theta[6]
    lam = np.linalg.eigvalsh(d)
    s_min, s_max = np.sqrt(2 * lam[0] * dt), np.sqrt(2 * lam[-1] * dt)
    centre = theta[4:6] + np.asarray(wind) * dt
    h = s_min / per_sigma
    n = int(np.ceil(n_sigma * s_max / h))
    ax = np.arange(-n, n + 1) * h
    gx, gy = np.meshgrid(centre[0] + ax, centre[1] + ax, indexing="ij")
    q = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, t)])
    return float(model.value(q, theta, wind).sum() * h * h)


@pytest.mark.parametrize("normalisation", ["physical", "thesis"])
def test_2d_plane_integral(normalisation):
    """Oracle: analytic mass. The physical response integrates to C0 over the plane; the thesis's to
    C0 / sqrt(4 pi (t - t0)) (its prefactor carries an extra sqrt(4 pi dt)). Fine-grid sums at 5
    random plumes, relative 1e-10; one case also by adaptive cubature (scipy.integrate.cubature,
    Genz-Malik, vectorised), relative 1e-9.
    """
    model = plume_model("advection-diffusion-2d", normalisation=normalisation)
    rng = np.random.default_rng(6)
    for _ in range(5):
        q, theta, wind = _draw_2d(rng)
        t = q[2]
        dt = t - theta[6]
        mass = theta[3] if normalisation == "physical" else theta[3] / math.sqrt(4 * math.pi * dt)
        total = _grid_integral_2d(model, theta, wind, t)
        assert abs(total / mass - 1) <= 1e-10, (total, mass)
    # second method: adaptive quadrature (scaled so the integrand is O(1))
    theta = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
    wind = np.array([0.2, -0.1])
    t = 530.0
    dt = t - theta[6]
    mass = theta[3] if normalisation == "physical" else theta[3] / math.sqrt(4 * math.pi * dt)
    cx, cy = theta[4:6] + wind * dt
    span = 12 * math.sqrt(2 * 0.08 * dt)

    def f(xy):
        return model.value(np.column_stack([xy, np.full(len(xy), t)]), theta, wind) / mass

    # requested rtol 1e-10 (the cubature's own error estimate, measured 6e-12, stays below it);
    # +-12 sigma_max truncates exp(-72); asserted at 10x the requested tolerance
    res = integrate.cubature(f, [cx - span, cy - span], [cx + span, cy + span], rtol=1e-10,
                             atol=1e-12)
    assert res.status == "converged"
    assert abs(res.estimate - 1) <= 1e-9


def test_3d_solves_pde_and_integrates_to_c0():
    """Oracle: the 3-D equation (3.5) and the analytic mass. The AD residual of (3.6) vanishes
    (relative 1e-9, 100 random points) and the uniform-grid sum over space is C0 (relative 1e-9,
    3 random plumes, spacing sigma_min / 1.5: spectral error ~ exp(-2 pi^2 1.5^2) ~ 1e-19).
    """
    model = plume_model("advection-diffusion-3d")
    fn = _residual_function_3d(model)
    worst = _relative_residuals(fn, _draw_3d, np.random.default_rng(8), lambda c, dt: 0.0)
    assert worst <= 1e-9, f"relative PDE residual {worst:.3g}"
    rng = np.random.default_rng(9)
    for _ in range(3):
        q, theta, wind = _draw_3d(rng)
        t = q[3]
        dt = t - theta[10]
        d = np.array([[theta[0], theta[3], theta[4]], [theta[3], theta[1], theta[5]],
                      [theta[4], theta[5], theta[2]]])
        lam = np.linalg.eigvalsh(d)
        s_min, s_max = np.sqrt(2 * lam[0] * dt), np.sqrt(2 * lam[-1] * dt)
        h = s_min / 1.5
        n = int(np.ceil(9 * s_max / h))
        ax = np.arange(-n, n + 1) * h
        centre = theta[7:10] + wind * dt
        gx, gy, gz = np.meshgrid(*(centre[i] + ax for i in range(3)), indexing="ij")
        pts = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel(), np.full(gx.size, t)])
        total = model.value(pts, theta, wind).sum() * h**3
        assert abs(total / theta[6] - 1) <= 1e-9, (total, theta[6])


# ------------------------------------------------------------------ continuous source (6.7)

def _radial_terms(model):
    """(q, theta) -> (C, dC/dt, f'(d), f''(d), d) of a model C = f(d, t) with
    d = sqrt(rho^2 + rc^2), rho = |chi - chi'|, recovered from the model's AD gradient and Hessian:
    grad C = f' rho_vec / d and rho^T H rho / rho^2 = f'' rho^2 / d^2 + f' (1/d - rho^2/d^3).
    """
    rc = float(model.options["core_radius"])
    q = ca.SX.sym("q", 3)
    th = ca.SX.sym("theta", 5)
    c = model.function(q, th, ca.DM.zeros(2))
    g = ca.gradient(c, q)
    h, _ = ca.hessian(c, q)
    rho = ca.vertcat(q[0] - th[2], q[1] - th[3])
    rho2 = ca.sumsqr(rho)
    d = ca.sqrt(rho2 + rc**2)
    fp = ca.dot(g[:2], rho) * d / rho2
    rhr = ca.mtimes([rho.T, h[:2, :2], rho]) / rho2
    fpp = (rhr - fp * (1 / d - rho2 / d**3)) * d**2 / rho2
    return ca.Function("radial", [q, th], [c, g[2], fp, fpp, d])


def _draw_continuous(rng, rc, eta_max=2.0):
    k = 10 ** rng.uniform(-2, 0)
    q0 = 10 ** rng.uniform(-2, 3)
    x0, y0, t0 = rng.uniform(-100, 100, 3)
    dt = 10 ** rng.uniform(1, 3)
    rho_max = np.sqrt(max((2 * eta_max) ** 2 * k * dt - rc**2, 0.0))
    rho = rho_max * np.sqrt(rng.uniform(0.01, 1))
    ang = rng.uniform(0, 2 * np.pi)
    q = np.array([x0 + rho * np.cos(ang), y0 + rho * np.sin(ang), t0 + dt])
    return q, np.array([k, q0, x0, y0, t0])


@pytest.mark.parametrize("form,radial_dim", [("point-3d", 3), ("line-2d", 2)])
def test_continuous_consistent_forms_solve_diffusion(form, radial_dim):
    """Oracle: the diffusion equation and the source strength (Carslaw & Jaeger 10.4).

    point-3d is a function of the 3-D distance d: it must satisfy dC/dt = K (f'' + 2 f'/d) (the 3-D
    Laplacian of a radial function); line-2d, of the distance to a line: dC/dt = K (f'' + f'/d).
    f', f'' come from the model's AD gradient and Hessian (identities in _radial_terms), so this
    holds for the default core radius too (the core only moves the plane off the source).
    Relative residual <= 1e-8 at 100 random points. Source strength: the exact flux identities
    -4 pi d^2 K f' = q0 [erfc(eta) + 2 eta exp(-eta^2) / sqrt(pi)] (point) and
    -2 pi d K f' = q0 exp(-d^2 / (4 K dt)) (line), eta = d / (2 sqrt(K dt)), which tend to q0 at
    the source: relative 1e-10.
    """
    model = plume_model("continuous-source", form=form)
    fn = _radial_terms(model)
    rng = np.random.default_rng(12)
    worst = worst_flux = 0.0
    for _ in range(N_PDE):
        q, theta = _draw_continuous(rng, model.options["core_radius"])
        k, q0 = theta[0], theta[1]
        dt = q[2] - theta[4]
        c, ct, fp, fpp, d = (float(v) for v in fn(q, theta))
        lap = fpp + (radial_dim - 1) * fp / d
        worst = max(worst, abs(ct - k * lap) / (abs(ct) + k * (abs(fpp) + abs(fp) / d)))
        eta = d / (2 * math.sqrt(k * dt))
        if form == "point-3d":
            flux = -4 * math.pi * d**2 * k * fp
            exact = q0 * (special.erfc(eta) + 2 * eta * math.exp(-eta**2) / math.sqrt(math.pi))
        else:
            flux = -2 * math.pi * d * k * fp
            exact = q0 * math.exp(-eta**2)
        worst_flux = max(worst_flux, abs(flux / exact - 1))
    assert worst <= 1e-8, f"relative diffusion residual {worst:.3g}"
    assert worst_flux <= 1e-10, f"flux identity {worst_flux:.3g}"


def test_line_2d_solves_planar_equation_when_core_vanishes():
    """Oracle: the 2-D diffusion equation dC/dt = K (C_xx + C_yy) in the plane itself, by AD of the
    model. With a 1e-6 m core radius and points >= 0.1 m from the source the core's effect is
    O(rc^2 / rho^2) <= 1e-10; relative residual <= 1e-8 at 100 random points.
    """
    model = plume_model("continuous-source", form="line-2d", core_radius=1e-6)
    q = ca.SX.sym("q", 3)
    th = ca.SX.sym("theta", 5)
    c = model.function(q, th, ca.DM.zeros(2))
    g = ca.gradient(c, q)
    h, _ = ca.hessian(c, q)
    fn = ca.Function("terms", [q, th], [g[2], th[0] * (h[0, 0] + h[1, 1]),
                                         th[0] * (ca.fabs(h[0, 0]) + ca.fabs(h[1, 1]))])
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(N_PDE):
        qq, theta = _draw_continuous(rng, 0.0)
        rho = np.hypot(*(qq[:2] - theta[2:4]))
        if rho < 0.1:
            qq[:2] = theta[2:4] + (qq[:2] - theta[2:4]) * (0.1 / max(rho, 1e-12))
        ct, lap, scale = (float(v) for v in fn(qq, theta))
        worst = max(worst, abs(ct - lap) / (abs(ct) + scale))
    assert worst <= 1e-8, f"relative residual {worst:.3g}"


def test_point_3d_tends_to_the_steady_point_source():
    """Oracle: analytic steady state. As t - t0 -> inf the 3-D point source tends to
    q0 / (4 pi K d) (erfc(eta) -> 1; the deviation is 2 eta / sqrt(pi) + O(eta^3)).
    """
    model = plume_model("continuous-source", form="point-3d")
    theta = np.array([0.1, 2.0, 10.0, -5.0, 0.0])
    rc = model.options["core_radius"]
    for rho, dt in [(3.0, 1e6), (10.0, 1e8), (0.0, 1e4)]:
        d = math.hypot(rho, rc)
        c = model.value(np.array([[10.0 + rho, -5.0, dt]]), theta)[0]
        steady = theta[1] / (4 * math.pi * theta[0] * d)
        eta = d / (2 * math.sqrt(theta[0] * dt))
        assert abs(c / steady - (1 - 2 * eta / math.sqrt(math.pi))) <= eta**2


def _as_written(form, q, theta, rc):
    """(6.7) and its consistent forms written out with scipy.special (docs/thesis-notes.md)."""
    k, q0, x0, y0, t0 = theta
    dt = q[:, 2] - t0
    d = np.sqrt((q[:, 0] - x0) ** 2 + (q[:, 1] - y0) ** 2 + rc**2)
    if form == "thesis":
        return q0 * dt / (2 * math.pi * k * d) * special.erfc(d / (2 * np.sqrt(k * dt)))
    if form == "point-3d":
        return q0 / (4 * math.pi * k * d) * special.erfc(d / (2 * np.sqrt(k * dt)))
    return q0 / (4 * math.pi * k) * special.exp1(d**2 / (4 * k * dt))


@pytest.mark.parametrize("form", ["thesis", "point-3d", "line-2d"])
def test_continuous_forms_match_their_formulas(form):
    """Oracle: the formulas as written (thesis (6.7) as printed; C&J 10.4 for the others),
    evaluated with scipy.special, at 200 points reaching the far field (eta up to 6, where
    1 - erf would have lost all accuracy): relative 1e-13. Also: the thesis's form is exactly
    2 (t - t0) times the point-3d form, so it solves no diffusion equation (its 3-D residual is
    C / (t - t0)).
    """
    model = plume_model("continuous-source", form=form)
    rc = model.options["core_radius"]
    rng = np.random.default_rng(14)
    worst = 0.0
    for _ in range(200):
        q, theta = _draw_continuous(rng, rc, eta_max=6.0)
        c = model.value(q[None, :], theta)[0]
        ref = _as_written(form, q[None, :], theta, rc)[0]
        worst = max(worst, abs(c / ref - 1))
    assert worst <= 1e-13, f"{form}: relative {worst:.3g}"
    if form == "thesis":
        point = plume_model("continuous-source", form="point-3d")
        fn = _radial_terms(model)
        for _ in range(20):
            q, theta = _draw_continuous(rng, rc)
            dt = q[2] - theta[4]
            c = model.value(q[None, :], theta)[0]
            assert abs(c / (2 * dt * point.value(q[None, :], theta)[0]) - 1) <= 1e-13
            c, ct, fp, fpp, d = (float(v) for v in fn(q, theta))
            res = ct - theta[0] * (fpp + 2 * fp / d)
            assert abs(res / (c / dt) - 1) <= 1e-8


def test_special_functions_match_scipy():
    """Oracle: scipy.special.erfc / exp1 and their analytic derivatives -2 exp(-z^2)/sqrt(pi),
    -exp(-x)/x. erfc on [-5, 26] (relative 1e-14: 1 - erf alone would be off by 1e-4 at 5 and
    wholly wrong beyond 6), E1 on [1e-10, 700] (relative 5e-15; the series' cancellation just
    below its switch to the continued fraction at x = 2 costs ~2e-15).
    """
    z = ca.SX.sym("z")
    fe = ca.Function("erfc", [z], [erfc(z), ca.gradient(erfc(z), z)])
    fx = ca.Function("exp1", [z], [exp1(z), ca.gradient(exp1(z), z)])
    zs = np.linspace(-5, 26, 3001)
    v, dv = (np.asarray(a).ravel() for a in fe(zs[None, :]))
    assert np.max(np.abs(v / special.erfc(zs) - 1)) <= 1e-14
    d_ref = -2 / math.sqrt(math.pi) * np.exp(-zs**2)
    assert np.max(np.abs(dv / d_ref - 1)) <= 1e-13
    xs = np.concatenate([np.geomspace(1e-10, 1, 500), np.linspace(1, 700, 3000)])
    v, dv = (np.asarray(a).ravel() for a in fx(xs[None, :]))
    assert np.max(np.abs(v / special.exp1(xs) - 1)) <= 5e-15
    assert np.max(np.abs(dv / (-np.exp(-xs) / xs) - 1)) <= 5e-15
