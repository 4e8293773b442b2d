"""Smoke tests of the formation figures (optsample.plotting.robots)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from optsample.errors import ConfigError  # noqa: E402
from optsample.plotting.robots import plot_formation_trajectories, plot_tracking_errors  # noqa: E402
from optsample.robots import CommunicationGraph, Formation, FormationController  # noqa: E402


def _rollout():
    ctrl = FormationController(Formation.polygon(4, 1.0), CommunicationGraph.ring(4), gamma=1.0,
                               alpha=1.0, k=0.5, d=0.3, v_max=0.8, omega_max=1.0)

    def reference(t):
        return np.array([t, np.sin(0.3 * t), np.arctan(0.3 * np.cos(0.3 * t))]), \
            np.array([1.0, 0.3 * np.cos(0.3 * t), 0.0])

    s0 = ctrl.initial_state([0.0, 0.0], 0.2)
    roll = ctrl.simulate(s0, reference, 0.1, 60)
    ref = np.array([reference(t)[0] for t in roll.times])
    return ctrl, roll, ref


def test_formation_plot_writes_png(tmp_path):
    """Oracle: property, the figure is drawn on the given axes (returned as such) with one line per
    agent, the virtual centre and the reference, and saves a non-empty PNG (magic bytes)."""
    ctrl, roll, ref = _rollout()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    out = plot_formation_trajectories(roll, ax1, d=ctrl.d, reference=ref, show_shape_every=20)
    assert out is ax1
    labels = [line.get_label() for line in ax1.get_lines()]
    assert sum(lab.startswith("agent ") for lab in labels) == 4
    assert "reference $q_d$" in labels and "virtual centre (mean estimate)" in labels
    assert plot_tracking_errors(roll, ax2) is ax2
    assert any("saturation" in line.get_label() for line in ax2.get_lines())  # v_max = 0.8 < 1
    path = tmp_path / "formation.png"
    fig.savefig(path, dpi=60)
    plt.close(fig)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000


def test_formation_plot_rejects_empty_history():
    """Oracle: specification, an empty history is bad input: ConfigError."""
    with pytest.raises(ConfigError, match="at least one FleetState"):
        plot_formation_trajectories([])
