"""Missions that share their first steps (optsample.mission.SharedPrefix): a greedy mission that
resumes from the state its lawnmower twin saved at the first trusted fit gives the log of a full
greedy run. Oracle: a second method, the same mission run from step 0."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.experiments import problem1
from optsample.mission import SharedPrefix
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


def _arrays_equal(a, b) -> list[str]:
    la, lb = a.as_arrays(), b.as_arrays()
    return [k for k in lb if k not in TIMINGS and not np.array_equal(
        np.asarray(la[k]), np.asarray(lb[k]), equal_nan=np.asarray(lb[k]).dtype.kind in "fc")]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("prefix")
    cfg = _cfg()
    start, seed = cfg["starts"][0], 0
    save = problem1.prefix_for(cfg, "lawnmower", start, seed, folder)
    resume = problem1.prefix_for(cfg, "greedy", start, seed, folder)
    _, lawn = problem1.simulate(cfg, "lawnmower", start, seed, shared_prefix=save)
    saved = sorted(p.name for p in folder.iterdir())
    b, resumed = problem1.simulate(cfg, "greedy", start, seed, shared_prefix=resume)
    _, full = problem1.simulate(cfg, "greedy", start, seed)
    return {"cfg": cfg, "lawn": lawn, "resumed": resumed, "full": full, "saved": saved,
            "switched": b["planner"].switched_at, "folder": folder}


def test_the_lawnmower_saves_its_state_at_the_first_trusted_step(runs):
    """Property: one file, written because the fit was trusted within the mission."""
    assert runs["lawn"].trusted.any(), "the shortened mission must reach the hand-over"
    assert len(runs["saved"]) == 1 and runs["saved"][0].startswith("prefix_")


def test_resumed_greedy_log_equals_a_full_run(runs):
    """Oracle: the full greedy mission from step 0; every logged array equal, timings aside."""
    assert runs["switched"] is not None
    assert _arrays_equal(runs["resumed"], runs["full"]) == []
    assert np.array_equal(runs["resumed"].final_theta, runs["full"].final_theta)
    assert len(runs["resumed"].fits) == len(runs["full"].fits)


def test_the_two_missions_agree_until_the_hand_over_and_part_after(runs):
    """Property: the lawnmower and greedy references are equal up to the switch step and not
    after it (the resume really is from the shared prefix, not from a second full run)."""
    k = runs["switched"]
    ref_l, ref_g = np.asarray(runs["lawn"].reference), np.asarray(runs["full"].reference)
    assert np.array_equal(ref_l[:k + 1], ref_g[:k + 1])
    assert not np.array_equal(ref_l[k + 2:], ref_g[k + 2:])


def test_a_foreign_or_broken_file_means_a_full_run(runs, tmp_path):
    """Property: a file that is not a prefix (garbage, another format) is ignored: the mission
    runs from step 0 and gives the full run's log."""
    cfg = runs["cfg"]
    start = cfg["starts"][0]
    share = problem1.prefix_for(cfg, "greedy", start, 0, tmp_path)
    with open(share.path, "wb") as fh:
        fh.write(b"not a pickle")
    _, log = problem1.simulate(cfg, "greedy", start, 0, shared_prefix=share)
    assert _arrays_equal(log, runs["full"]) == []


def test_bad_role_is_a_config_error():
    """Oracle: the specification (one line naming the field, the value and the choices)."""
    with pytest.raises(ConfigError, match="shared_prefix.role must be 'save' or 'resume', got 'x'"):
        SharedPrefix("p", "x")


def test_strategies_without_a_role_share_nothing(tmp_path):
    """Property: only the lawnmower (save) and greedy (resume) missions get a prefix."""
    cfg = _cfg()
    assert problem1.prefix_for(cfg, "static", [20, 20], 0, tmp_path) is None
    assert problem1.prefix_for(cfg, "greedy", [20, 20], 0, None) is None
    a = problem1.prefix_for(cfg, "greedy", [20, 20], 0, tmp_path)
    b = problem1.prefix_for(cfg, "lawnmower", [20, 20], 0, tmp_path)
    c = problem1.prefix_for(cfg, "lawnmower", [20, 20], 1, tmp_path)
    assert (a.role, b.role) == ("resume", "save") and a.path == b.path != c.path
