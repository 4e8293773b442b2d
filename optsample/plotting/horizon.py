"""Figures of the greedy-against-horizon study: bands over runs, trajectories side by side."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_bands", "plot_trajectories", "plot_plan"]

_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]


def plot_bands(t, bands: dict, *, ax=None, log: bool = False, ylabel: str = "",
               xlabel: str = "time since start (s)"):
    """Median curve and interquartile band per strategy.

    Parameters
    ----------
    t : (m,) times in s.
    bands : {strategy: {"median": (m,), "q25": (m,), "q75": (m,)}} (lists or arrays; None = missing).
    ax : Axes, optional. log : logarithmic y axis.

    Returns
    -------
    Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    t = np.asarray(t, dtype=float)
    for i, (name, b) in enumerate(bands.items()):
        med = np.asarray([np.nan if v is None else v for v in b["median"]], dtype=float)
        lo = np.asarray([np.nan if v is None else v for v in b["q25"]], dtype=float)
        hi = np.asarray([np.nan if v is None else v for v in b["q75"]], dtype=float)
        n = min(len(t), len(med))
        col = _COLOURS[i % len(_COLOURS)]
        ax.plot(t[:n], med[:n], color=col, lw=1.5, label=name)
        ax.fill_between(t[:n], lo[:n], hi[:n], color=col, alpha=0.2, lw=0)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return ax


def plot_trajectories(background: dict, paths: list[dict], titles: list[str]):
    """One panel per strategy: the true plume at the end, the centre's path and the sensors'.

    Parameters
    ----------
    background : {"x": (ny, nx), "y": (ny, nx), "c": (ny, nx) concentration, "source": (2,)}.
    paths : per strategy {"centre": (m+1, 2), "sensors": (m+1, n, 2), "modes": (m,) str}.
    titles : one per panel.

    Returns
    -------
    Figure
    """
    n = len(paths)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.2), squeeze=False)
    for ax, path, title in zip(axes[0], paths, titles):
        ax.contourf(background["x"], background["y"], background["c"], levels=20, cmap="Blues")
        sens = np.asarray(path["sensors"], dtype=float)
        for i in range(sens.shape[1]):
            ax.plot(sens[:, i, 0], sens[:, i, 1], color="m", lw=0.6, alpha=0.7)
        c = np.asarray(path["centre"], dtype=float)
        modes = list(path.get("modes", []))
        search = np.array([m == "sweep" for m in modes] + [False])
        ax.plot(c[:, 0], c[:, 1], color="r", lw=1.0)
        if search.any():
            ax.plot(c[search, 0], c[search, 1], ".", color="0.4", ms=2, label="search")
        ax.plot(sens[0, :, 0], sens[0, :, 1], "o", color="0.6", ms=4)
        ax.plot(sens[-1, :, 0], sens[-1, :, 1], "o", color="k", ms=4)
        ax.plot(*background["source"], "x", color="k", ms=8)
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0][0].set_ylabel("y (m)")
    fig.tight_layout()
    return fig


def plot_plan(solution, *, ax=None):
    """One horizon plan: the centre's planned states and the planned sample points.

    Parameters
    ----------
    solution : optsample.planning.horizon.HorizonSolution.
    ax : Axes, optional.

    Returns
    -------
    Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    st = np.asarray(solution.states)
    ax.plot(st[:, 0], st[:, 1], "r.-", label="centre")
    q = np.asarray(solution.sensor_xy)
    for i in range(q.shape[1]):
        ax.plot(q[:, i, 0], q[:, i, 1], "m.", ms=4)
    ax.set_aspect("equal")
    ax.set_title(f"log det {solution.logdet:.2f} ({solution.status})", fontsize=9)
    ax.legend(fontsize=8)
    return ax
