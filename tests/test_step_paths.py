"""The mission's per-step shortcuts give the numbers of the general code they stand in for.

Oracles: the analytic plume's array-time path (the general arithmetic), ``Region.contains`` for the
centre's box test, and the recorder's spreading of rows for a log without dropouts.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from optsample.mission import move_centre, region_contains
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region


def test_single_time_plume_equals_the_array_time_path_bit_for_bit():
    """Oracle: ``concentration(xy, t * ones)`` (the masked array code), for random plumes of
    both normalisations, before and after the release, with a wind."""
    rng = np.random.default_rng(11)
    for norm in ("thesis", "physical"):
        for _ in range(400):
            f = ImpulsePlumeField(Dxx=rng.uniform(0.01, 1.0), Dyy=rng.uniform(0.01, 1.0),
                                  Dxy=rng.uniform(-0.005, 0.005), C0=rng.uniform(1e3, 1e7),
                                  x0=rng.uniform(0, 100), y0=rng.uniform(0, 100),
                                  t0=rng.uniform(-50, 50), velocity=(rng.normal(), rng.normal()),
                                  normalisation=norm)
            xy = rng.uniform(0, 160, (int(rng.integers(1, 9)), 2))
            t = float(rng.uniform(-60, 3000))
            np.testing.assert_array_equal(f.concentration(xy, t),
                                          f.concentration(xy, np.full(len(xy), t)))


CTRL = FormationController(Formation.square(6.0), CommunicationGraph.ring(4), gamma=1.0,
                           alpha=1.0, k=0.5, d=0.5, v_max=2.0, omega_max=3.0)
REGION = Region.rectangle(160.0, 160.0)


@settings(max_examples=300, deadline=None)
@given(cx=st.floats(-10, 170), cy=st.floats(-10, 170), vx=st.floats(-8, 8), vy=st.floats(-8, 8),
       heading=st.floats(-3.2, 3.2))
def test_box_test_of_the_centre_agrees_with_region_contains(cx, cy, vx, vy, heading):
    """Oracle: the first of (new, x only, y only) whose formation ``Region.contains`` holds,
    else the old centre — near the edges too (the walls of the box are where rounding matters)."""
    chi = np.array([80.0, 80.0])
    new = np.array([cx, cy]) + np.array([vx, vy]) * 1e-9  # also points a hair off the edge
    got, projected = move_centre(CTRL, REGION, chi, new, heading)
    rot = CTRL.formation.rotated_offsets(heading)
    want = chi
    for cand in (new, np.array([new[0], chi[1]]), np.array([chi[0], new[1]])):
        if region_contains(REGION, cand[None, :] + rot).all():
            want = cand
            break
    np.testing.assert_array_equal(got, want)
    assert projected == (want is not new)


def test_box_test_at_the_exact_edge():
    """Property: a formation touching the lower edge is inside (>=), one touching the upper edge
    is outside (<), as ``Region.contains`` says."""
    rot = CTRL.formation.rotated_offsets(0.0)
    lo = -rot.min(axis=0)  # the centre whose formation's lowest point is exactly 0
    got, projected = move_centre(CTRL, REGION, np.array([80.0, 80.0]), lo.copy(), 0.0)
    assert not projected and region_contains(REGION, lo[None, :] + rot).all()
    hi = 160.0 - rot.max(axis=0)
    got, projected = move_centre(CTRL, REGION, np.array([80.0, 80.0]), hi.copy(), 0.0)
    assert projected == (not region_contains(REGION, hi[None, :] + rot).all())
