"""Continuous-source isotropic diffusion models, eq. (6.7) and its dimensionally consistent forms.

Parameters ``(K, q0, x0, y0, t0)`` (m^2/s, source rate, m, m, s); forms (Carslaw & Jaeger 10.4):
``"thesis"`` ``q0 (t - t0) / (2 pi K d) erfc(d / (2 sqrt(K (t - t0))))`` as printed (not
dimensionally consistent), ``"point-3d"`` ``q0 / (4 pi K d) erfc(...)`` and ``"line-2d"``
``q0 / (4 pi K) E1(d^2 / (4 K (t - t0)))``. ``d = sqrt(|chi - chi'|^2 + r_c^2)``: the core
radius ``r_c`` keeps values and sensitivities finite at the source. See ``docs/models.md``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError
from optsample.models.base import PlumeModel, build_model, did_you_mean
from optsample.models.impulse import DT_MIN
from optsample.models.special import erfc, exp1

__all__ = ["CONTINUOUS_FORMS", "PARAMS_CONTINUOUS", "continuous_source"]

CONTINUOUS_FORMS = ("thesis", "point-3d", "line-2d")
PARAMS_CONTINUOUS = ("K", "q0", "x0", "y0", "t0")


def _check(theta: np.ndarray, names) -> str | None:
    k = float(theta[names.index("K")])
    if k > 0:
        return None
    return f"diffusivity K must be > 0, got {k:g}"


def _body(form: str, core_radius: float):
    def body(q, theta, wind):
        x, y, t = q[0], q[1], q[2]
        k, q0, x0, y0, t0 = (theta[i] for i in range(5))
        released = (t - t0) > DT_MIN
        dt = ca.if_else(released, t - t0, 1.0)
        d = ca.sqrt((x - x0) ** 2 + (y - y0) ** 2 + core_radius**2)
        if form == "thesis":
            c = q0 * dt / (2 * math.pi * k * d) * erfc(d / (2 * ca.sqrt(k * dt)))
        elif form == "point-3d":
            c = q0 / (4 * math.pi * k * d) * erfc(d / (2 * ca.sqrt(k * dt)))
        else:
            c = q0 / (4 * math.pi * k) * exp1(d**2 / (4 * k * dt))
        return ca.if_else(released, c, 0)

    return body


def continuous_source(form: str = "line-2d", core_radius: float = 0.5) -> PlumeModel:
    """A continuous point release from ``t0`` on, isotropic diffusivity ``K``: eq. (6.7).

    Parameters
    ----------
    form : {"thesis", "point-3d", "line-2d"}
        Which form (module docstring); ``"thesis"`` reproduces (6.7) as printed.
    core_radius : float
        Regularising radius ``r_c`` in m, > 0.
    """
    if form not in CONTINUOUS_FORMS:
        raise ConfigError(f"form must be one of {list(CONTINUOUS_FORMS)}, got {form!r}"
                          f"{did_you_mean(form, CONTINUOUS_FORMS)}")
    core_radius = positive("core_radius", core_radius)
    return build_model(
        name="continuous-source", param_names=PARAMS_CONTINUOUS, q_names=("x", "y", "t"),
        wind_names=("Vx", "Vy"), expression=_body(form, core_radius),
        equation="(6.7)" if form == "thesis" else f"(6.7), consistent {form} form",
        typical_scale=(0.1, 1.0, 10.0, 10.0, 10.0),
        options={"form": form, "core_radius": core_radius}, check=_check,
        description=f"continuous-source isotropic diffusion, {form} form")
