"""The unicycle oracle shared by the tests: classical RK4 of (5.1), written out in NumPy
(independent of the package's CasADi right-hand side and of its exact step)."""

from __future__ import annotations

import numpy as np


def rk4_unicycle(poses, v, omega, dt: float, n_sub: int) -> np.ndarray:
    """(n, 3) poses after ``n_sub`` RK4 steps of xdot = (v cos th, v sin th, omega), with
    (v, omega) (n,) held over ``dt`` s."""
    v, omega = np.asarray(v, dtype=float), np.asarray(omega, dtype=float)

    def rhs(x):
        return np.column_stack([v * np.cos(x[:, 2]), v * np.sin(x[:, 2]), omega])

    h, x = dt / n_sub, np.array(poses, dtype=float)
    for _ in range(n_sub):
        k1 = rhs(x)
        k2 = rhs(x + h / 2 * k1)
        k3 = rhs(x + h / 2 * k2)
        k4 = rhs(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
