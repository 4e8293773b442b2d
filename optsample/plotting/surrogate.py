"""The Chapter 8 surrogate's plume against the computed one around the inlet.

Only plotting modules import matplotlib.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from optsample.errors import ConfigError

__all__ = ["plot_surrogate_vs_computed"]


def plot_surrogate_vs_computed(x: np.ndarray, y: np.ndarray, computed: np.ndarray,
                               surrogate: np.ndarray, axes: Sequence[Axes] | None = None, *,
                               title: str = "") -> list[Axes]:
    """Computed field, surrogate field and their difference, side by side, on one colour scale.

    Parameters
    ----------
    x, y : (nx,), (ny,) arrays
        Cell-centre coordinates (e.g. in inlet widths, jet along +x).
    computed, surrogate : (ny, nx) arrays
        The two concentration fields on those cells.
    axes : three Axes, optional
    title : str
        Put above the first panel.

    Returns
    -------
    list of three Axes
    """
    c = np.asarray(computed, dtype=float)
    s = np.asarray(surrogate, dtype=float)
    if c.shape != s.shape or c.shape != (len(y), len(x)):
        raise ConfigError(f"computed {c.shape} and surrogate {s.shape} must both be (len(y), len(x))"
                          f" = {(len(y), len(x))}")
    if axes is None:
        _, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    axes = list(axes)
    extent = (x[0], x[-1], y[0], y[-1])
    top = float(max(c.max(), s.max(), 1e-300))
    err = np.linalg.norm(s - c) / max(np.linalg.norm(c), 1e-300)
    for ax, data, label in ((axes[0], c, "computed"), (axes[1], s, "surrogate")):
        im = ax.imshow(data, origin="lower", extent=extent, vmin=0.0, vmax=top, cmap="viridis",
                       aspect="equal")
        ax.contour(x, y, data, levels=np.linspace(0.1, 0.9, 5) * top, colors="w", linewidths=0.6)
        ax.set_title(label)
        ax.set_xlabel("x / d")
    axes[0].figure.colorbar(im, ax=axes[:2], shrink=0.8)
    lim = float(np.abs(s - c).max()) or 1.0
    im2 = axes[2].imshow(s - c, origin="lower", extent=extent, vmin=-lim, vmax=lim, cmap="RdBu_r",
                         aspect="equal")
    axes[2].set_title(f"surrogate - computed (rel. L2 {100 * err:.1f} %)")
    axes[2].set_xlabel("x / d")
    axes[2].figure.colorbar(im2, ax=axes[2], shrink=0.8)
    axes[0].set_ylabel("y / d")
    if title:
        axes[0].figure.suptitle(title)
    return axes
