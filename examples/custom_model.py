"""Fit a plume model of your own, written in CasADi, through optsample's public API.

The model here is not in optsample's registry: a 2-D puff released at t = 0 that diffuses
isotropically (K, m^2/s) and decays at a first-order rate (lam, 1/s),

    c(x, y, t) = A / (4 pi K t) exp(-((x - x0)^2 + (y - y0)^2) / (4 K t) - lam t).

``build_model`` turns the symbolic body into a PlumeModel (value and exact Jacobian as CasADi
functions, built once), and everything else (fit, Fisher information, CRLB) works unchanged.
Run: python examples/custom_model.py
"""

import casadi as ca
import numpy as np

import optsample
from optsample.models import build_model


def decaying_puff(q, theta, wind):
    """The symbolic body: q = [x, y, t], theta = [K, lam, A, x0, y0] (CasADi SX columns)."""
    x, y, t = q[0], q[1], q[2]
    K, lam, A, x0, y0 = (theta[i] for i in range(5))
    ts = ca.if_else(t > 0, t, 1.0)  # no division by zero before the release
    c = A / (4 * ca.pi * K * ts) * ca.exp(-((x - x0) ** 2 + (y - y0) ** 2) / (4 * K * ts) - lam * ts)
    return ca.if_else(t > 0, c, 0.0)


model = build_model(
    name="decaying-puff", param_names=("K", "lam", "A", "x0", "y0"), q_names=("x", "y", "t"),
    wind_names=("Vx", "Vy"), expression=decaying_puff, equation="user-written (not in the thesis)",
    typical_scale=(0.1, 1e-3, 1e3, 10.0, 10.0),
    check=lambda th, names: None if th[0] > 0 else f"K must be > 0, got {th[0]:g}")

truth = np.array([0.2, 2e-3, 5e3, 12.0, -4.0])
rng = np.random.default_rng(0)
x, y, t = np.meshgrid(np.linspace(0, 24, 7), np.linspace(-16, 8, 7), np.linspace(50, 400, 6))
q = np.column_stack([x.ravel(), y.ravel(), t.ravel()])  # 294 samples [x m, y m, t s]
noise_std = 0.05
data = model.value(q, truth) + rng.normal(0.0, noise_std, len(q))

est = optsample.fit(model, q, data, truth * [1.3, 0.7, 1.5, 1.05, 0.9], noise_std=noise_std,
                    method="levenberg-marquardt")
F = optsample.fisher_information(model, q, truth, noise_std=noise_std)
print(f"converged: {est.success} after {est.n_iter} iterations")
for name, value, std, true in zip(model.param_names, est.theta, est.std, truth):
    print(f"{name} = {value:.6g} +- {std:.2g} (truth {true:g})")
print(f"log det FIM at the truth: {optsample.logdet_spd(F)[0]:.2f}")
