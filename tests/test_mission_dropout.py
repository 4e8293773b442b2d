"""Agent dropout inside a mission (``mission(..., dropouts=...)``, study key ``mission.dropouts``).

Each test names its oracle in its docstring.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from optsample.config import defaults_of, validate_config
from optsample.errors import ConfigError
from optsample.experiments import problem1
from optsample.mission import PlanDecision, check_dropouts, mission
from optsample.models import plume_model
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])
MODEL = plume_model("advection-diffusion-2d")
FORM = Formation.square(6.0)


def _ctrl(graph):
    return FormationController(FORM, graph, gamma=1.0, alpha=1.0, k=0.5, d=0.5, v_max=2.0,
                               omega_max=3.0)


class Constant:
    name = "constant"

    def __init__(self, v):
        self.v = np.asarray(v, dtype=float)

    def plan(self, ctx):
        return PlanDecision(self.v.copy(), mode="constant")


def _run(graph, dropouts, n_steps=40):
    return mission(field=ImpulsePlumeField(*TRUTH), model=MODEL, planner=Constant([1.0, 0.0]),
                   controller=_ctrl(graph), start=(20.0, 80.0), theta0=PRIOR, noise_std=0.1,
                   Ts=1.0, n_steps=n_steps, rng=np.random.default_rng(0),
                   fit=None, region=Region.rectangle(160.0, 160.0), t_start=200.0, substeps=5,
                   dropouts=dropouts)


def test_formation_carries_on_after_a_dropout():
    """Oracle (4.8)/(5.7) and bookkeeping: in the ring 0 -> 1 -> 2 -> 3 -> 0 (leader 0) agent 3
    drops out at t = 210.5 s, leaving the chain 0 -> 1 -> 2, which still has a spanning tree rooted
    at the leader. From step 11 (the first at t >= 210.5) only agents 0, 1, 2 sample; agent 3's
    columns hold NaN; the others still converge to their formation positions about the moving
    reference (error below 5 cm, as without a dropout)."""
    log = _run(CommunicationGraph.ring(4), [(3, 210.5)])
    np.testing.assert_array_equal(log.dropped_step, [-1, -1, -1, 11])
    assert log.active[:11].all() and not log.active[11:, 3].any() and log.active[11:, :3].all()
    assert log.n_samples == 4 * 11 + 3 * 29
    assert set(log.sample_agent[log.sample_step >= 11]) == {0, 1, 2}
    assert np.isnan(log.poses[11:, 3]).all() and np.isnan(log.v[11:, 3]).all()
    assert not log.saturated[11:, 3].any()
    err = np.linalg.norm(log.sensor_xy[-1, :3] - FORM.positions(log.reference[-1], 0.0)[:3], axis=1)
    assert err.max() < 0.05
    assert log.reference[-1, 0] == pytest.approx(20.0 + 40 * 1.0)  # the centre went on moving


def test_dropout_that_cuts_the_graph_is_a_clear_config_error():
    """Oracle: graph theory and the stated choice (checked before the mission): in the ring,
    without agent 1, agents 2 and 3 have no directed path from the leader 0."""
    with pytest.raises(ConfigError, match=r"after agent 1 drops out at t = 205 s, agents \[2, 3\] "
                                          r"have no directed path from a leader \(leaders left: \[0\]\)"):
        _run(CommunicationGraph.ring(4), [(1, 205.0)], n_steps=2)


@pytest.mark.parametrize("dropouts, match", [
    ([(0, 1.0)], r"agents \[1, 2, 3\] have no directed path from a leader \(leaders left: \[\]\)"),
    ([(1, 1.0), (1, 2.0)], "each agent may drop out once"),
    ([(4, 1.0)], r"agent must be an integer in \[0, 3\], got 4"),
    ([(1, float("nan"))], "t_s must be a finite time"),
    ([(1,)], r"dropouts\[0\] must be a pair \[agent, t_s\]"),
    ([(1, 1.0), (2, 2.0), (3, 3.0), (0, 4.0)], "expected at least one agent to remain"),
])
def test_bad_dropouts(dropouts, match):
    """Oracle: specification (bad input raises a ConfigError naming the field and value); the
    leader's own dropout leaves no leader; on the complete graph every other drop is fine."""
    with pytest.raises(ConfigError, match=match):
        check_dropouts(dropouts, CommunicationGraph.complete(4))
    assert check_dropouts([(3, 2.0), (1, 1.0)], CommunicationGraph.complete(4)) == [(1, 1.0), (3, 2.0)]


def test_problem1_study_key_reaches_the_mission():
    """Oracle: wiring. ``mission.dropouts`` of a problem1 study is validated (message naming the
    key) and passed to the mission by simulate()."""
    cfg = defaults_of(problem1.SCHEMA)
    cfg["mission"]["steps"] = 12
    cfg["mission"]["dropouts"] = [[3, 5.0]]
    validate_config(problem1.SCHEMA, cfg, problem1.CHECKS)
    _, log = problem1.simulate(cfg, "static", cfg["starts"][0], 0)
    np.testing.assert_array_equal(log.dropped_step, [-1, -1, -1, 5])
    bad = copy.deepcopy(cfg)
    bad["mission"]["dropouts"] = [[1, 5.0]]  # the default ring: agents 2, 3 cut off
    with pytest.raises(ConfigError, match=r"mission.dropouts: after agent 1 drops out"):
        validate_config(problem1.SCHEMA, bad, problem1.CHECKS)
