"""Low-pass reference (6.9)-(6.11) through waypoints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.planning.reference import LowPassReference

WAYPOINTS = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 8.0], [-3.0, 12.0]])


def test_velocity_matches_finite_difference_of_position():
    """Oracle: second method. Central differences of q_d(t) (h = 1e-5 s) against the corrected
    (6.11) away from the switching instants (where the velocity jumps)."""
    ref = LowPassReference(WAYPOINTS, tau=3.0, advance_radius=0.5)
    h = 1e-5
    for t in np.linspace(0.01, 40.0, 400):
        if np.min(np.abs(ref.segment_t0 - t)) < 10 * h:
            continue
        fd = (ref.position(t + h) - ref.position(t - h)) / (2 * h)
        assert np.allclose(ref.velocity(t), fd, rtol=1e-6, atol=1e-7)


def test_single_segment_is_the_filtered_step():
    """Oracle: analytic (6.10): a step through 1/(tau s + 1) reaches 1 - e^-1 of the way at
    t = tau, starting with slope (p1 - p0)/tau."""
    p0, p1 = np.array([1.0, 2.0]), np.array([5.0, -2.0])
    ref = LowPassReference(np.array([p0, p1]), tau=2.0, advance_radius=0.1, t_start=4.0)
    assert np.allclose(ref.position(4.0), p0)
    assert np.allclose(ref.position(6.0), p0 + (p1 - p0) * (1 - math.exp(-1)))
    assert np.allclose(ref.velocity(4.0), (p1 - p0) / 2.0)
    assert np.allclose(ref.position(1e3), p1)
    assert np.allclose(ref.position(0.0), p0) and np.allclose(ref.velocity(0.0), 0.0)


def test_switching_rule_continuous_position_and_radius():
    """Oracle: property. At each switch the reference is within advance_radius of the waypoint it
    leaves, the position is continuous, and it ends at the last waypoint."""
    r = 0.5
    ref = LowPassReference(WAYPOINTS, tau=3.0, advance_radius=r)
    assert len(ref.segment_t0) == len(WAYPOINTS) - 1
    for k, ts in enumerate(ref.segment_t0[1:], start=1):
        before, after = ref.position(ts - 1e-9), ref.position(ts)
        assert np.linalg.norm(before - after) < 1e-6
        assert np.linalg.norm(after - WAYPOINTS[k]) == pytest.approx(r, rel=1e-9)
    assert np.linalg.norm(ref.position(ref.t_last_segment + 60 * 3.0) - WAYPOINTS[-1]) < 1e-9


def test_bad_input_is_config_error():
    """Oracle: property. Non-positive tau or radius, or malformed waypoints, raise ConfigError."""
    with pytest.raises(ConfigError, match="tau"):
        LowPassReference(WAYPOINTS, tau=0.0, advance_radius=1.0)
    with pytest.raises(ConfigError, match="advance_radius"):
        LowPassReference(WAYPOINTS, tau=1.0, advance_radius=-1.0)
    with pytest.raises(ConfigError, match="waypoints"):
        LowPassReference(np.zeros((3, 3)), tau=1.0, advance_radius=1.0)
