"""Figures of the plume-family study (optsample.experiments.problem1_family)."""

from __future__ import annotations

import numpy as np


def normalised_error_figure(records, strategies, noise_levels, *, within: float = 3.0):
    """Box plots of each run's largest normalised error (|error| / CRLB std at the truth, over the
    seven parameters), per strategy, one panel per noise level; the ``within`` line dashed."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(noise_levels), figsize=(4.5 * len(noise_levels), 4.0),
                             squeeze=False)
    for ax, nz in zip(axes[0], noise_levels):
        data = []
        for s in strategies:
            v = [max(r["normalised_error"].values()) for r in records
                 if r["strategy"] == s and r["noise_std"] == float(nz)]
            v = [x if np.isfinite(x) else 1e6 for x in v]
            data.append(v or [np.nan])
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(strategies) + 1), strategies, rotation=20)
        ax.set_yscale("log")
        ax.axhline(within, ls="--", color="k", lw=1)
        ax.set_title(f"noise std {nz:g}")
        ax.set_ylabel("max |error| / CRLB std at the truth")
    fig.tight_layout()
    return fig
