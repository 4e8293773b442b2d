"""The thesis Appendix's hand-derived sensitivities of (3.7), in plain numpy: an independent test oracle.

The Appendix ("Sensitivity Coefficients", eqs. (1)-(7)) differentiates the 2-D impulse response by
hand. Three of its formulas carry typesetting errors (docs/thesis-notes.md, checked here by re-deriving
each one); :func:`appendix_sensitivities` implements them corrected, and, with ``as_printed=True``,
exactly as printed, so that a test can show each correction is needed:

* (3), ``dC/dDyy``: the first term's numerator carries a stray ``(t - t0)^3``; the correct term is
  ``-Dxx C0 / (2 sqrt((4 pi)^3 dt^3 det^3))``, the mirror image of (2).
* (4), ``dC/dDxy``: the second term reads ``C0* d/dDyy(*)``; it must be ``C0* d/dDxy(*)`` (the
  function defined just below it).
* (7), ``d(*)/d(dt)``: the first term must be ``+ r^T M r / (4 dt^2 det D)``, since
  ``d/d(dt) (-1/(4 dt)) = +1/(4 dt^2)``; the thesis prints a minus.

Notation (the Appendix's): ``dt = t - t0``, ``det = Dxx Dyy - Dxy^2``, ``M = [[Dyy, -Dxy],
[-Dxy, Dxx]]`` (so ``D^-1 = M / det``), ``r = chi - chi0 - V dt``,
``* = -r^T M r / (4 det dt)`` and ``C0* = C0 / N`` with the normalisation ``N``. The thesis's
``N = sqrt((4 pi)^3 dt^3 det)``; ``normalisation="physical"`` uses ``N = 4 pi dt sqrt(det)`` and
changes only the prefactor's derivatives (re-derived the same way: ``dN/dDxx / N = Dyy / (2 det)``
for both, ``dN/d(dt) / N = 3 / (2 dt)`` for the thesis's and ``1 / dt`` for the physical one).

Nothing here imports CasADi: the point is a second implementation.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["appendix_value", "appendix_sensitivities"]


def _parts(q, theta, wind, normalisation):
    q = np.atleast_2d(np.asarray(q, dtype=float))
    dxx, dyy, dxy, c0, x0, y0, t0 = (float(v) for v in np.asarray(theta, dtype=float))
    vx, vy = (0.0, 0.0) if wind is None else (float(wind[0]), float(wind[1]))
    dt = q[:, 2] - t0
    if np.any(dt <= 0):
        raise ValueError("the Appendix's formulas hold only after the release (t > t0)")
    det = dxx * dyy - dxy**2
    rx = q[:, 0] - x0 - vx * dt
    ry = q[:, 1] - y0 - vy * dt
    rmr = dyy * rx**2 - 2 * dxy * rx * ry + dxx * ry**2          # r^T M r
    star = -rmr / (4 * det * dt)                                  # (*)
    if normalisation == "thesis":
        n_fac = np.sqrt((4 * math.pi) ** 3 * dt**3 * det)
    elif normalisation == "physical":
        n_fac = 4 * math.pi * dt * math.sqrt(det)
    else:
        raise ValueError(f"normalisation must be 'thesis' or 'physical', got {normalisation!r}")
    return dict(dxx=dxx, dyy=dyy, dxy=dxy, c0=c0, vx=vx, vy=vy, dt=dt, det=det, rx=rx, ry=ry,
                rmr=rmr, star=star, n_fac=n_fac, c0s=c0 / n_fac)


def appendix_value(q, theta, wind=None, *, normalisation="thesis"):
    """Appendix eq. (1) (= thesis eq. (3.7)): ``C0* exp(*)``, shape ``(n,)``; needs ``t > t0``.

    Parameters
    ----------
    q : (n, 3) array
        Sample points ``[x, y, t]`` (m, m, s).
    theta : (7,) array
        ``(Dxx, Dyy, Dxy, C0, x0, y0, t0)``.
    wind : (2,) array, optional
        ``(Vx, Vy)`` m/s, zero when omitted.
    normalisation : {"thesis", "physical"}
    """
    p = _parts(q, theta, wind, normalisation)
    return p["c0s"] * np.exp(p["star"])


def appendix_sensitivities(q, theta, wind=None, *, normalisation="thesis", as_printed=False):
    """The Appendix's sensitivities (2)-(7), ``(n, 7)`` columns in ``(Dxx, Dyy, Dxy, C0, x0, y0, t0)``.

    Parameters
    ----------
    q, theta, wind, normalisation
        As in :func:`appendix_value`; every sample must have ``t > t0``.
    as_printed : bool
        False (default): the formulas corrected as the module docstring explains.
        True: exactly as printed in the thesis (only with ``normalisation="thesis"``), errors
        included, to show that the corrections matter.

    Returns
    -------
    (n, 7) array
        ``dC/dtheta`` at each sample.
    """
    if as_printed and normalisation != "thesis":
        raise ValueError("as_printed=True reproduces the thesis, whose normalisation is 'thesis'")
    p = _parts(q, theta, wind, normalisation)
    dxx, dyy, dxy, c0 = p["dxx"], p["dyy"], p["dxy"], p["c0"]
    dt, det, rx, ry, rmr = p["dt"], p["det"], p["rx"], p["ry"], p["rmr"]
    vx, vy, c0s = p["vx"], p["vy"], p["c0s"]
    e = np.exp(p["star"])

    # d C0* / dD.. (first terms of (2)-(4)). The thesis's, transcribed literally:
    # -Dyy C0 / (2 sqrt((4 pi)^3 dt^3 det^3)) and so on. N is proportional to sqrt(det) in both
    # normalisations, so in general dC0*/dDxx = -C0* Dyy / (2 det) (used for "physical").
    if normalisation == "thesis":
        root3 = np.sqrt((4 * math.pi) ** 3 * dt**3 * det**3)
        pre_dxx = -dyy * c0 / (2 * root3)
        # (3) as printed carries a stray (t - t0)^3 in the numerator
        pre_dyy = -dxx * c0 * (dt**3 if as_printed else 1.0) / (2 * root3)
        pre_dxy = dxy * c0 / root3
    else:
        pre_dxx = -dyy * c0s / (2 * det)
        pre_dyy = -dxx * c0s / (2 * det)
        pre_dxy = dxy * c0s / det

    # d(*)/dD..: the quotient rule on * = -r^T M r / (4 det dt)
    s_dxx = dyy * rmr / (4 * det**2 * dt) - ry**2 / (4 * det * dt)            # M' = [[0,0],[0,1]]
    s_dyy = dxx * rmr / (4 * det**2 * dt) - rx**2 / (4 * det * dt)            # M' = [[1,0],[0,0]]
    s_dxy = -dxy * rmr / (2 * det**2 * dt) - (-2 * rx * ry) / (4 * det * dt)  # M' = [[0,-1],[-1,0]]

    d_dxx = (pre_dxx + c0s * s_dxx) * e                          # (2)
    d_dyy = (pre_dyy + c0s * s_dyy) * e                          # (3)
    d_dxy = (pre_dxy + c0s * (s_dyy if as_printed else s_dxy)) * e   # (4); printed: d/dDyy(*)
    if normalisation == "thesis":
        d_c0 = e / np.sqrt((4 * math.pi) ** 3 * dt**3 * det)     # (5)
    else:
        d_c0 = e / p["n_fac"]
    # (6): dC/dchi0 = C0* exp(*) M r / (2 det dt)
    d_x0 = c0s * e * (dyy * rx - dxy * ry) / (2 * det * dt)
    d_y0 = c0s * e * (-dxy * rx + dxx * ry) / (2 * det * dt)
    # (7): dC/dt0 = -dC/d(dt)
    if normalisation == "thesis":
        pre_dt = -3 * c0 / (2 * np.sqrt((4 * math.pi) ** 3 * dt**5 * det))
    else:
        pre_dt = -c0 / (4 * math.pi * dt**2 * math.sqrt(det))
    vmr = vx * (dyy * rx - dxy * ry) + vy * (-dxy * rx + dxx * ry)   # V^T M r
    sign = -1.0 if as_printed else 1.0
    s_dt = sign * rmr / (4 * dt**2 * det) + 2 * vmr / (4 * dt * det)
    d_t0 = -(pre_dt + c0s * s_dt) * e
    return np.column_stack([d_dxx, d_dyy, d_dxy, d_c0, d_x0, d_y0, d_t0])
