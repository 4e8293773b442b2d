"""Problem 2 planners (optsample.planning.seek, anemotaxis, chemotaxis): their pieces, and missions
in a walled stand-in room in which no agent ever enters a wall or the no-fly zone.

The stand-in field (an analytic plume whose wind blows radially away from the source) is defined
here so that these tests do not depend on the CFD field; it only has to be a valid Field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from _geometry import segments_touch_cells

from optsample.errors import ConfigError
from optsample.mission import FitPolicy, PlanContext, mission
from optsample.models import plume_model
from optsample.planning.anemotaxis import (
    AnemotaxisPlanner,
    avoid_walls,
    check_free_start,
    free_segment,
    segment_cells,
)
from optsample.planning.astar import astar
from optsample.planning.chemotaxis import ChemotaxisPlanner, local_gradient
from optsample.planning.reference import LowPassReference
from optsample.planning.seek import FreeSpace, SourceSeeker, densify
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.occupancy import OccupancyGrid
from optsample.world.region import Region, segment_polygon

FORMATION = Formation.square(3.0)
MARGIN = 3.7  # formation radius 2.12 m + 1.5 m of tracking slack (measured below 1.7 m here)


@dataclass(frozen=True)
class StandInRoom:
    """Gaussian plume growing in time about ``source``; wind of 0.2 m/s radially away from it."""

    source: tuple[float, float] = (6.0, 25.0)
    width: float = 8.0

    def concentration(self, xy, t):
        xy = np.atleast_2d(xy)
        d2 = np.sum((xy - np.asarray(self.source)) ** 2, axis=1)
        return 100.0 * (1.0 - math.exp(-t / 50.0)) * np.exp(-d2 / (2 * self.width**2))

    def wind(self, xy, t):
        d = np.atleast_2d(xy) - np.asarray(self.source)
        return 0.2 * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)


def _room() -> Region:
    walls = [segment_polygon((20, 0), (20, 30), 1.0), segment_polygon((40, 50), (40, 20), 1.0)]
    return Region.rectangle(60.0, 50.0, walls)


@pytest.fixture(scope="module")
def grids():
    walls = _room().rasterise(1.0)
    return walls, walls.inflate(MARGIN)


def _controller() -> FormationController:
    return FormationController(FORMATION, CommunicationGraph.complete(4), gamma=1.0, alpha=0.5,
                               k=0.2, d=1.0, v_max=2.0, omega_max=1.0)


def _ctx(centre, *, t=0.0, theta=None, estimate=None, logdet=0.0, wind=(0.0, 0.0), q=None, y=None):
    n = FORMATION.n_agents
    centre = np.asarray(centre, dtype=float)
    q = np.zeros((0, 3)) if q is None else q
    y = np.zeros(0) if y is None else y
    th = np.zeros(7) if theta is None else np.asarray(theta, dtype=float)
    return PlanContext(t=t, step=0, centre=centre, heading=0.0, fleet=None,
                       sensor_xy=FORMATION.positions(centre, 0.0), q=q, y=y, theta_hat=th,
                       estimate=estimate, fim=np.eye(len(th)),
                       wind_at_agents=np.tile(np.asarray(wind, float), (n, 1)),
                       concentration_at_agents=np.zeros(n), logdet_fim=logdet)


# ------------------------------------------------------------------------------------ pieces
def test_free_space_projection_is_nearest_cell_of_the_centres_piece():
    """Oracle: second method, brute force over every cell of the piece (Euclidean distance in
    cells). A point in a wall, and a point in a sealed-off piece, both move to the nearest cell
    of the piece that contains the formation's centre; a free point of that piece is unchanged."""
    occ = np.zeros((20, 30), dtype=bool)
    occ[:, 15] = True           # splits the grid into a left and a right piece
    occ[5:8, 5:8] = True        # an obstacle in the left piece
    grid = OccupancyGrid((0.0, 0.0), 1.0, occ)
    space = FreeSpace(grid)
    centre = np.array([2.5, 2.5])
    lab = space.label_at(centre)
    cells = np.argwhere(space.labels == lab)
    for p in ([6.2, 6.7], [20.3, 10.1], [15.5, 3.2], [-4.0, 30.0]):
        got = space.project(np.array(p), centre)
        c = grid.world_to_cell(np.array(p))[0]
        c = np.clip(c, 0, np.array(occ.shape) - 1)
        d = np.hypot(*(cells - c).T)
        assert space.label_at(got) == lab
        assert np.hypot(*(grid.world_to_cell(got)[0] - c)) == pytest.approx(d.min())
    assert np.array_equal(space.project(np.array([10.2, 12.9]), centre), [10.2, 12.9])


def test_segment_cells_cover_every_touched_cell():
    """Oracle: second method. Dense sampling (20001 points) of each segment, every point counted
    in every closed cell it touches (edges and corners included), finds no cell the exact
    traversal misses; 400 random segments, a third of them with ends on the half-cell lattice
    (edges and corners) and some along grid lines."""
    grid = OccupancyGrid((-3.0, 2.0), 0.7, np.zeros((12, 12), dtype=bool))
    rng = np.random.default_rng(5)
    for k in range(400):
        a, b = rng.uniform(0, 12, 2), rng.uniform(0, 12, 2)
        if k % 3 == 0:
            a, b = np.round(a * 2) / 2, np.round(b * 2) / 2
        if k % 10 == 1:
            b[0] = a[0] = np.round(a[0])
        pa, pb = grid.origin + a * 0.7, grid.origin + b * 0.7
        got = {tuple(c) for c in segment_cells(grid, pa, pb)}
        pts = a + np.linspace(0.0, 1.0, 20001)[:, None] * (b - a)
        lo, hi = np.floor(pts - 1e-9).astype(int), np.floor(pts + 1e-9).astype(int)
        want = set()
        for cx in (lo[:, 0], hi[:, 0]):
            for cy in (lo[:, 1], hi[:, 1]):
                want |= set(zip(cy.tolist(), cx.tolist()))
        assert want <= got, (a, b, want - got)


def test_densify_bounds_pieces_and_keeps_points():
    """Oracle: property. No piece is longer than the bound, the original points are kept in order,
    and the total length is unchanged (the inserted points are on the pieces)."""
    w = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.5], [-3.0, 7.0]])
    d = densify(w, 1.3)
    lengths = np.hypot(*np.diff(d, axis=0).T)
    assert lengths.max() <= 1.3 + 1e-12
    assert sum(np.hypot(*np.diff(w, axis=0).T)) == pytest.approx(lengths.sum())
    idx = [int(np.flatnonzero(np.all(np.isclose(d, p), axis=1))[0]) for p in w]
    assert idx == sorted(idx)


@pytest.mark.parametrize("seed", range(8))
def test_seek_path_is_free_and_reference_speed_bounded(grids, seed):
    """Oracle: property, and second method for the length. Every straight piece of the waypoint
    path lies in free no-fly cells; it starts at the centre and ends at the (projected) target;
    its length is within 2 cells + 2 advance radii of the A* cost (the path follows A*'s cells);
    and the low-pass reference through it never asks for more than ``speed``: along a piece
    |qdot_d| = |p1 - p0| / tau * exp(-(t - t0)/tau) <= max_piece / tau + advance_radius / tau
    (6.11), which is ``speed``."""
    _, no_fly = grids
    rng = np.random.default_rng(seed)
    free = np.argwhere(no_fly.free)
    a, b = no_fly.cell_to_world(free[rng.choice(len(free), 2, replace=False)])
    a = a + rng.uniform(-0.45, 0.45, 2)
    seeker = SourceSeeker(no_fly, plume_model("diffusion-2d").param_names, speed=1.2, Ts=1.0,
                          tau=4.0, advance_radius=0.5)
    target = seeker.target_of(np.array([0, 0, 0, 0, b[0], b[1], 0]), a)
    w = seeker.path_to(a, target)
    assert np.allclose(w[0], a) and np.allclose(w[-1], target)
    for p, q in zip(w[:-1], w[1:]):
        assert free_segment(no_fly, p, q)
    ca, cb = no_fly.world_to_cell(a)[0], no_fly.world_to_cell(target)[0]
    opt = astar(no_fly.blocked, tuple(ca), tuple(cb), spacing=no_fly.spacing).cost
    length = np.hypot(*np.diff(w, axis=0).T).sum()
    assert abs(length - opt) <= 2 * no_fly.spacing + 2 * 0.5
    ref = LowPassReference(w, tau=4.0, advance_radius=0.5)
    ts = np.linspace(0, ref.t_last_segment + 20, 2000)
    speeds = np.array([np.hypot(*ref.velocity(t)) for t in ts])
    assert speeds.max() <= 1.2 * (1 + 1e-9)


def test_avoid_walls_slides_and_never_steps_into_blocked_cells(grids):
    """Oracle: property. A free direction is returned unchanged; a step straight into the no-fly
    zone is turned until its segment is free; the speed is kept."""
    _, no_fly = grids
    c = np.array([14.0, 20.0])  # left of the wall at x = 20, whose no-fly edge is near x = 15.5
    v, turn = avoid_walls(no_fly, c, np.array([0.0, -1.0]), 1.0)
    assert turn == 0.0 and np.allclose(v, [0.0, -1.0])
    v, turn = avoid_walls(no_fly, c, np.array([2.0, 0.0]), 1.0, lookahead_m=1.0)
    assert abs(turn) > 0 and np.hypot(*v) == pytest.approx(2.0)
    assert free_segment(no_fly, c, c + v * 1.0)


def test_anemotaxis_moves_against_uniform_wind(grids):
    """Oracle: analytic. In free space v = -speed * w / |w|."""
    _, no_fly = grids
    p = AnemotaxisPlanner(no_fly, speed=0.8, Ts=1.0)
    d = p.plan(_ctx([30.0, 10.0], wind=(0.3, -0.4)))
    assert d.mode == "anemotaxis" and np.allclose(d.velocity, [-0.48, 0.64])
    p.reset()
    assert p.plan(_ctx([30.0, 10.0], wind=(0.0, 0.0))).mode == "hold"


def test_local_gradient_recovers_a_linear_field():
    """Oracle: analytic. Samples of y = 3 + 0.5 x - 0.2 y + 0.1 t give g = (0.5, -0.2) exactly
    (zero residual, zero standard error)."""
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(0, 10, 20), rng.uniform(0, 10, 20), np.repeat([0.0, 1.0], 10)])
    y = 3 + 0.5 * q[:, 0] - 0.2 * q[:, 1] + 0.1 * q[:, 2]
    g, se, n = local_gradient(q, y, np.array([5.0, 5.0]), 1.0)
    assert np.allclose(g, [0.5, -0.2]) and np.all(se < 1e-8) and n == 20
    g, se, _ = local_gradient(q[:2], y[:2], np.zeros(2), 1.0)
    assert np.all(np.isinf(se))


def test_seeker_switches_on_j_min(grids):
    """Oracle: property of Sec. 6.2's rule. With J < J_min the mode is anemotaxis (upwind
    velocity), with J >= J_min it seeks the estimate; each change counts one switch."""
    _, no_fly = grids
    s = SourceSeeker(no_fly, plume_model("diffusion-2d").param_names, speed=1.0, Ts=1.0, tau=4.0,
                     advance_radius=0.5, j_min=10.0)
    theta = np.array([1, 1, 0, 1, 50.0, 10.0, 0])
    d1 = s.plan(_ctx([30.0, 10.0], theta=theta, logdet=5.0, wind=(1.0, 0.0)))
    d2 = s.plan(_ctx([30.0, 10.0], t=1.0, theta=theta, logdet=12.0, wind=(1.0, 0.0)))
    d3 = s.plan(_ctx([30.0, 10.0], t=2.0, theta=theta, logdet=-math.inf, wind=(1.0, 0.0)))
    assert d1.mode == "anemotaxis" and np.allclose(d1.velocity, [-1.0, 0.0])
    assert d2.mode == "seek" and d2.velocity[0] > 0 and np.allclose(d2.target, [50.0, 10.0])
    assert d3.mode == "anemotaxis" and s.n_switches == 2


def test_bad_input_is_a_config_error(grids):
    """Oracle: property (docs/design.md, bad input). A start in a wall, in the no-fly band, or off the
    grid is a ConfigError naming the start; bad planner settings name the field."""
    walls, no_fly = grids
    wall_cell = np.array([10, int(np.flatnonzero(walls.blocked[10, 10:30])[0]) + 10])
    with pytest.raises(ConfigError, match="inside a wall"):
        check_free_start(no_fly, walls, walls.cell_to_world(wall_cell)[0])
    with pytest.raises(ConfigError, match="no-fly"):
        check_free_start(no_fly, walls, [18.0, 10.0])
    with pytest.raises(ConfigError, match="outside the region"):
        check_free_start(no_fly, walls, [70.0, 10.0])
    names = plume_model("diffusion-2d").param_names
    with pytest.raises(ConfigError, match="seek.tau"):
        SourceSeeker(no_fly, names, speed=1.0, Ts=1.0, tau=-1.0, advance_radius=0.5)
    with pytest.raises(ConfigError, match="advance_radius"):
        SourceSeeker(no_fly, names, speed=1.0, Ts=1.0, tau=1.0, advance_radius=0.5)
    with pytest.raises(ConfigError, match="x0"):
        SourceSeeker(no_fly, ("a", "b"), speed=1.0, Ts=1.0, tau=4.0, advance_radius=0.5)
    with pytest.raises(ConfigError, match="anemotaxis.speed"):
        AnemotaxisPlanner(no_fly, speed=0.0, Ts=1.0)


# ------------------------------------------------------------------------------------ missions
def _random_free_point(no_fly: OccupancyGrid, rng) -> np.ndarray:
    free = np.argwhere(no_fly.free)
    return no_fly.cell_to_world(free[rng.integers(len(free))])[0]


def _planner(kind: str, no_fly: OccupancyGrid, rng):
    names = plume_model("diffusion-2d").param_names
    if kind == "seek":
        return SourceSeeker(no_fly, names, speed=1.5, Ts=1.0, tau=3.0, advance_radius=0.5)
    if kind == "anemotaxis":
        return AnemotaxisPlanner(no_fly, speed=1.5, Ts=1.0)
    return ChemotaxisPlanner(no_fly, speed=1.5, Ts=1.0, window_s=8.0, rng=rng)


@pytest.mark.parametrize("kind", ["seek", "anemotaxis", "chemotaxis"])
def test_no_agent_enters_a_wall_or_no_fly_cell(grids, kind):
    """Oracle: property. Over 6 random starts (and, for the seeker, random targets
    reached along A* paths without fits), the virtual centre never lies in a no-fly cell, no
    sensor ever lies in a wall cell, and no straight move of a sensor between two samples
    touches a wall cell (:func:`_geometry.segments_touch_cells`, a geometry test of its own)."""
    walls, no_fly = grids
    assert segments_touch_cells(np.array([[15.0, 10.0]]), np.array([[25.0, 10.0]]), walls).all()
    rng = np.random.default_rng({"seek": 11, "anemotaxis": 12, "chemotaxis": 13}[kind])
    names = plume_model("diffusion-2d").param_names
    n_reached = 0
    for _ in range(6):
        start = _random_free_point(no_fly, rng)
        goal = _random_free_point(no_fly, rng)
        theta0 = dict(zip(names, [1.0, 1.0, 0.0, 1e4, goal[0], goal[1], 0.0]))
        log = mission(field=StandInRoom(), model=plume_model("diffusion-2d"),
                      planner=_planner(kind, no_fly, rng), controller=_controller(), start=start,
                      theta0=theta0, noise_std=0.5, Ts=1.0, n_steps=150, rng=rng,
                      estimator=object(), fit=FitPolicy(every=10**6), region=walls)
        assert no_fly.is_free(log.reference).all()
        sensors = log.sensor_xy  # (m + 1, n, 2)
        assert walls.is_free(sensors.reshape(-1, 2)).all()
        a = sensors[:-1].reshape(-1, 2)
        b = sensors[1:].reshape(-1, 2)
        assert not segments_touch_cells(a, b, walls).any()
        if kind == "seek":
            # the target is reached (the seeker holds within arrive_radius of it)
            tgt = FreeSpace(no_fly).project(goal, start)
            opt = astar(no_fly.blocked, tuple(no_fly.world_to_cell(start)[0]),
                        tuple(no_fly.world_to_cell(tgt)[0]), spacing=1.0).cost
            if opt < 0.45 * 1.5 * 140:  # reachable in the mission's time at the mean speed
                assert np.hypot(*(log.reference[-1] - tgt)) <= 0.5 + 1e-9
                n_reached += 1
    assert kind != "seek" or n_reached >= 3  # the arrival check above did run
