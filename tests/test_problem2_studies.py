"""The bundled Problem 2 studies, in their --quick form, on the computed rooms (flow + plume from
optsample.world.rooms, cached on disk under a temporary folder here)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _geometry import segments_touch_cells
from _quick_studies import quick_study

from optsample.experiments import problem2
from optsample.study import load_study


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("OPTSAMPLE_CACHE", str(tmp_path_factory.getbasetemp() / "room_cache"))


@pytest.mark.slow  # each quick study: 11 strategies x 120 steps, about 40 s
@pytest.mark.parametrize("name", ["problem2_room1", "problem2_room2"])
def test_bundled_study_quick_form_runs(name, tmp_path_factory):
    """Oracle: properties. The quick form of the bundled study validates and runs every strategy
    it names; every run reports the issue's numbers with consistent values (success <=> final
    distance <= R; a time to source only when reached, and then a path ratio; switches only for
    switching variants; fits only for model-based strategies); no sensor sample lies in a wall
    and no centre step in the no-fly zone; results.json is valid JSON; one figure per start."""
    # the STE alone takes 1-2.5 min a --quick mission (its backward runs): left out here; its
    # run through run_one is tested in test_baselines.py
    cfg, tmp_path, res = quick_study(tmp_path_factory, name, drop=("ste",))
    json.loads((tmp_path / "results.json").read_text())
    R = cfg["success"]["radius_m"]
    assert [r["strategy"] for r in res["runs"]] == cfg["strategies"]
    assert (tmp_path / "paths_start0_seed0.png").exists()
    for r in res["runs"]:
        for key in ("success", "time_to_source_s", "path_length_m", "path_ratio",
                    "final_distance_m", "n_switches", "fits_failed"):
            assert key in r
        assert r["success"] == (r["final_distance_m"] <= R)
        assert (r["time_to_source_s"] is None) == (r["path_ratio"] is None)
        assert r["sensor_samples_in_walls"] == 0 and r["centre_steps_in_no_fly"] == 0
        if not r["strategy"].startswith("switching"):
            assert r["n_switches"] == 0
        if r["strategy"] in problem2.BASELINES:
            assert r["n_fits"] == 0 and r["fits_failed"] == 0
        else:
            assert r["n_fits"] == cfg["mission"]["steps"] // cfg["fit"]["every"]
    assert np.allclose(res["field_maximum"][0], 2.0)  # the contaminated inlet's cell, x = 2 m
    assert "estimation-diffusion" in problem2.summary(res)
    _assert_readme_claims(res["runs"])


def _assert_readme_claims(runs: list[dict]) -> None:
    """The README's qualitative Problem 2 claims, as far as the quick form (one start, (140, 20)
    downstream beside the outlet, 120 steps) can support them. Oracle: the success definition
    (the centre ends within success.radius_m of the field's maximum) and the fit counts.

    * estimation alone does not reach the source (README: 0-1 of 8 starts): no estimation-* run
      succeeds here (measured: 0 of 4 in each room);
    * switching reaches it more often than estimation alone (README: 2-4 of 8 against 0-1):
      more switching-* runs succeed than estimation-* runs (measured with the trust-rule switch
      and four models: 3 of 4 in room 1, 4 of 4 in room 2);
    * but no more often than pure anemotaxis (README: anemotaxis 4 of 8): no switching run
      succeeds where anemotaxis from the same start fails;
    * the impulse and continuous-source local models do not fit the ventilated plume, most fits
      fail (README): over every model-based run, more than half the fits failed (measured: 59
      of 96 in room 1, 60 of 96 in room 2, the surrogate's runs included).

    Not supported by the quick form: the success counts over the 8 starts, and room 2's failure
    from the starts in the bay fed by the clean inlet (the quick start is not in that bay);
    those need the full studies."""
    by = {r["strategy"]: r for r in runs}
    est = [r for s, r in by.items() if s.startswith("estimation-")]
    sw = [r for s, r in by.items() if s.startswith("switching-")]
    assert est and sw and "anemotaxis" in by
    assert not any(r["success"] for r in est)
    assert sum(r["success"] for r in sw) > sum(r["success"] for r in est)
    if not by["anemotaxis"]["success"]:
        assert not any(r["success"] for r in sw)
    fitted = [r for r in runs if r["strategy"] not in problem2.BASELINES]
    n_fits = sum(r["n_fits"] for r in fitted)
    assert n_fits > 0 and sum(r["fits_failed"] for r in fitted) > 0.5 * n_fits


@pytest.mark.parametrize("room", [1, 2])
def test_no_agent_enters_a_wall_from_random_starts_in_the_rooms(room):
    """Oracle: property. In the computed rooms, from 5 random free starts each, for
    anemotaxis, chemotaxis and estimation-only seeking (toward random a-priori sources), the
    centre never lies in a no-fly cell and no sensor position, nor any straight sensor move
    between two samples, touches a wall cell of the room's own (flow) grid (a geometry test of its own,
    :func:`_geometry.segments_touch_cells`)."""
    study = load_study(f"problem2_room{room}", quick=True)
    cfg = study.config
    truth = problem2.room_truth(cfg["room"])
    walls = truth.planning_walls(cfg["no_fly"]["grid_spacing_m"])
    no_fly = walls.inflate(cfg["no_fly"]["margin_m"])
    rng = np.random.default_rng(room)
    free = np.argwhere(no_fly.free)
    for k in range(5):
        start = no_fly.cell_to_world(free[rng.integers(len(free))])[0]
        src = no_fly.cell_to_world(free[rng.integers(len(free))])[0]
        c = json.loads(json.dumps(cfg))
        c["models"]["diffusion"]["prior"].update(x0=float(src[0]), y0=float(src[1]))
        c["mission"]["steps"] = 100
        for strategy in ("anemotaxis", "chemotaxis", "estimation-diffusion"):
            out = problem2.run_one({"cfg": c, "strategy": strategy, "start": start.tolist(),
                                    "start_index": k, "seed": 0, "out": None, "truth": truth})
            path = out["_path"]
            assert no_fly.is_free(np.asarray(path["centre"])).all()
            s = np.asarray(path["sensors"])
            assert truth.walls.is_free(s.reshape(-1, 2)).all()
            moved = ~np.all(s[:-1] == s[1:], axis=2).reshape(-1)  # moves of zero length touch nothing
            a, b = s[:-1].reshape(-1, 2)[moved], s[1:].reshape(-1, 2)[moved]
            assert not segments_touch_cells(a, b, truth.walls).any()
