"""Problem 2 figures (thesis Figs. 7.5, 7.6): the room's field and walls, the formation's path,
its start (a plus) and end (a dot), and the switching events between seeking and anemotaxis.

Only plotting modules import matplotlib.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap

from optsample.errors import ConfigError

__all__ = ["plot_room_field", "plot_room_run", "plot_room_runs", "plot_logdet_runs", "MODE_COLOURS"]

#: Path colour per planner mode.
MODE_COLOURS = {
    "seek": "tab:red", "arrived": "tab:red", "anemotaxis": "deepskyblue", "chemotaxis": "lime",
    "run": "khaki", "hold": "white", "blocked": "navy",
    "explore": "orchid",
}


def plot_room_field(concentration: np.ndarray, extent: Sequence[float], walls: np.ndarray,
                    ax: Axes | None = None, *, no_fly: np.ndarray | None = None,
                    maximum: np.ndarray | None = None, radius: float | None = None,
                    openings: Mapping | None = None, title: str = "") -> Axes:
    """The concentration (ny, nx) on cell centres over ``extent`` (x0, x1, y0, y1) m, walls
    (ny, nx) bool in black, the no-fly band shaded, the field's maximum (a star) with the success
    radius (a circle), and the inlets and outlets (``openings``: name -> (x, y) m) labelled."""
    c = np.asarray(concentration, dtype=float)
    w = np.asarray(walls, dtype=bool)
    if c.shape != w.shape:
        raise ConfigError(f"concentration {c.shape} and walls {w.shape} must have the same shape")
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 5))
    img = np.ma.array(c, mask=w)
    im = ax.imshow(img, origin="lower", extent=tuple(extent), cmap="viridis", interpolation="nearest")
    ax.figure.colorbar(im, ax=ax, shrink=0.8, label="concentration")
    if no_fly is not None:
        band = np.asarray(no_fly, dtype=bool) & ~w
        ax.imshow(np.ma.array(np.ones_like(c), mask=~band), origin="lower", extent=tuple(extent),
                  cmap=ListedColormap(["white"]), alpha=0.25, interpolation="nearest")
    ax.imshow(np.ma.array(np.ones_like(c), mask=~w), origin="lower", extent=tuple(extent),
              cmap=ListedColormap(["black"]), interpolation="nearest")
    if maximum is not None:
        m = np.asarray(maximum, dtype=float)
        ax.plot(m[0], m[1], marker="*", color="red", markersize=12, markeredgecolor="k",
                linestyle="none", label="field maximum")
        if radius is not None:
            ax.add_patch(plt.Circle(m, radius, fill=False, color="red", linestyle="--"))
    for name, xy in (openings or {}).items():
        ax.annotate(str(name), xy=tuple(np.asarray(xy, dtype=float)), fontsize=7, color="white",
                    ha="left", va="center", xytext=(4, 0), textcoords="offset points")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)
    return ax


def plot_room_run(run: Mapping, ax: Axes) -> Axes:
    """One mission on top of :func:`plot_room_field`: the virtual centre's path coloured by mode,
    the start (a yellow plus, as the thesis), the end (a white dot), switching events (crosses) and
    the sensors' paths (thin).

    ``run`` holds ``centre`` (m+1, 2) m, ``modes`` (m,) str, optionally ``sensors`` (m+1, n, 2)
    and ``targets`` (m, 2) (NaN where none)."""
    centre = np.asarray(run["centre"], dtype=float)
    modes = list(run["modes"])
    if len(centre) != len(modes) + 1:
        raise ConfigError(f"centre must have one row more than modes, got {len(centre)} and {len(modes)}")
    sensors = run.get("sensors")
    if sensors is not None:
        s = np.asarray(sensors, dtype=float)
        for i in range(s.shape[1]):
            ax.plot(s[:, i, 0], s[:, i, 1], color="magenta", linewidth=0.4, alpha=0.6)
    k = 0
    seen: set[str] = set()
    while k < len(modes):
        j = k
        while j < len(modes) and modes[j] == modes[k]:
            j += 1
        colour = MODE_COLOURS.get(modes[k], "orange")
        label = modes[k] if modes[k] not in seen else None
        seen.add(modes[k])
        ax.plot(centre[k:j + 1, 0], centre[k:j + 1, 1], color=colour, linewidth=1.8, label=label)
        k = j
    group = [_group(m) for m in modes]
    sw = [k for k in range(1, len(group)) if group[k] != group[k - 1]]
    if sw:
        pts = centre[sw]
        ax.plot(pts[:, 0], pts[:, 1], "x", color="orange", markersize=7, mew=2,
                label="switch", linestyle="none")
    targets = run.get("targets")
    if targets is not None:
        t = np.asarray(targets, dtype=float)
        ok = np.isfinite(t).all(axis=1)
        if ok.any():
            ax.plot(t[ok, 0], t[ok, 1], ".", color="tab:red", markersize=2, alpha=0.5)
    ax.plot(centre[0, 0], centre[0, 1], "+", color="yellow", markersize=14, mew=3, label="start")
    ax.plot(centre[-1, 0], centre[-1, 1], "o", color="white", markeredgecolor="k", markersize=8,
            label="end")
    return ax


def _group(mode: str) -> str:
    return "seek" if mode in ("seek", "arrived") else "other"


def plot_room_runs(background: Mapping, runs: Sequence[Mapping], titles: Sequence[str],
                   *, ncols: int = 4):
    """A figure with one panel per run on the same room background (``background`` holds the
    keyword arguments of :func:`plot_room_field`). Returns the Figure."""
    n = len(runs)
    if n == 0:
        raise ConfigError("runs must not be empty")
    ncols = min(ncols, n)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 4.0 * nrows), squeeze=False)
    for ax, run, title in zip(axes.ravel(), runs, titles):
        plot_room_field(ax=ax, title=title, **background)
        plot_room_run(run, ax)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    for ax in axes.ravel()[1:n]:
        h, lab = ax.get_legend_handles_labels()
        uniq.update(zip(lab, h))
    fig.legend(list(uniq.values()), list(uniq.keys()), loc="lower center", ncol=min(len(uniq), 8),
               fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def plot_logdet_runs(runs: Sequence[Mapping], labels: Sequence[str],
                     j_min: Sequence[float | None], ax: Axes | None = None) -> Axes:
    """log det FIM (6.4, scaled parameters) over time for model-based runs, with each run's
    switching threshold J_min (dashed, same colour) and its switching events (crosses).

    Each run holds ``t`` (m,) s, ``logdet`` (m,) and ``modes`` (m,) str."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (run, label, jm) in enumerate(zip(runs, labels, j_min)):
        col = colours[k % len(colours)]
        t = np.asarray(run["t"], dtype=float)
        ld = np.asarray(run["logdet"], dtype=float)
        ld = np.where(np.isfinite(ld), ld, np.nan)
        ax.plot(t, ld, color=col, label=label)
        if jm is not None:
            ax.axhline(jm, color=col, linestyle="--", linewidth=0.8)
        g = [_group(m) for m in run["modes"]]
        sw = [i for i in range(1, len(g)) if g[i] != g[i - 1]]
        if sw:
            ax.plot(t[sw], ld[sw], "x", color=col, markersize=7, mew=2)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("log det FIM (scaled)")
    ax.legend(fontsize=7)
    return ax
