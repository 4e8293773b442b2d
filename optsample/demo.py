"""The built-in fit demo (``optsample demo``): Table 7.1's plume, noisy samples, a fit, the CRLB.

The truth is :class:`optsample.world.analytic.ImpulsePlumeField` (an independent numpy (3.7),
thesis normalisation); Table 7.1's prior source is ~110 m off, so a coarse global search over
``(x0, y0, t0)`` precedes the Gauss–Newton fit.
"""

from __future__ import annotations

import time

import numpy as np

from optsample.estimation import Estimator, global_start
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

__all__ = ["DEMO_TRUTH", "DEMO_PRIOR", "DEMO_NOISE_STD", "demo_design", "fit_demo"]

#: Table 7.1, true values (Dxx, Dyy, Dxy, C0, x0, y0, t0).
DEMO_TRUTH = (0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0)
#: Table 7.1, a-priori values.
DEMO_PRIOR = (0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0)
#: Measurement noise (concentration units); the thesis does not give one. 1.0 is about 2% of the
#: plume's peak a thousand seconds after the release (about 51 there).
DEMO_NOISE_STD = 1.0


def demo_design() -> np.ndarray:
    """The fixed design: a 5 x 5 sensor grid (8 m spacing) centred 6 m off the source, sampled
    every 50 s from 100 s to 1000 s; ``(475, 3)`` rows ``[x, y, t]`` (m, m, s)."""
    g = 86.0 + 8.0 * np.arange(-2, 3)
    X, Y = np.meshgrid(g, g - 12.0, indexing="ij")
    times = np.arange(100.0, 1000.0 + 1e-9, 50.0)
    xy = np.column_stack([X.ravel(), Y.ravel()])
    return np.vstack([np.column_stack([xy, np.full(len(xy), t)]) for t in times])


def fit_demo(seed: int = 0) -> str:
    """Simulate, fit and tabulate: estimate, truth and Cramér–Rao std side by side.

    Parameters
    ----------
    seed : int
        Seed of the measurement noise (``numpy.random.default_rng(seed)``).

    Returns
    -------
    str
        A plain-text table, one row per parameter of (3.9), and a few lines of context.
    """
    t_start = time.perf_counter()
    rng = np.random.default_rng(seed)
    model = plume_model("advection-diffusion-2d", normalisation="thesis")
    truth = np.asarray(DEMO_TRUTH)
    prior = np.asarray(DEMO_PRIOR)
    field = ImpulsePlumeField(*DEMO_TRUTH, normalisation="thesis")
    q = demo_design()
    y = field.concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, DEMO_NOISE_STD, len(q))
    start = global_start(model, q, y, theta_ref=prior, noise_std=DEMO_NOISE_STD,
                         x_range=(0.0, 160.0), y_range=(0.0, 160.0), t0_range=(0.0, 100.0))
    est = Estimator(model, noise_std=DEMO_NOISE_STD, method="gauss-newton").fit(q, y, start)
    elapsed = time.perf_counter() - t_start
    lines = [
        "optsample fit demo: Table 7.1 plume, eq. (3.7) with the thesis's normalisation",
        f"{len(q)} samples (5 x 5 grid, 8 m apart, every 50 s from 100 s to 1000 s), "
        f"noise std {DEMO_NOISE_STD:g}, seed {seed}",
        "start: Table 7.1 a-priori values, then a global search over (x0, y0, t0) and a "
        "Gauss-Newton fit",
        "",
        f"{'param':<6s}{'truth':>13s}{'a priori':>13s}{'estimate':>13s}{'CRLB std':>12s}"
        f"{'err/std':>9s}",
    ]
    for k, name in enumerate(model.param_names):
        err = (est.theta[k] - truth[k]) / est.std[k] if est.std[k] > 0 else float("nan")
        lines.append(f"{name:<6s}{truth[k]:>13.6g}{prior[k]:>13.6g}{est.theta[k]:>13.6g}"
                     f"{est.std[k]:>12.3g}{err:>9.2f}")
    lines += [
        "",
        f"fit: success={est.success} ({est.message}), {est.n_iter} iterations, "
        f"cost {est.cost:.4g} (expected about n/2 = {len(q) / 2:g})",
        f"time {elapsed:.2f} s",
    ]
    return "\n".join(lines)
