"""The baselines in a Problem 2 room through the mission loop (optsample.experiments.baselines)."""

from __future__ import annotations

import numpy as np
import pytest
from _reachable import reachable

from optsample.experiments.baseline_table import run_baseline
from optsample.experiments.baselines import realistic_sensor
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


# ----------------------------------------------------------------------------------------------
# no truth reaches the baselines
# ----------------------------------------------------------------------------------------------
def _fingerprint(planner) -> dict:
    """path -> comparable value of every number, string and array reachable from the planner."""
    out = {}
    for path, v in reachable(planner):
        if isinstance(v, np.ndarray):
            out[path] = (v.shape, v.dtype.str, v.tobytes())
        elif isinstance(v, (str, bytes, int, float, bool, type(None), np.generic)):
            out[path] = v
        elif hasattr(v, "toarray"):  # scipy sparse
            out[path] = v.toarray().tobytes()
    return out


def _swapped(cfg):
    """The same study with the contaminated inlet moved: the clean inlet "A" carries the release,
    and every inlet and outlet is renamed."""
    import copy

    c = copy.deepcopy(cfg)
    inlets = c["room"]["inlets"]
    conc = [i["concentration"] for i in inlets]
    for i, v, n in zip(inlets, conc[::-1], ("west-high", "west-low")):
        i["concentration"], i["name"] = v, n
    for k, o in enumerate(c["room"]["outlets"]):
        o["name"] = f"exhaust-{k}"
    return c


@pytest.mark.parametrize("strategy", ["infotaxis", "ste"])
def test_no_truth_reaches_the_baselines(strategy):
    """Oracle: invariance and inspection. Room 2 has two inlets; moving the release from one to
    the other (and renaming every opening) changes the truth but not what the robots know, so the
    planner the study builds (problem2._planner, as run_one calls it) must be identical, value by
    value, in both studies (every number, string and array reachable from it). And no value
    reachable from it is an inlet's name, a concentration section, a RoomTruth or the study's
    room section."""
    from optsample.experiments import problem2

    a = load_study("problem2_room2", quick=True).config
    b = _swapped(a)
    assert [i["concentration"] for i in a["room"]["inlets"]] != \
        [i["concentration"] for i in b["room"]["inlets"]]
    # the walls (geometry) are the same in both; b's truth is never computed
    walls = problem2.room_truth(a["room"]).planning_walls(float(a["no_fly"]["grid_spacing_m"]))
    no_fly = walls.inflate(float(a["no_fly"]["margin_m"]))
    prints, built = [], []
    for cfg in (a, b):
        p = problem2._planner(cfg, strategy, no_fly, None, np.random.default_rng(0))
        prints.append(_fingerprint(p))
        built.append(p)
    assert prints[0].keys() == prints[1].keys()
    differ = [k for k in prints[0] if prints[0][k] != prints[1][k]]
    assert differ == []
    names = {i["name"] for c in (a, b) for i in c["room"]["inlets"]} | \
        {o["name"] for c in (a, b) for o in c["room"]["outlets"]}
    for path, v in reachable(built[0]):
        assert not (isinstance(v, str) and v in names), path
        assert not isinstance(v, problem2.RoomTruth), path
        assert v is not a["room"], path
        assert not (isinstance(v, dict) and "concentration" in v), path


def test_the_invariance_check_can_fail():
    """Oracle: mutation. The fingerprint of the check above tells two planners apart when one
    number deep inside differs, and the robots' room does change with the geometry."""
    from optsample.experiments import problem2
    from optsample.experiments.baselines import robot_room

    a = load_study("problem2_room2", quick=True).config
    walls = problem2.room_truth(a["room"]).planning_walls(2.0).inflate(8.0)
    p = problem2._planner(a, "infotaxis", walls, None, np.random.default_rng(0))
    q = problem2._planner(a, "infotaxis", walls, None, np.random.default_rng(0))
    assert _fingerprint(p) == _fingerprint(q)
    q.hits = type(q.hits)(q.hits.rate, q.hits.diffusivity * 1.001, q.hits.lifetime,
                          q.hits.sensor_radius)
    assert _fingerprint(p) != _fingerprint(q)
    assert robot_room(a["room"]) == robot_room(_swapped(a)["room"])
    moved = _swapped(a)
    moved["room"]["inlets"][1]["speed"] = 0.9
    assert robot_room(a["room"]) != robot_room(moved["room"])


# ----------------------------------------------------------------------------------------------
# Problem 1's infotaxis
# ----------------------------------------------------------------------------------------------
def test_problem1_infotaxis_ignores_the_truth():
    """Oracle: invariance. The Problem 1 infotaxis planner that problem1.build makes is the same,
    value by value, when the true plume (source position, release time, strength, diffusion) is
    changed; and its candidate cells cover the region (on the study's grid) with a uniform belief."""
    from optsample.experiments import problem1

    cfg = load_study("problem1_table72", quick=True).config
    import copy

    moved = copy.deepcopy(cfg)
    moved["plume"]["truth"].update(x0=31.0, y0=127.0, t0=90.0, C0=2.0e6, Dxx=0.2)
    a = problem1.build(cfg, "infotaxis")["planner"]
    b = problem1.build(moved, "infotaxis")["planner"]
    assert _fingerprint(a) == _fingerprint(b)
    assert len(a.cell_xy) == (160 // 4) ** 2
    np.testing.assert_allclose(a.belief, 1.0 / a.belief.size)


def test_seek_metrics_on_a_constructed_path():
    """Oracle: hand computation. A path at 1 m/s along x from (0, 0) towards a source at (20, 0)
    with radius 5: first within at x = 15 (t = 15 s), the straight-line time to the radius is
    15 s (ratio 1); it ends at x = 18 (2 m away). A path that never comes within has None."""
    from optsample.experiments.baselines import seek_metrics

    t = np.arange(19.0)
    c = np.column_stack([t, np.zeros_like(t)])
    m = seek_metrics(c, t, np.array([20.0, 0.0]), 5.0, 1.0)
    assert m == {"reached": True, "time_to_source_s": 15.0, "time_over_straight": 1.0,
                 "final_distance_m": 2.0}
    m = seek_metrics(c[:10], t[:10], np.array([20.0, 0.0]), 5.0, 1.0)
    assert m["reached"] is False and m["time_to_source_s"] is None and m["time_over_straight"] is None
