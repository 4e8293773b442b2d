"""The third Problem 2 room (studies/problem2_room3.yaml): valid, different from rooms 1 and 2, and
every start reachable; cheap checks (no flow is solved here; the --quick run takes minutes)."""

from __future__ import annotations

import numpy as np

from optsample.study import load_study
from optsample.world.flow import boundary_segment
from optsample.world.rooms import resolve_room, room_defaults, room_geometry


def test_room3_validates_and_differs_from_rooms_1_and_2():
    """Oracle: properties. The study loads (strict keys, room validated); its geometry, inlets and
    outlets are none of rooms 1-2's; the source inlet is on the floor (a jet along +y, not +x);
    each opening spans at least 2 flow cells (the flow resolves a profile across it)."""
    study = load_study("problem2_room3")
    room = resolve_room(study.config["room"])
    for n in (1, 2):
        other = room_defaults(n)
        for key in ("walls", "inlets", "outlets"):
            assert room[key] != other[key]
        assert (room["width"], room["height"]) != (other["width"], other["height"])
    src = next(i for i in room["inlets"] if i["concentration"] > 0)
    assert src["p0"][1] == src["p1"][1] == 0.0
    _, grid = room_geometry(room)
    for group in ("inlets", "outlets"):
        for item in room[group]:
            boundary_segment(grid, item["p0"], item["p1"], item["name"], min_cells=2)


def test_room3_starts_are_free_and_connected_to_the_source():
    """Oracle: properties of the no-fly grid the experiment builds (walls rasterised at
    no_fly.grid_spacing_m, inflated by no_fly.margin_m): every start lies in free space, and in
    the same 4-connected free piece as the free cell nearest the source inlet (A* can reach it)."""
    from scipy import ndimage

    cfg = load_study("problem2_room3").config
    room = resolve_room(cfg["room"])
    region, _ = room_geometry(room)
    no_fly = region.rasterise(cfg["no_fly"]["grid_spacing_m"]).inflate(cfg["no_fly"]["margin_m"])
    starts = np.array(cfg["starts"], dtype=float)
    assert no_fly.is_free(starts).all()
    labels, _ = ndimage.label(no_fly.free)
    free = np.argwhere(no_fly.free)
    src = next(i for i in room["inlets"] if i["concentration"] > 0)
    centre = 0.5 * (np.array(src["p0"]) + np.array(src["p1"]))
    cells = no_fly.cell_to_world(free)
    near = free[np.argmin(np.linalg.norm(cells - centre, axis=1))]
    for s in starts:
        cell = free[np.argmin(np.linalg.norm(cells - s, axis=1))]
        assert labels[tuple(cell)] == labels[tuple(near)]
