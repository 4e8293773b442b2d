"""Problem 1 figures (Figs. 7.1-7.4 of the thesis): trajectories over the field, true against
estimated plume, estimates over time with +-2 Cramér–Rao bands, log det FIM over time.

Each ``plot_*`` function takes a log (:class:`optsample.mission.MissionLog`) and an optional
``ax`` and returns the Axes; the ``*_figure`` functions lay several out and return the Figure,
with fixed margins (``tight_layout`` draws every figure twice to measure its labels).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_field", "plot_trajectories", "trajectory_figure", "plot_estimates",
           "estimates_figure", "plume_comparison_figure", "plot_logdet", "plot_logdet_curves",
           "logdet_figure"]

def _grid(model, theta, wind, extent, t, n=161):
    xs = np.linspace(extent[0], extent[1], n)
    ys = np.linspace(extent[2], extent[3], n)
    X, Y = np.meshgrid(xs, ys)
    q = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, float(t))])
    return X, Y, model.value(q, theta, wind).reshape(X.shape)


def plot_field(model, theta, wind, extent, t, ax=None, levels=12, cmap="viridis"):
    """Filled contours of the plume ``theta`` at time ``t`` (s) over ``extent`` (x0, x1, y0, y1)."""
    ax = ax or plt.gca()
    X, Y, C = _grid(model, theta, wind, extent, t)
    ax.contourf(X, Y, C, levels=levels, cmap=cmap)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def plot_trajectories(log, ax=None):
    """Agents' sensor paths (magenta), reference of the virtual centre (red), start positions
    (grey) and end positions (black), as in Figs. 7.1-7.3."""
    ax = ax or plt.gca()
    xy = np.asarray(log.sensor_xy)
    for i in range(xy.shape[1]):
        ax.plot(xy[:, i, 0], xy[:, i, 1], color="magenta", lw=0.8,
                label="agents" if i == 0 else None)
    ref = np.asarray(log.reference)
    ax.plot(ref[:, 0], ref[:, 1], color="red", lw=1.0, ls="--", label="reference")
    ax.scatter(xy[0, :, 0], xy[0, :, 1], color="grey", s=18, zorder=3, label="start")
    ax.scatter(xy[-1, :, 0], xy[-1, :, 1], color="black", s=18, zorder=3, label="end")
    ax.legend(loc="upper right", fontsize=7)
    return ax


def trajectory_figure(log, model, truth, wind, extent, title=""):
    """The true field at the mission's end with the trajectories on it."""
    fig, ax = plt.subplots(figsize=(5.5, 5))
    plot_field(model, truth, wind, extent, float(log.t[-1]), ax=ax)
    plot_trajectories(log, ax=ax)
    ax.set_title(title)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.93)
    return fig


def plot_estimates(log, truth, name, ax=None):
    """One parameter's estimate at every fit, with +-2 CRLB std bands and the truth."""
    ax = ax or plt.gca()
    fa = log.fit_arrays()
    i = list(log.param_names).index(name)
    ok = fa["accepted"]
    t = fa["t"][ok]
    th = fa["theta"][ok, i]
    sd = np.sqrt(np.maximum(fa["covariance"][ok, i, i], 0.0))
    if t.size:
        ax.fill_between(t, th - 2 * sd, th + 2 * sd, color="tab:blue", alpha=0.25,
                        label="+-2 CRLB std")
        ax.plot(t, th, color="tab:blue", lw=1.0, label="estimate")
        lo, hi = np.nanmin(th), np.nanmax(th)
        span = max(hi - lo, 1e-12)
        ax.set_ylim(min(lo, truth[i]) - 0.2 * span, max(hi, truth[i]) + 0.2 * span)
    ax.axhline(truth[i], color="black", lw=0.8, ls=":", label="truth")
    ax.set_ylabel(name)
    return ax


def estimates_figure(log, truth, title=""):
    """All parameters over time (accepted fits only), each with +-2 CRLB bands."""
    fig, axes = plt.subplots(4, 2, figsize=(9, 9), sharex=True)
    for ax, name in zip(axes.ravel(), log.param_names):
        plot_estimates(log, truth, name, ax=ax)
    axes.ravel()[0].legend(fontsize=7)
    last = axes.ravel()[-1]
    plot_logdet({log.planner: log}, ax=last)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.06, top=0.94, wspace=0.3, hspace=0.15)
    return fig


def plume_comparison_figure(model, truth, estimate, wind, extent, t, title=""):
    """True against estimated plume at time ``t`` (Fig. 7.4): contours side by side."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    X, Y, Ct = _grid(model, truth, wind, extent, t)
    _, _, Ce = _grid(model, estimate, wind, extent, t)
    vmax = max(float(Ct.max()), float(Ce.max()), 1e-12)
    levels = np.linspace(0, vmax, 13)
    for ax, C, name in ((axes[0], Ct, "true"), (axes[1], Ce, "estimated")):
        cs = ax.contourf(X, Y, C, levels=levels, cmap="viridis")
        ax.set_title(f"{name} plume, t = {t:.0f} s")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.colorbar(cs, ax=axes, shrink=0.8)
    fig.suptitle(title)
    return fig


def plot_logdet(logs, ax=None):
    """log det of the scaled FIM of the samples so far at the current estimate, per strategy."""
    ax = ax or plt.gca()
    for name, log in logs.items():
        ld = np.asarray(log.logdet_fim, dtype=float)
        ax.plot(np.asarray(log.t[:-1]), np.where(np.isfinite(ld), ld, np.nan), label=name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("log det FIM (scaled)")
    ax.legend(fontsize=7)
    return ax


def plot_logdet_curves(curves, ax=None):
    """log det curves ``{name: (t (m,), logdet (m,))}`` (e.g. at the truth), the y axis cut to
    the last 150 nats below the best final value so that the strategies can be told apart."""
    ax = ax or plt.gca()
    finals = []
    for name, (t, ld) in curves.items():
        ld = np.asarray(ld, dtype=float)
        ax.plot(t, np.where(np.isfinite(ld), ld, np.nan), label=name)
        if np.isfinite(ld[-1]):
            finals.append(float(ld[-1]))
    if finals:
        top = max(finals)
        ax.set_ylim(top - 150.0, top + 10.0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("log det FIM at the truth (scaled)")
    ax.legend(fontsize=7)
    return ax


def logdet_figure(logs, at_truth=None, title=""):
    """:func:`plot_logdet` (at the current estimate) and, when given, :func:`plot_logdet_curves`
    at the truth, side by side."""
    if at_truth:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        plot_logdet(logs, ax=axes[0])
        axes[0].set_title("at the current estimate")
        plot_logdet_curves(at_truth, ax=axes[1])
        axes[1].set_title("at the truth (the design alone)")
        fig.suptitle(title)
    else:
        fig, ax = plt.subplots(figsize=(6, 4))
        plot_logdet(logs, ax=ax)
        ax.set_title(title)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.86, wspace=0.25)
    return fig
