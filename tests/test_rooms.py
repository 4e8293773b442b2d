"""The two rooms of Problem 2 (optsample.world.rooms), their field and the on-disk cache."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.world.cache import config_key, load_or_compute
from optsample.world.field import Field
from optsample.world.rooms import (
    QUICK_T_END,
    build_room,
    cache_version,
    compute_room,
    resolve_room,
    room_defaults,
    room_field,
    validate_room,
)


def _short(n: int) -> dict:
    cfg = room_defaults(n)
    cfg["t_end"], cfg["snapshot_dt"] = 600.0, 60.0  # the geometry and flow in full, a short plume
    return cfg


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One cache folder for the module: each short room is computed once, then loaded."""
    return tmp_path_factory.mktemp("rooms")


@pytest.fixture(scope="module", params=[1, 2])
def room(request, cache):
    cfg = _short(request.param)
    return request.param, cfg, room_field(cfg, cache_dir=cache)


def test_room_defaults_are_valid_and_share_keys():
    """Oracle: the contract: both rooms' defaults pass validation with the same key set; room 2
    adds inlet A and outlet B to room 1 (Fig. 7.6)."""
    r1, r2 = room_defaults(1), room_defaults(2)
    validate_room(r1)
    validate_room(r2)
    assert set(r1) == set(r2)
    assert [i["name"] for i in r2["inlets"]] == ["contaminated", "A"]
    assert [o["name"] for o in r2["outlets"]] == ["outlet", "B"]
    assert r2["walls"] == r1["walls"]


def test_room_flow_is_divergence_free_and_conserves_mass(room, cache):
    """Oracle: incompressibility (discrete divergence < 1e-8 relative) and the flow's mass balance:
    the volume flux out of the outlets equals the inlets' speed x width (exact for the solver)."""
    n, cfg, field = room
    assert field.info["divergence"] < 1e-8
    # the face velocities compute_room stored for the fixture's field
    arrays, hit = load_or_compute("room", cfg, lambda: compute_room(cfg), version=cache_version(),
                                  directory=cache)
    assert hit
    u, v, h = arrays["u"], arrays["v"], cfg["spacing"]
    inflow = sum(i["speed"] * abs(i["p1"][1] - i["p0"][1] + i["p1"][0] - i["p0"][0])
                 for i in cfg["inlets"])
    # net volume flux out through the grid's edge: zero (what enters on the left leaves)
    net = h * (u[:, -1].sum() - u[:, 0].sum() + v[-1, :].sum() - v[0, :].sum())
    assert abs(net) < 1e-10 * inflow
    # all inlets are on the left edge: their inflow is the inlets' speed x width
    assert h * u[:, 0].sum() == pytest.approx(inflow, rel=1e-12)


def test_room_field_follows_field_protocol_and_interpolates(room):
    """Oracles: the Field protocol (isinstance); interpolation is exact at cell centres and at
    snapshot times, and linear in time (the value half-way between snapshots is their mean)."""
    n, cfg, field = room
    assert isinstance(field, Field)
    free = np.argwhere(field.occupancy.free)[::37]
    xy = field.occupancy.cell_to_world(free)
    t1, t2 = field.times[3], field.times[4]
    c1 = field.concentration(xy, t1)
    np.testing.assert_allclose(c1, field.c[3][free[:, 0], free[:, 1]], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(field.concentration(xy, 0.5 * (t1 + t2)),
                               0.5 * (c1 + field.concentration(xy, t2)), rtol=1e-12, atol=1e-15)
    w = field.wind(xy, t1)
    assert w.shape == (len(xy), 2)
    np.testing.assert_allclose(w, field.velocity[free[:, 0], free[:, 1]], atol=1e-15)


def test_room_plume_maximum_is_at_the_contaminated_inlet(room):
    """Oracle: the maximum principle: with one source and no interior sources, the largest
    concentration lies at the contaminated inlet (within one cell of its centre) and stays
    within [0, release concentration]."""
    n, cfg, field = room
    src = field.inlets["contaminated"]
    for t in (120.0, 600.0):
        m = field.maximum(t)
        assert field.occupancy.is_free(m[None, :])[0]
        assert np.linalg.norm(m - src) <= 1.5 * cfg["spacing"] + 1e-9
        assert 0 < field.maximum_value(t) <= 1.0 + 1e-9
    assert field.c.min() >= -1e-9
    np.testing.assert_allclose(field.source_position, src)
    # before the release has spread (t = 0: zero everywhere) the maximum is the inlet's cell
    assert np.linalg.norm(field.maximum(0.0) - src) <= cfg["spacing"]


def test_room_wind_enters_at_the_inlets(room):
    """Oracle: the boundary condition: next to each inlet the wind points into the room at about
    the inlet's speed (0.5 to 1.5 times, a cell-centre average of the inflow jet)."""
    n, cfg, field = room
    for inlet in cfg["inlets"]:
        p = field.inlets[inlet["name"]] + np.array([0.5 * cfg["spacing"], 0.0])
        w = field.wind(p[None, :], 0.0)[0]
        assert 0.5 * inlet["speed"] <= w[0] <= 1.5 * inlet["speed"]


def _trace_upwind(field, start, step=1.0, n_max=3000):
    """Follow the wind backwards (pure anemotaxis) until within 10 m of an inlet; the inlet's
    name, or None if the path stalls or leaves the room."""
    p = np.asarray(start, dtype=float)
    for _ in range(n_max):
        for name, q in field.inlets.items():
            if np.linalg.norm(p - q) < 10.0:
                return name
        w = field.wind(p[None, :], 0.0)[0]
        speed = np.linalg.norm(w)
        if speed < 1e-4 or not field.occupancy.is_free(p[None, :])[0]:
            return None
        p = p - step * w / speed
    return None


def test_upwind_leads_to_the_source_in_room1_and_to_clean_inlet_in_room2(cache):
    """Oracle: the rooms' purpose (Sec. 7.2): in room 1 anemotaxis from the outlet side traces
    back to the contaminated inlet; in room 2 (Fig. 7.6), from the lower left bay, it leads to the
    clean inlet A instead. A property of the computed wind, traced as a streamline upstream."""
    f1 = room_field(_short(1), cache_dir=cache)
    f2 = room_field(_short(2), cache_dir=cache)
    assert _trace_upwind(f1, (130.0, 30.0)) == "contaminated"
    assert _trace_upwind(f2, (130.0, 30.0)) == "contaminated"
    assert _trace_upwind(f2, (24.0, 40.0)) == "A"


def test_cache_hits_on_the_same_configuration(tmp_path, monkeypatch):
    """Oracle: the cache contract: the second call with an equal configuration loads the stored
    arrays (bit-identical, cache_hit); a changed value gives a new key; OPTSAMPLE_CACHE is used."""
    cfg = _short(1)
    cfg["t_end"], cfg["snapshot_dt"] = 60.0, 30.0
    monkeypatch.setenv("OPTSAMPLE_CACHE", str(tmp_path / "env"))
    a = room_field(cfg)
    b = room_field(cfg)
    assert not a.info["cache_hit"] and b.info["cache_hit"]
    np.testing.assert_array_equal(a.c, b.c)
    assert len(list((tmp_path / "env").glob("room-*.npz"))) == 1
    other = dict(cfg, diffusivity=0.25)
    assert config_key("room", cfg, "v") != config_key("room", other, "v")
    assert config_key("room", cfg, "v") == config_key("room", dict(cfg, width=160), "v")


def test_cache_recomputes_a_corrupt_file(tmp_path):
    """Oracle: robustness contract: an unreadable cache file is recomputed, not an error."""
    calls = []

    def compute():
        calls.append(1)
        return {"x": np.arange(3.0)}

    arr, hit = load_or_compute("t", {"a": 1}, compute, version="1", directory=tmp_path)
    (path,) = list(tmp_path.glob("t-*.npz"))
    path.write_bytes(b"not an npz")
    arr2, hit2 = load_or_compute("t", {"a": 1}, compute, version="1", directory=tmp_path)
    assert (hit, hit2, len(calls)) == (False, False, 2)
    np.testing.assert_array_equal(arr2["x"], arr["x"])


def test_inlet_not_on_boundary_is_config_error():
    """Oracle: the contract (bad input): an inlet inside the room is a ConfigError naming it."""
    cfg = room_defaults(1)
    cfg["inlets"][0]["p0"], cfg["inlets"][0]["p1"] = [20.0, 120.0], [20.0, 136.0]
    with pytest.raises(ConfigError, match=r"inlets\[0\] must lie on the outer boundary"):
        room_field(cfg, use_cache=False)


def test_grid_too_coarse_for_wall_opening_is_config_error():
    """Oracle: the contract (bad input): a 3 m gap between a wall and the ceiling closes on an 8 m
    grid (free space falls apart, Region.rasterise), and a 16 m outlet at 10 m cells opens onto
    one cell only."""
    cfg = room_defaults(1)
    cfg["walls"][0] = [50.0, 0.0, 62.0, 157.0]
    cfg["spacing"] = 8.0
    with pytest.raises(ConfigError, match="too coarse"):
        room_field(cfg, use_cache=False)
    cfg = room_defaults(1)
    cfg["spacing"] = 10.0
    with pytest.raises(ConfigError, match="refine the grid"):
        room_field(cfg, use_cache=False)


@pytest.mark.parametrize("key, value, match", [
    ("viscosity", -1.0, r"room.viscosity must be > 0"),
    ("scheme", "quick", r"room.scheme must be one of"),
    ("walls", [[10.0, 0.0, 5.0, 20.0]], r"room.walls\[0\] must have x_max > x_min"),
    ("outlets", [], r"room.outlets must list at least one outlet"),
    ("spacinng", 4.0, r"room.spacinng is not a room key"),
])
def test_bad_room_values_are_config_errors(key, value, match):
    """Oracle: the contract (bad input raises ConfigError naming the field and the value)."""
    cfg = room_defaults(1)
    cfg[key] = value
    with pytest.raises(ConfigError, match=match):
        validate_room(cfg)


def test_resolve_room_preset_overrides_and_quick():
    """Oracle: the contract of the short form: ``preset`` + overrides equals the defaults with
    those keys replaced; ``quick`` caps t_end at QUICK_T_END; the result validates."""
    full = resolve_room({"preset": 2, "diffusivity": 0.25})
    expected = room_defaults(2)
    expected["diffusivity"] = 0.25
    assert full == expected
    q = resolve_room({"preset": 1, "quick": True})
    assert q["t_end"] == min(room_defaults(1)["t_end"], QUICK_T_END)
    assert resolve_room(room_defaults(1)) == room_defaults(1)


@pytest.mark.parametrize("cfg, match", [
    ({}, r"room must set preset"),
    ({"preset": 3}, r"room.preset must be 1 or 2, got 3"),
    ({"preset": 1, "viscosty": 0.1}, r"room.viscosty is not a room key"),
    ({"preset": 1, "quick": "yes"}, r"room.quick must be true or false"),
])
def test_resolve_room_bad_input_is_config_error(cfg, match):
    """Oracle: the contract (bad input raises ConfigError naming the field and the value)."""
    with pytest.raises(ConfigError, match=match):
        resolve_room(cfg)


def test_build_room_gives_field_and_walls(tmp_path):
    """Oracle: the contract used by experiments.problem2: ``walls`` is the field's occupancy
    grid, ``maximum()`` defaults to the last snapshot, and a preset hits the same cache entry as
    the full configuration it stands for."""
    cfg = {"preset": 1, "t_end": 60.0, "snapshot_dt": 30.0}
    built = build_room(cfg, cache_dir=tmp_path)
    assert built.walls is built.field.occupancy
    np.testing.assert_array_equal(built.field.maximum(), built.field.maximum(built.field.times[-1]))
    again = build_room(built.config, cache_dir=tmp_path)
    assert again.field.info["cache_hit"]
