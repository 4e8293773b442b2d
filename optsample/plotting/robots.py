"""Figure of a formation's trajectories: sensor paths, the virtual centre, the reference.

Re-exported by :mod:`optsample.plotting`. Only plotting modules import matplotlib.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from optsample.errors import ConfigError
from optsample.robots.controller import FleetState, Rollout
from optsample.robots.unicycle import sensor_point

__all__ = ["plot_formation_trajectories", "plot_tracking_errors"]


def plot_formation_trajectories(
    history: Sequence[FleetState] | Rollout,
    ax: Axes | None = None,
    *,
    d: float | None = None,
    reference: np.ndarray | None = None,
    show_shape_every: int = 0,
) -> Axes:
    """Plot the agents' paths, the virtual centre and the reference over time.

    Parameters
    ----------
    history : sequence of m :class:`FleetState` of the same n agents (or a :class:`Rollout`).
    ax : axes to draw on; a new figure's axes if None.
    d : sensor offset in m (5.2). With it the sensor paths are drawn; without it the wheel-axis
        paths ``poses[:, :2]``.
    reference : (m_ref, 2) or (m_ref, 3) array of reference positions ``q_d`` [x, y, (heading)] in m,
        drawn as a dashed line; optional.
    show_shape_every : draw the formation polygon (sensors joined in agent order) every this many
        states, and always at the last one; 0 for the last one only.

    Returns
    -------
    The Axes. The virtual centre drawn is the mean over agents of their estimates ``q_i``.
    """
    states = list(history.states) if isinstance(history, Rollout) else list(history)
    if not states:
        raise ConfigError("history must contain at least one FleetState, got an empty sequence")
    n = states[0].n_agents
    if any(s.n_agents != n for s in states):
        raise ConfigError(f"history must keep the same number of agents ({n}) in every state")
    if ax is None:
        _, ax = plt.subplots()

    if d is None:
        points = np.stack([s.poses[:, :2] for s in states])  # (m, n, 2)
        label = "wheel axis"
    else:
        points = np.stack([sensor_point(s.poses, d) for s in states])
        label = "sensor"
    centre = np.stack([s.vc_estimates[:, :2].mean(axis=0) for s in states])

    colours = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0"])
    for i in range(n):
        ax.plot(points[:, i, 0], points[:, i, 1], color=colours[i % len(colours)], lw=1.2,
                label=f"agent {i} ({label})")
        ax.plot(points[0, i, 0], points[0, i, 1], "o", color=colours[i % len(colours)], ms=4)
    ax.plot(centre[:, 0], centre[:, 1], "k-", lw=1.5, label="virtual centre (mean estimate)")
    if reference is not None:
        ref = np.asarray(reference, dtype=float)
        if ref.ndim != 2 or ref.shape[1] not in (2, 3):
            raise ConfigError(f"reference must have shape (m, 2) or (m, 3), got shape {ref.shape}")
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.0, label="reference $q_d$")

    marks = [len(states) - 1]
    if show_shape_every > 0:
        marks = sorted(set(range(0, len(states), int(show_shape_every))) | set(marks))
    for m in marks:
        closed = np.vstack([points[m], points[m][:1]])
        ax.plot(closed[:, 0], closed[:, 1], ":", color="0.4", lw=0.8)
        ax.plot(centre[m, 0], centre[m, 1], "k+", ms=6)
        ax.annotate(f"t = {states[m].t:g} s", centre[m], textcoords="offset points",
                    xytext=(4, 4), fontsize="x-small", color="0.3")

    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"Formation of {n} agents, t = {states[0].t:g} to {states[-1].t:g} s")
    return ax


def plot_tracking_errors(rollout: Rollout, ax: Axes | None = None) -> Axes:
    """Each agent's tracking error and the part of it saturation caused, against time.

    Parameters
    ----------
    rollout : a :class:`Rollout` with at least one step.
    ax : axes to draw on; a new figure's axes if None.

    Returns
    -------
    The Axes: solid lines ``StepInfo.tracking_error`` (m), dotted ``StepInfo.saturation_error`` (m)
    where saturation acted, log scale.
    """
    if not isinstance(rollout, Rollout) or not rollout.infos:
        raise ConfigError("rollout must be a Rollout with at least one step")
    if ax is None:
        _, ax = plt.subplots()
    t = rollout.times[1:]
    err = rollout.tracking_error
    sat = rollout.saturation_error
    colours = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0"])
    floor = 1e-12
    for i in range(err.shape[1]):
        colour = colours[i % len(colours)]
        ax.semilogy(t, np.maximum(err[:, i], floor), color=colour, lw=1.2,
                    label=f"agent {i} tracking error")
        if np.any(rollout.saturated[:, i]):
            ax.semilogy(t, np.where(rollout.saturated[:, i], np.maximum(sat[:, i], floor), np.nan),
                        ":", color=colour, lw=1.0, label=f"agent {i} from saturation")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    ax.legend(loc="best", fontsize="small")
    return ax
