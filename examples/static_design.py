"""The static D-optimal design of a few fixed sensors for the Problem 1 plume.

Six fixed sensors sample every 10 s for 1000 s. Where should they stand? The candidates are a grid
of positions; each candidate's information is the sum over the sampling times of its samples'
information (eq. (6.2), scaled parameters). The approximate design (weights on the candidates)
solves a convex problem; the Kiefer-Wolfowitz equivalence check says how close to optimal it is;
the exact design of 6 sensors rounds it and improves it by exchange. A hexagon around the source
is the comparison. (Four sensors could not identify all seven parameters, wherever they stand:
each one's time series sees only the amount, t0 and one quadratic form of its offset.)
Run: python examples/static_design.py
"""

import numpy as np

from optsample.design import (
    approximate_design,
    equivalence_check,
    exact_design,
    grid_points,
    sensor_information,
)
from optsample.estimation import logdet_spd, parameter_scale
from optsample.models import plume_model

model = plume_model("advection-diffusion-2d")
theta = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1 (a local design)
times = np.arange(0.0, 1000.0, 10.0)
xy = grid_points((50.0, 110.0), (50.0, 110.0), 13)  # 169 candidate positions, 5 m apart
M = sensor_information(model, xy, times, theta, noise_std=0.1)  # (169, 7, 7), scaled

approx = approximate_design(M, "D")
check = equivalence_check(M, approx.weights)
print(f"approximate design: {approx.support().size} support points, "
      f"equivalence gap {check.gap:.1e} (max sensitivity {check.max_sensitivity:.6f}, p = {check.bound:g})")

best = exact_design(M, 6, "D", distinct=True, w0=approx.weights)
for i, (x, y) in enumerate(xy[best.indices]):
    print(f"sensor {i + 1}: ({x:g}, {y:g})")
print(f"log det FIM (design): {best.value:.2f} (rounded start {best.start_value:.2f}, "
      f"{best.n_exchanges} exchanges)")

ang = np.arange(6) * np.pi / 3
hexagon = np.column_stack([80 + 15 * np.cos(ang), 80 + 15 * np.sin(ang)])
F_hex = sensor_information(model, hexagon, times, theta, noise_std=0.1,
                           scale=parameter_scale(model, theta)).sum(axis=0)
print(f"log det FIM (hexagon of radius 15 m): {logdet_spd(F_hex)[0]:.2f}")
