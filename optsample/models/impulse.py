"""Impulse responses of the averaged advection–diffusion equation (3.3): eqs. (3.6) and (3.7).

2-D normalisations (docs/thesis-notes.md, note on (3.7)): ``"thesis"`` (default, what Table 7.1's
``C0 = 5.0e6`` needs) ``C0 / sqrt((4 pi)^3 (t - t0)^3 det D)``, which does not solve (3.5), and
``"physical"`` ``C0 / (4 pi (t - t0) sqrt(det D))``, the 2-D Green's function. Before the release
(``t - t0 <= DT_MIN``) the concentration and its Jacobian are exactly zero.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.models.base import PlumeModel, build_model, did_you_mean

__all__ = [
    "DT_MIN",
    "PARAMS_2D",
    "PARAMS_3D",
    "NORMALISATIONS",
    "advection_diffusion_2d",
    "advection_diffusion_3d",
    "diffusion_2d",
]

#: Samples closer than this to the release time (s) count as "not released yet".
DT_MIN = 1e-6
PARAMS_2D = ("Dxx", "Dyy", "Dxy", "C0", "x0", "y0", "t0")
PARAMS_3D = ("Dxx", "Dyy", "Dzz", "Dxy", "Dxz", "Dyz", "C0", "x0", "y0", "z0", "t0")
NORMALISATIONS = ("thesis", "physical")
_LOG_4PI = math.log(4 * math.pi)


def _released(dt):
    """(released flag, a safe dt equal to dt where released and 1 elsewhere)."""
    released = dt > DT_MIN
    return released, ca.if_else(released, dt, 1.0)


def _check_2d(theta: np.ndarray, names) -> str | None:
    dxx, dyy, dxy = (float(theta[names.index(k)]) for k in ("Dxx", "Dyy", "Dxy"))
    det = dxx * dyy - dxy**2
    if dxx > 0 and dyy > 0 and det > 0:
        return None
    return (f"dispersion tensor D must be positive definite (Dxx > 0, Dxx*Dyy - Dxy^2 > 0), got "
            f"Dxx={dxx:g}, Dyy={dyy:g}, Dxy={dxy:g} (det D = {det:g})")


def _check_3d(theta: np.ndarray, names) -> str | None:
    d = {k: float(theta[names.index(k)]) for k in ("Dxx", "Dyy", "Dzz", "Dxy", "Dxz", "Dyz")}
    mat = np.array([[d["Dxx"], d["Dxy"], d["Dxz"]],
                    [d["Dxy"], d["Dyy"], d["Dyz"]],
                    [d["Dxz"], d["Dyz"], d["Dzz"]]])
    minors = [np.linalg.det(mat[:k, :k]) for k in (1, 2, 3)]
    if all(m > 0 for m in minors):
        return None
    vals = ", ".join(f"{k}={v:g}" for k, v in d.items())
    return (f"dispersion tensor D must be positive definite (leading minors > 0), got {vals} "
            f"(minors {', '.join(f'{m:g}' for m in minors)})")


def _impulse_2d_body(normalisation: str, use_wind: bool):
    def body(q, theta, wind):
        x, y, t = q[0], q[1], q[2]
        dxx, dyy, dxy, c0, x0, y0, t0 = (theta[i] for i in range(7))
        released, dt = _released(t - t0)
        vx, vy = (wind[0], wind[1]) if use_wind else (0, 0)
        rx = x - x0 - vx * dt
        ry = y - y0 - vy * dt
        det = dxx * dyy - dxy**2
        quad = (dyy * rx**2 - 2 * dxy * rx * ry + dxx * ry**2) / det  # r^T D^-1 r
        if normalisation == "thesis":
            log_norm = 0.5 * (3 * _LOG_4PI + 3 * ca.log(dt) + ca.log(det))
        else:
            log_norm = _LOG_4PI + ca.log(dt) + 0.5 * ca.log(det)
        return ca.if_else(released, c0 * ca.exp(-log_norm - quad / (4 * dt)), 0)

    return body


_SCALE_2D = (0.1, 0.1, 0.1, 1.0, 10.0, 10.0, 10.0)


def _model_2d(name: str, normalisation: str, use_wind: bool, equation: str,
              description: str) -> PlumeModel:
    if normalisation not in NORMALISATIONS:
        raise ConfigError(f"normalisation must be one of {list(NORMALISATIONS)}, "
                          f"got {normalisation!r}{did_you_mean(normalisation, NORMALISATIONS)}")
    return build_model(
        name=name, param_names=PARAMS_2D, q_names=("x", "y", "t"), wind_names=("Vx", "Vy"),
        expression=_impulse_2d_body(normalisation, use_wind), equation=equation,
        typical_scale=_SCALE_2D, options={"normalisation": normalisation}, check=_check_2d,
        description=f"{description}, {normalisation} normalisation")


def advection_diffusion_2d(normalisation: str = "thesis") -> PlumeModel:
    """The 2-D advection–diffusion impulse response, eq. (3.7).

    ``C(x, y, t) = C0 / N(t - t0, det D) * exp(-r^T D^-1 r / (4 (t - t0)))`` with
    ``r = chi - chi0 - V (t - t0)``, parameters ``theta = (Dxx, Dyy, Dxy, C0, x0, y0, t0)`` in
    m^2/s, m^2/s, m^2/s, kg/m^3 (thesis's units), m, m, s (eq. (3.9)), sample points
    ``q = (x, y, t)`` (eq. (3.10)), known wind ``(Vx, Vy)`` in m/s, ``N`` the module's normalisation.
    """
    return _model_2d("advection-diffusion-2d", normalisation, True, "(3.7)",
                     "2-D advection-diffusion impulse response")


def diffusion_2d(normalisation: str = "thesis") -> PlumeModel:
    """The 2-D diffusion impulse response: eq. (3.7) with ``V = 0`` (Section 6.2).

    Same parameters as :func:`advection_diffusion_2d`; the wind input is accepted and ignored, so
    every model has the same call signature.
    """
    return _model_2d("diffusion-2d", normalisation, False, "(3.7) with V = 0",
                     "2-D diffusion impulse response (no wind)")


def _impulse_3d_body(q, theta, wind):
    x, y, z, t = q[0], q[1], q[2], q[3]
    dxx, dyy, dzz, dxy, dxz, dyz, c0, x0, y0, z0, t0 = (theta[i] for i in range(11))
    released, dt = _released(t - t0)
    r = ca.vertcat(x - x0 - wind[0] * dt, y - y0 - wind[1] * dt, z - z0 - wind[2] * dt)
    # adjugate of the symmetric D; D^-1 = adj(D) / det(D), written out (3 x 3, no cofactor loops)
    a11 = dyy * dzz - dyz**2
    a22 = dxx * dzz - dxz**2
    a33 = dxx * dyy - dxy**2
    a12 = dxz * dyz - dxy * dzz
    a13 = dxy * dyz - dxz * dyy
    a23 = dxy * dxz - dxx * dyz
    det = dxx * a11 + dxy * a12 + dxz * a13
    quad = (a11 * r[0]**2 + a22 * r[1]**2 + a33 * r[2]**2
            + 2 * (a12 * r[0] * r[1] + a13 * r[0] * r[2] + a23 * r[1] * r[2])) / det
    log_norm = 0.5 * (3 * _LOG_4PI + 3 * ca.log(dt) + ca.log(det))
    return ca.if_else(released, c0 * ca.exp(-log_norm - quad / (4 * dt)), 0)


def advection_diffusion_3d() -> PlumeModel:
    """The 3-D advection–diffusion impulse response, eq. (3.6).

    Parameters ``(Dxx, Dyy, Dzz, Dxy, Dxz, Dyz, C0, x0, y0, z0, t0)``, sample points
    ``(x, y, z, t)``, wind ``(Vx, Vy, Vz)``. In 3-D the thesis's prefactor is the physical one.
    """
    return build_model(
        name="advection-diffusion-3d", param_names=PARAMS_3D, q_names=("x", "y", "z", "t"),
        wind_names=("Vx", "Vy", "Vz"), expression=_impulse_3d_body, equation="(3.6)",
        typical_scale=(0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 1.0, 10.0, 10.0, 10.0, 10.0),
        check=_check_3d, description="3-D advection-diffusion impulse response")
