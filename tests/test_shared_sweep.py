"""The default study's shared sweep (:func:`optsample.experiments.problem1.simulate_shared_sweep`):
greedy's mission continued from a snapshot of the lawnmower's run at its first trusted step gives
the log of greedy's full run. Oracle: a second method, each mission run from step 0."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from optsample.experiments import problem1
from optsample.study import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"

TIMINGS = {"fit_time_s", "plan_time_s", "fit_wall_time_s"}


def _cfg():
    """The default study's config, shortened: one start, 450 steps, and the hand-over at CRLB
    stds below 50 % so that the fit is trusted (and the missions part) within them."""
    cfg = problem1.quick(load_study(STUDIES / "problem1_table72.yaml").config)
    cfg["mission"]["steps"] = 450
    cfg["fit"]["trust_rel_std"] = 0.5
    cfg["output"] = {"figures": False, "logs": False, "animation": False}
    return cfg


def _differing(a, b) -> list[str]:
    la, lb = a.as_arrays(), b.as_arrays()
    return [k for k in lb if k not in TIMINGS and not np.array_equal(
        np.asarray(la[k]), np.asarray(lb[k]), equal_nan=np.asarray(lb[k]).dtype.kind in "fc")]


@pytest.fixture(scope="module")
def runs():
    cfg = _cfg()
    start, seed = cfg["starts"][0], 0
    (_, lawn), (b, shared) = problem1.simulate_shared_sweep(cfg, start, seed)
    _, full_lawn = problem1.simulate(cfg, "lawnmower", start, seed)
    _, full = problem1.simulate(cfg, "greedy", start, seed)
    return {"cfg": cfg, "lawn": lawn, "full_lawn": full_lawn, "shared": shared, "full": full,
            "switched": b["planner"].switched_at}


def test_greedy_from_the_snapshot_equals_a_full_run(runs):
    """Oracle: greedy's full mission from step 0; every logged array equal, timings aside, and
    the planner switched (the snapshot was taken, the missions parted)."""
    assert runs["lawn"].trusted.any(), "the shortened mission must reach the hand-over"
    assert runs["switched"] is not None
    assert _differing(runs["shared"], runs["full"]) == []
    assert np.array_equal(runs["shared"].final_theta, runs["full"].final_theta)
    assert len(runs["shared"].fits) == len(runs["full"].fits)
    assert runs["shared"].planner == "greedy"


def test_the_lawnmower_is_not_disturbed_by_the_snapshot(runs):
    """Oracle: the lawnmower's full mission run alone; the same log, timings aside."""
    assert _differing(runs["lawn"], runs["full_lawn"]) == []


def test_the_two_missions_agree_until_the_hand_over_and_part_after(runs):
    """Property: the lawnmower and greedy references are equal up to the switch step and not
    after it (greedy really goes on from the shared sweep with its own planner)."""
    k = runs["switched"]
    ref_l, ref_g = np.asarray(runs["lawn"].reference), np.asarray(runs["shared"].reference)
    assert np.array_equal(ref_l[:k + 1], ref_g[:k + 1])
    assert not np.array_equal(ref_l[k + 2:], ref_g[k + 2:])


def test_the_study_runs_each_pair_as_one_task():
    """Property (wiring): run_one of the shared-sweep strategy returns the lawnmower's and
    greedy's records, each the record of its strategy's own task (timings aside)."""
    cfg = _cfg()
    cfg["mission"]["steps"] = 40
    task = {"cfg": cfg, "strategy": problem1.SHARED_SWEEP, "start": [20.0, 20.0], "seed": 0,
            "keep_log": False}
    pair = problem1.run_one(task)["runs"]
    assert [r["strategy"] for r in pair] == ["lawnmower", "greedy"]
    for rec in pair:
        alone = problem1.run_one({**task, "strategy": rec["strategy"]})
        drop = {"wall_time_s", "fit_time_s", "plan_time_s"}
        assert {k: v for k, v in rec.items() if k not in drop} == \
            {k: v for k, v in alone.items() if k not in drop}
