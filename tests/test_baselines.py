"""The baselines in a Problem 2 room through the mission loop (optsample.experiments.baselines)."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.experiments.baselines import realistic_sensor, run_baseline
from optsample.study import load_study


@pytest.fixture(scope="module")
def cfg():
    c = load_study("problem2_room1", quick=True).config
    c["mission"]["steps"] = 15
    return c


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["infotaxis", "ste"])
def test_baselines_run_in_the_mission_loop(cfg, strategy):
    """Property: 15 steps of each baseline in room 1 through optsample.mission.mission, with the
    realistic sensor: the centre moves (path > 0), never enters the no-fly zone the planners are
    given and no sensor enters a wall (both counted from the log), the estimate is a finite point,
    and the sensor's flags were recorded (the dropout share is a share)."""
    r = run_baseline(cfg, strategy, cfg["starts"][0], sensor=realistic_sensor(0.01))
    assert r["path_length_m"] > 0
    assert r["centre_steps_in_no_fly"] == 0 and r["sensor_samples_in_walls"] == 0
    assert r["estimate_error_m"] is not None and np.isfinite(r["estimate_error_m"])
    assert 0 <= r["share_dropped"] <= 1
    assert r["mode_counts"]
