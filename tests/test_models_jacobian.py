"""Exact (AD) sensitivities of the plume models against two independent oracles.

1. Central differences of ``model.value`` at >= 200 random admissible points per model.
2. The thesis Appendix's hand-derived sensitivities (corrected, ``tests/_appendix.py``) for
   the 2-D advection-diffusion impulse response (3.7).

How the points are drawn (so that the plume is not vanishingly small there): the parameters are
drawn over wide but physical ranges (D's eigenvalues 0.01..1 m^2/s, log-uniform, condition number
<= 5, random orientation; C0 1..1e7; source +-100 m; t0 +-100 s; t - t0 1..1000 s, log-uniform;
wind +-1 m/s per component), and the sample point is put at Mahalanobis distance ``|z| <= 2.5``
from the advected source, ``x = x0 + V dt + chol(2 D dt) z``, so that ``exp(-quad / (4 dt)) =
exp(-|z|^2 / 2) >= 0.04``. For the continuous source, ``d <= 4 sqrt(K dt)`` (``erfc >= 5e-3``,
``E1 >= 4e-3``).

Step sizes per parameter: ``h_j = 1e-5 L_j`` with ``L_j`` the scale on which C varies with
``theta_j``: the smallest eigenvalue of D for every D entry (keeps D positive definite), ``C0``
itself, the plume width ``w = sqrt(2 lambda_min dt)`` for the source position (``min(d, sqrt(K
dt))`` for the continuous source, whose core varies on the scale ``d``), and for ``t0`` the lesser
of ``dt`` (spreading) and ``w / |V|`` (advection moves the plume by its width in that time).

Error measure: on the scaled Jacobian ``S_ij = J_ij L_j`` (so that columns are comparable),
``err_ij = |S_ij - S~_ij| / max(|S_ij|, 1e-3 max_k |S_ik|)``: the relative error of each entry,
floored at a thousandth of its row (entries that vanish, like dC/dx0 at the plume's centre, are
held to that floor instead).
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from _appendix import appendix_sensitivities, appendix_value

from optsample.models import plume_model

N_POINTS = 200
# h_j = FD_REL * L_j. Truncation error ~ (h/L)^2, rounding ~ eps / (h/L). A sweep over 1e-3..1e-6
# (2-D physical and 3-D models, 200 points) gave worst errors 2e-4, 2e-6, 3e-8 and 1e-7 at 1e-3,
# 1e-4, 1e-5 and 1e-6: the D columns (whose higher derivatives scale like 1/det D) need 1e-5.
FD_REL = 1e-5


def _rel_err(s_ref: np.ndarray, s_test: np.ndarray) -> np.ndarray:
    """Entrywise relative error of scaled Jacobians (rows = samples), floored per row."""
    s_ref = np.atleast_2d(s_ref)
    s_test = np.atleast_2d(s_test)
    floor = 1e-3 * np.max(np.abs(s_ref), axis=1, keepdims=True)
    return np.abs(s_test - s_ref) / np.maximum(np.abs(s_ref), floor)


def _spd(rng: np.random.Generator, dim: int) -> tuple[np.ndarray, float]:
    """Random SPD dispersion tensor: eigenvalues 0.01..1 m^2/s, condition <= 5, random axes."""
    lam_min = 10 ** rng.uniform(-2, 0)
    lam = lam_min * np.concatenate([[1.0], 10 ** rng.uniform(0, np.log10(5), dim - 1)])
    rot, _ = np.linalg.qr(rng.standard_normal((dim, dim)))
    return rot @ np.diag(lam) @ rot.T, lam_min


def _z(rng: np.random.Generator, dim: int, zmax: float = 2.5) -> np.ndarray:
    z = rng.standard_normal(dim)
    nz = np.linalg.norm(z)
    return z if nz <= zmax else z * (zmax * rng.uniform() / nz)


def _t0_scale(dt: float, width: float, wind: np.ndarray) -> float:
    """C varies with t0 on the scale dt (spreading) and width/|V| (advection), whichever is less."""
    return min(dt, width / max(float(np.linalg.norm(wind)), 1e-12))


def _impulse_2d_point(rng, advect=True):
    """(q (3,), theta (7,), wind (2,), scales L (7,)) for the 2-D impulse responses.

    ``advect=False`` for the diffusion model, which ignores the wind: the point is then placed
    around the source itself.
    """
    d, lam_min = _spd(rng, 2)
    c0 = 10 ** rng.uniform(0, 7)
    x0, y0, t0 = rng.uniform(-100, 100, 3)
    dt = 10 ** rng.uniform(0, 3)
    wind = rng.uniform(-1, 1, 2)
    r = np.linalg.cholesky(2 * d * dt) @ _z(rng, 2)
    xy = np.array([x0, y0]) + (wind * dt if advect else 0.0) + r
    theta = np.array([d[0, 0], d[1, 1], d[0, 1], c0, x0, y0, t0])
    width = np.sqrt(2 * lam_min * dt)
    t0_scale = _t0_scale(dt, width, wind) if advect else dt
    scales = np.array([lam_min] * 3 + [c0, width, width, t0_scale])
    return np.array([xy[0], xy[1], t0 + dt]), theta, wind, scales


def _impulse_3d_point(rng):
    """Same for the 3-D response (3.6): theta (Dxx, Dyy, Dzz, Dxy, Dxz, Dyz, C0, x0, y0, z0, t0)."""
    d, lam_min = _spd(rng, 3)
    c0 = 10 ** rng.uniform(0, 7)
    src = rng.uniform(-100, 100, 3)
    t0 = rng.uniform(-100, 100)
    dt = 10 ** rng.uniform(0, 3)
    wind = rng.uniform(-1, 1, 3)
    xyz = src + wind * dt + np.linalg.cholesky(2 * d * dt) @ _z(rng, 3)
    theta = np.array([d[0, 0], d[1, 1], d[2, 2], d[0, 1], d[0, 2], d[1, 2], c0, *src, t0])
    width = np.sqrt(2 * lam_min * dt)
    scales = np.array([lam_min] * 6 + [c0, width, width, width, _t0_scale(dt, width, wind)])
    return np.array([*xyz, t0 + dt]), theta, wind, scales


def _continuous_point(rng, core_radius):
    """Same for the continuous source: theta (K, q0, x0, y0, t0), d <= 4 sqrt(K dt)."""
    k = 10 ** rng.uniform(-2, 0)
    q0 = 10 ** rng.uniform(-2, 3)
    x0, y0, t0 = rng.uniform(-100, 100, 3)
    dt = 10 ** rng.uniform(1, 3)
    rho_max = np.sqrt(max(16 * k * dt - core_radius**2, 0.0))
    rho = rho_max * np.sqrt(rng.uniform())
    ang = rng.uniform(0, 2 * np.pi)
    x, y = x0 + rho * np.cos(ang), y0 + rho * np.sin(ang)
    dist = np.hypot(rho, core_radius)
    pos = min(dist, np.sqrt(k * dt))
    scales = np.array([k, q0, pos, pos, dt])
    return np.array([x, y, t0 + dt]), np.array([k, q0, x0, y0, t0]), rng.uniform(-1, 1, 2), scales


CASES = {
    "advection-diffusion-2d/thesis": (("advection-diffusion-2d", {}), _impulse_2d_point),
    "advection-diffusion-2d/physical": (
        ("advection-diffusion-2d", {"normalisation": "physical"}), _impulse_2d_point),
    "diffusion-2d/thesis": (("diffusion-2d", {}), lambda r: _impulse_2d_point(r, advect=False)),
    "diffusion-2d/physical": (("diffusion-2d", {"normalisation": "physical"}),
                              lambda r: _impulse_2d_point(r, advect=False)),
    "advection-diffusion-3d": (("advection-diffusion-3d", {}), _impulse_3d_point),
    "continuous-source/thesis": (
        ("continuous-source", {"form": "thesis"}), lambda r: _continuous_point(r, 0.5)),
    "continuous-source/point-3d": (
        ("continuous-source", {"form": "point-3d"}), lambda r: _continuous_point(r, 0.5)),
    "continuous-source/line-2d": (
        ("continuous-source", {"form": "line-2d"}), lambda r: _continuous_point(r, 0.5)),
    "continuous-source/line-2d/small-core": (
        ("continuous-source", {"form": "line-2d", "core_radius": 1e-3}),
        lambda r: _continuous_point(r, 1e-3)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_ad_jacobian_matches_central_differences(case):
    """Oracle: central differences of model.value, h_j = 1e-5 L_j, at 200 random admissible points.

    Target: relative error <= 1e-6 in the measure of the module docstring. Also checks
    that every drawn point is admissible and gives a finite, positive value.
    """
    (name, options), draw = CASES[case]
    model = plume_model(name, **options)
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    worst = 0.0
    for _ in range(N_POINTS):
        q, theta, wind, scales = draw(rng)
        assert model.is_admissible(theta)
        c, jac = model.value_and_jacobian(q[None, :], theta, wind)
        assert np.isfinite(c).all() and c[0] > 0
        fd = np.empty(model.n_params)
        for j in range(model.n_params):
            h = FD_REL * scales[j]
            tp, tm = theta.copy(), theta.copy()
            tp[j] += h
            tm[j] -= h
            fd[j] = (model.value(q[None, :], tp, wind)[0] - model.value(q[None, :], tm, wind)[0]) / (2 * h)
        worst = max(worst, float(_rel_err(jac[0] * scales, fd * scales).max()))
    assert worst <= 1e-6, f"{case}: worst relative error {worst:.3g}"


def _appendix_points(rng, n):
    qs, thetas, winds = [], [], []
    for _ in range(n):
        q, theta, wind, _ = _impulse_2d_point(rng)
        qs.append(q)
        thetas.append(theta)
        winds.append(wind)
    return qs, thetas, winds


@pytest.mark.parametrize("normalisation", ["thesis", "physical"])
def test_ad_matches_corrected_appendix_sensitivities(normalisation):
    """Oracle: the Appendix's hand-derived sensitivities (2)-(7), corrected as docs/thesis-notes.md says
    (tests/_appendix.py, plain numpy), at 200 random points; value against Appendix (1).

    Target: relative error <= 1e-10 (entrywise, floored at 1e-3 of the scaled row). The
    thesis's normalisation is the Appendix's own; the physical one changes only the prefactor's
    derivatives (re-derived in appendix.py).
    """
    model = plume_model("advection-diffusion-2d", normalisation=normalisation)
    rng = np.random.default_rng(7)
    worst_j = worst_c = 0.0
    for q, theta, wind in zip(*_appendix_points(rng, N_POINTS)):
        lam_min = np.linalg.eigvalsh(np.array([[theta[0], theta[2]], [theta[2], theta[1]]]))[0]
        width = np.sqrt(2 * lam_min * (q[2] - theta[6]))
        scales = np.array([lam_min] * 3 + [theta[3], width, width,
                                           _t0_scale(q[2] - theta[6], width, wind)])
        c, jac = model.value_and_jacobian(q[None, :], theta, wind)
        ref = appendix_sensitivities(q[None, :], theta, wind, normalisation=normalisation)
        worst_j = max(worst_j, float(_rel_err(ref * scales, jac * scales).max()))
        c_ref = appendix_value(q[None, :], theta, wind, normalisation=normalisation)
        worst_c = max(worst_c, float(abs(c[0] / c_ref[0] - 1)))
    assert worst_j <= 1e-10, f"worst relative error {worst_j:.3g}"
    assert worst_c <= 1e-10, f"value: worst relative error {worst_c:.3g}"


def test_appendix_as_printed_is_wrong_exactly_where_the_notes_say():
    """Oracle: AD. The Appendix as printed disagrees with AD in dC/dDyy (3), dC/dDxy (4) and
    dC/dt0 (7), and only there (the other columns agree to 1e-10): each correction is needed, and
    none is invented.
    """
    model = plume_model("advection-diffusion-2d")
    rng = np.random.default_rng(11)
    bad = np.zeros(7, dtype=bool)
    for q, theta, wind in zip(*_appendix_points(rng, 20)):
        jac = model.jacobian(q[None, :], theta, wind)
        printed = appendix_sensitivities(q[None, :], theta, wind, as_printed=True)
        rel = np.abs(printed - jac)[0] / np.abs(jac)[0]
        bad |= rel > 1e-6
        good = [0, 3, 4, 5]
        assert np.all(rel[good] <= 1e-10)
    assert bad.tolist() == [False, True, True, False, False, False, True]
