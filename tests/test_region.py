"""Tests of optsample.world.region: point-in-region, signed distance, wall polygons, rasterising.

Oracles are analytic shapes (rectangle, L-shape, a room with an interior wall) evaluated on seeded
random points; points within ``EPS`` of a boundary are dropped, because the docstring of the
ray-casting test lets points on an edge go either way.
"""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.world.region import Region, rectangle_polygon, segment_polygon

EPS = 1e-9


def _rect_inside(pts, x0, y0, x1, y1):
    return (pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1)


def _rect_boundary_dist(pts, x0, y0, x1, y1):
    """Analytic Euclidean distance from points to the boundary of the rectangle."""
    dx_out = np.maximum.reduce([x0 - pts[:, 0], np.zeros(len(pts)), pts[:, 0] - x1])
    dy_out = np.maximum.reduce([y0 - pts[:, 1], np.zeros(len(pts)), pts[:, 1] - y1])
    outside = np.hypot(dx_out, dy_out)
    inside = np.minimum.reduce(
        [pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]]
    )
    return np.where(_rect_inside(pts, x0, y0, x1, y1), inside, outside)


def _random_points(rng, n, lo, hi):
    return rng.uniform(lo, hi, size=(n, 2))


# ------------------------------------------------------------------ contains


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contains_rectangle_matches_analytic(seed):
    """Oracle: the analytic indicator x0 < x < x1, y0 < y < y1 of an axis-aligned rectangle."""
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(-3, 3, size=2)
    w, h = rng.uniform(0.5, 5, size=2)
    region = Region.rectangle(w, h, origin=(x0, y0))
    pts = _random_points(rng, 4000, min(x0, y0) - 2, max(x0 + w, y0 + h) + 2)
    keep = _rect_boundary_dist(pts, x0, y0, x0 + w, y0 + h) > EPS
    pts = pts[keep]
    expected = _rect_inside(pts, x0, y0, x0 + w, y0 + h)
    assert expected.any() and (~expected).any()
    np.testing.assert_array_equal(region.contains(pts), expected)


def test_contains_l_shape_matches_analytic():
    """Oracle: an L-shape is the union of [0,4]x[0,1] and [0,1]x[0,3] (analytic indicator);
    vertex order (clockwise vs counter-clockwise) must not matter (property)."""
    rng = np.random.default_rng(3)
    poly = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    pts = _random_points(rng, 5000, -1, 5)
    d = np.minimum(_rect_boundary_dist(pts, 0, 0, 4, 1), _rect_boundary_dist(pts, 0, 0, 1, 3))
    pts = pts[d > EPS]
    expected = _rect_inside(pts, 0, 0, 4, 1) | _rect_inside(pts, 0, 0, 1, 3)
    # the notch [1,4]x[1,3] is outside: make sure the sample hits it
    assert (_rect_inside(pts, 1, 1, 4, 3)).sum() > 100
    np.testing.assert_array_equal(Region(poly).contains(pts), expected)
    np.testing.assert_array_equal(Region(poly[::-1]).contains(pts), expected)


def _room_with_wall():
    """10 x 6 m room with a 0.2 m thick wall on x = 5 from y = 0 to y = 4 (opening 4..6 m)."""
    wall = segment_polygon((5.0, 0.0), (5.0, 4.0), 0.2)
    return Region.rectangle(10.0, 6.0, walls=[wall])


def test_contains_room_with_interior_wall_matches_analytic():
    """Oracle: free = inside [0,10]x[0,6] and outside the wall rectangle [4.9,5.1]x[-0.1,4.1]
    (segment_polygon's docstring: thickness/2 either side and past each end)."""
    rng = np.random.default_rng(4)
    region = _room_with_wall()
    pts = _random_points(rng, 6000, -1, 11)
    # oversample the neighbourhood of the wall
    near = np.column_stack([rng.uniform(4.5, 5.5, 3000), rng.uniform(-0.5, 6.5, 3000)])
    pts = np.vstack([pts, near])
    d = np.minimum(
        _rect_boundary_dist(pts, 0, 0, 10, 6), _rect_boundary_dist(pts, 4.9, -0.1, 5.1, 4.1)
    )
    pts = pts[d > EPS]
    expected = _rect_inside(pts, 0, 0, 10, 6) & ~_rect_inside(pts, 4.9, -0.1, 5.1, 4.1)
    assert _rect_inside(pts, 4.9, 0, 5.1, 4.1).sum() > 100
    np.testing.assert_array_equal(region.contains(pts), expected)
    # a single (2,) point is accepted too
    assert region.contains(np.array([5.0, 5.0])).tolist() == [True]
    assert region.contains(np.array([5.0, 2.0])).tolist() == [False]


# ------------------------------------------------------------------ signed distance


@pytest.mark.parametrize("seed", [0, 1])
def test_signed_distance_rectangle_matches_analytic(seed):
    """Oracle: analytic distance to the rectangle's boundary, + inside and - outside."""
    rng = np.random.default_rng(10 + seed)
    x0, y0 = rng.uniform(-2, 2, size=2)
    w, h = rng.uniform(1, 4, size=2)
    region = Region.rectangle(w, h, origin=(x0, y0))
    pts = _random_points(rng, 3000, min(x0, y0) - 2, max(x0 + w, y0 + h) + 2)
    d = _rect_boundary_dist(pts, x0, y0, x0 + w, y0 + h)
    sign = np.where(_rect_inside(pts, x0, y0, x0 + w, y0 + h), 1.0, -1.0)
    keep = d > EPS
    np.testing.assert_allclose(
        region.signed_distance(pts[keep]), (sign * d)[keep], rtol=0, atol=1e-12
    )


def _local_frame_wall_signed_dist(pts, p0, p1, t):
    """Analytic signed distance to a thick segment (rectangle, + outside) in its own frame."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    length = np.hypot(*(p1 - p0))
    u_hat = (p1 - p0) / length
    v_hat = np.array([-u_hat[1], u_hat[0]])
    rel = pts - p0
    loc = np.column_stack([rel @ u_hat + t / 2, rel @ v_hat + t / 2])
    d = _rect_boundary_dist(loc, 0.0, 0.0, length + t, t)
    return np.where(_rect_inside(loc, 0.0, 0.0, length + t, t), -d, d)


def test_signed_distance_diagonal_wall_matches_analytic():
    """Oracle: in free space the signed distance is min(distance to the outer boundary,
    distance to the wall rectangle) computed analytically in the wall's own (rotated) frame;
    inside the wall it is minus the distance to the wall's nearest edge (single wall: exact)."""
    rng = np.random.default_rng(20)
    p0, p1, t = (1.0, 1.5), (6.0, 4.0), 0.3
    region = Region.rectangle(8.0, 6.0, walls=[segment_polygon(p0, p1, t)])
    pts = np.vstack(
        [_random_points(rng, 3000, 0.0, 8.0), rng.normal([3.5, 2.75], 0.5, size=(2000, 2))]
    )
    pts = pts[_rect_inside(pts, 0, 0, 8, 6)]
    d_outer = _rect_boundary_dist(pts, 0, 0, 8, 6)
    s_wall = _local_frame_wall_signed_dist(pts, p0, p1, t)
    keep = (np.abs(s_wall) > EPS) & (d_outer > EPS)
    pts, d_outer, s_wall = pts[keep], d_outer[keep], s_wall[keep]
    expected = np.where(s_wall > 0, np.minimum(d_outer, s_wall), -np.minimum(d_outer, -s_wall))
    assert (s_wall < 0).sum() > 50
    np.testing.assert_allclose(region.signed_distance(pts), expected, rtol=0, atol=1e-12)


def test_signed_distance_sign_and_lipschitz():
    """Properties: sign(signed_distance) agrees with contains, and a distance function is
    1-Lipschitz: |d(p) - d(q)| <= |p - q| for random pairs (room with an interior wall)."""
    rng = np.random.default_rng(30)
    region = _room_with_wall()
    p = _random_points(rng, 3000, -1, 11)
    q = p + rng.normal(0, 0.3, size=p.shape)
    dp, dq = region.signed_distance(p), region.signed_distance(q)
    nz = np.abs(dp) > EPS
    np.testing.assert_array_equal(dp[nz] > 0, region.contains(p)[nz])
    assert np.all(np.abs(dp - dq) <= np.linalg.norm(p - q, axis=1) + 1e-12)


def test_signed_distance_overlapping_walls_exact_outside_lower_bound_inside():
    """Oracle: a cross of two overlapping walls A = [2,5]x[2,3], B = [3,4]x[1,4] in a 7 x 5 room.
    In free space the distance to the union is min(dist to A, dist to B) (analytic, exact per the
    docstring). Inside the walls the docstring promises only a lower bound of the depth: the
    depth to the union's boundary is brute-forced on <= 2.5 mm samples of the union's edges (the
    sampled depth exceeds the true one by <= 1.25 mm, slack of the check); at the
    centre (3.5, 2.5) the bound is strict (0.5 vs the reflex corners at sqrt(0.5) ~ 0.707)."""
    A, B = (2.0, 2.0, 5.0, 3.0), (3.0, 1.0, 4.0, 4.0)
    region = Region.rectangle(7.0, 5.0, walls=[rectangle_polygon(*A), rectangle_polygon(*B)])
    rng = np.random.default_rng(40)
    pts = _random_points(rng, 2500, 0.0, 7.0)
    pts = pts[pts[:, 1] < 5.0]
    d_outer = _rect_boundary_dist(pts, 0, 0, 7, 5)
    dA, dB = _rect_boundary_dist(pts, *A), _rect_boundary_dist(pts, *B)
    in_wall = _rect_inside(pts, *A) | _rect_inside(pts, *B)
    keep = (np.minimum.reduce([d_outer, dA, dB]) > EPS) & (d_outer > EPS)
    pts, d_outer, dA, dB, in_wall = pts[keep], d_outer[keep], dA[keep], dB[keep], in_wall[keep]
    sd = region.signed_distance(pts)
    free = ~in_wall
    np.testing.assert_allclose(sd[free], np.minimum.reduce([d_outer, dA, dB])[free], atol=1e-12)
    # brute-force union boundary: sample every wall edge, keep samples not inside the other wall
    t = np.linspace(0.0, 1.0, 1201)[:, None]
    samples = []
    for own, other in ((A, B), (B, A)):
        poly = rectangle_polygon(*own)
        for k in range(4):
            seg = poly[k] + t * (poly[(k + 1) % 4] - poly[k])
            samples.append(seg[~_rect_inside(seg, *other)])
    boundary = np.vstack(samples)
    inner = pts[in_wall]
    depth = np.min(np.linalg.norm(inner[:, None, :] - boundary[None, :, :], axis=2), axis=1)
    assert len(inner) > 100
    assert np.all(sd[in_wall] < 0)
    assert np.all(-sd[in_wall] <= depth + 1e-12)
    centre = region.signed_distance(np.array([[3.5, 2.5]]))[0]
    assert centre == pytest.approx(-0.5, abs=1e-12)
    assert np.sqrt(0.5) - (-centre) > 0.2


# ------------------------------------------------------------------ polygon builders


def test_rectangle_polygon_is_ccw_with_corners():
    """Oracle: the docstring -- four corners of [x0,x1]x[y0,y1], counter-clockwise (shoelace
    area = +(x1-x0)(y1-y0))."""
    p = rectangle_polygon(-1.0, 2.0, 3.0, 2.5)
    assert sorted(map(tuple, p.tolist())) == sorted([(-1, 2), (3, 2), (3, 2.5), (-1, 2.5)])
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    assert area == pytest.approx(4.0 * 0.5, rel=1e-15)


def test_segment_polygon_geometry():
    """Oracle: the docstring -- a rectangle of side lengths (L + t, t) centred on the segment's
    midpoint with its long side parallel to p1 - p0 (edge lengths, midpoint, dot products)."""
    p0, p1, t = np.array([0.5, -1.0]), np.array([3.5, 3.0]), 0.4
    poly = segment_polygon(p0, p1, t)
    edges = np.roll(poly, -1, axis=0) - poly
    lengths = np.linalg.norm(edges, axis=1)
    L = np.hypot(*(p1 - p0))
    np.testing.assert_allclose(np.sort(lengths), [t, t, L + t, L + t], atol=1e-12)
    np.testing.assert_allclose(poly.mean(axis=0), (p0 + p1) / 2, atol=1e-12)
    np.testing.assert_allclose(np.sum(edges * np.roll(edges, -1, axis=0), axis=1), 0, atol=1e-12)
    long_edge = edges[np.argmax(lengths)]
    cross = long_edge[0] * (p1 - p0)[1] - long_edge[1] * (p1 - p0)[0]
    assert abs(cross) < 1e-12


# ------------------------------------------------------------------ rasterise


def test_rasterise_free_cells_are_contains_at_centres():
    """Oracle: Region.rasterise's docstring -- a cell is free iff its centre is free, checked
    against contains at the centres, which the wall test above pins to the analytic shape."""
    region = _room_with_wall()
    grid = region.rasterise(0.1)
    xc, yc = grid.cell_centres()
    X, Y = np.meshgrid(xc, yc)
    free = region.contains(np.column_stack([X.ravel(), Y.ravel()])).reshape(grid.shape)
    assert grid.shape == (60, 100)
    np.testing.assert_array_equal(grid.free, free)
    np.testing.assert_allclose(grid.origin, [0.0, 0.0])


def test_rasterise_too_thin_wall_and_closed_opening_raise():
    """Oracle: rasterise's docstring -- a wall that covers no cell centre, or a grid that merges
    an opening away (more pieces than 4x finer), raises ConfigError."""
    thin = Region.rectangle(10.0, 6.0, walls=[segment_polygon((5.05, 0.0), (5.05, 4.0), 0.02)])
    with pytest.raises(ConfigError, match="walls\\[0\\]"):
        thin.rasterise(0.5)
    # two walls leave a 0.3 m gap at y in [2.85, 3.15]; a 1 m grid closes it
    walls = [rectangle_polygon(4.4, 0.0, 5.6, 2.85), rectangle_polygon(4.4, 3.15, 5.6, 6.0)]
    gap = Region.rectangle(10.0, 6.0, walls=walls)
    with pytest.raises(ConfigError, match="opening"):
        gap.rasterise(1.0)
    gap.rasterise(0.05)  # fine enough: no error


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "make",
    [
        lambda: rectangle_polygon(1.0, 0.0, 1.0, 2.0),
        lambda: rectangle_polygon(0.0, 2.0, 1.0, 1.0),
        lambda: segment_polygon((0, 0), (1, 1), 0.0),
        lambda: segment_polygon((0, 0), (1, 1), -0.1),
        lambda: segment_polygon((1, 1), (1, 1), 0.1),
        lambda: Region(np.zeros((2, 2))),
        lambda: Region(np.zeros((4, 3))),
        lambda: Region(np.array([[0, 0], [1, 0], [np.nan, 1]])),
        lambda: Region(np.array([[0, 0], [1, 1], [2, 2]])),
        lambda: Region(rectangle_polygon(0, 0, 1, 1), (np.zeros((2, 2)),)),
        lambda: Region.rectangle(0.0, 1.0),
        lambda: Region.rectangle(1.0, -1.0),
        lambda: Region.rectangle(1.0, 1.0).rasterise(0.0),
        lambda: Region.rectangle(1.0, 1.0).rasterise(float("nan")),
        lambda: Region.rectangle(1.0, 1.0).rasterise(1.5),
        lambda: Region.rectangle(1.0, 1.0).contains(np.zeros((3, 3))),
        lambda: Region.rectangle(1.0, 1.0).signed_distance(np.zeros(3)),
    ],
)
def test_bad_input_raises_config_error(make):
    """Oracle: house rule -- bad user input raises ConfigError (a ValueError) with a message."""
    with pytest.raises(ConfigError) as info:
        make()
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert msg and "\n" not in msg


def test_non_finite_point_raises_config_error():
    """Oracle: house rule -- a NaN coordinate is bad user input and should raise ConfigError."""
    region = Region.rectangle(1.0, 1.0)
    with pytest.raises(ConfigError):
        region.signed_distance(np.array([[np.nan, 0.5]]))
