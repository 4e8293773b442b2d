"""Infotaxis (optsample.planning.infotaxis): belief update, expected entropy, a seeded search."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import special

from optsample.errors import ConfigError
from optsample.mission import PlanContext
from optsample.planning.infotaxis import (
    HitModel,
    InfotaxisPlanner,
    bayes_update,
    entropy,
    expected_entropy,
    king_moves,
)
from optsample.world.occupancy import OccupancyGrid

HITS = HitModel(rate=1.0, diffusivity=1.0, lifetime=100.0, sensor_radius=0.5)


def _rate_direct(sx, sy, x0, y0, wind, m=HITS):
    """Vergassola et al. (2007), eq. (S4) in 2-D, written out with scipy.special.k0."""
    D, tau, a = m.diffusivity, m.lifetime, m.sensor_radius
    lam = math.sqrt(D * tau / (1 + (wind[0] ** 2 + wind[1] ** 2) * tau / (4 * D)))
    r = max(math.hypot(sx - x0, sy - y0), a)
    return (m.rate / math.log(lam / a) * math.exp((wind[0] * (sx - x0) + wind[1] * (sy - y0)) / (2 * D))
            * special.k0(r / lam))


def test_hit_rate_against_formula():
    """Oracle: the hit-rate formula evaluated term by term with scipy.special.k0 (rel. 1e-12)."""
    wind = (0.3, -0.1)
    s = np.array([[0.0, 0.0], [3.0, 1.0], [-5.0, 2.0]])
    c = np.array([[1.0, 1.0], [0.1, 0.2], [8.0, -3.0], [0.0, 0.0]])
    R = HITS.hit_rate(s, c, wind)
    ref = np.array([[_rate_direct(*si, *ci, wind) for ci in c] for si in s])
    np.testing.assert_allclose(R, ref, rtol=1e-12)


def test_belief_update_is_bayes_on_tiny_grid():
    """Oracle: direct Bayes, P(j | o) = P(o | j) P(j) / sum_k P(o | k) P(k), on a 2 x 2 grid with
    two agents (one detection, one miss) and a non-uniform prior, written with explicit loops."""
    cells = [(0.5, 0.5), (1.5, 0.5), (0.5, 1.5), (1.5, 1.5)]
    prior = np.array([0.1, 0.2, 0.3, 0.4])
    agents = [(3.0, 0.5), (0.5, 4.0)]
    obs = [1, 0]
    wind, dt = (0.2, 0.0), 2.0
    post_ref = []
    for j, (x0, y0) in enumerate(cells):
        lik = 1.0
        for (sx, sy), o in zip(agents, obs):
            p = 1 - math.exp(-_rate_direct(sx, sy, x0, y0, wind) * dt)
            lik *= p if o else 1 - p
        post_ref.append(lik * prior[j])
    post_ref = np.array(post_ref) / sum(post_ref)
    p = HITS.detection_probability(np.array(agents), np.array(cells), wind, dt)
    np.testing.assert_allclose(bayes_update(prior, p, np.array(obs, float)), post_ref, rtol=1e-12)
    # a missing reading carries no information
    np.testing.assert_allclose(bayes_update(prior, p, np.array([1.0, np.nan])),
                               bayes_update(prior, p[:1], np.array([1.0])), rtol=1e-14)


def test_expected_entropy_against_brute_force():
    """Oracle: brute-force expectation. For each source cell j (prob. b_j) and each detection
    pattern o of 3 agents (prob. P(o | j)), the entropy of the posterior after (o, not found);
    found cells end the search with entropy 0. Sum of P(j) P(o | j) S(post)."""
    rng = np.random.default_rng(0)
    m = 6
    b = rng.dirichlet(np.ones(m))
    p = rng.uniform(0.05, 0.9, size=(3, m))
    found = np.array([False, True, False, False, False, False])
    total = 0.0
    for j in range(m):
        if found[j]:
            continue  # S = 0 after finding the source
        for o in itertools.product((0, 1), repeat=3):
            pj = np.prod([p[k, j] if o[k] else 1 - p[k, j] for k in range(3)])
            post = np.array([0.0 if found[i] else b[i] * np.prod(
                [p[k, i] if o[k] else 1 - p[k, i] for k in range(3)]) for i in range(m)])
            post /= post.sum()
            total += b[j] * pj * -sum(x * math.log(x) for x in post if x > 0)
    assert expected_entropy(b, p, found) == pytest.approx(total, rel=1e-12)
    assert entropy(np.full(8, 1 / 8)) == pytest.approx(math.log(8), rel=1e-14)


def test_unknown_rate_belief_and_entropy_against_brute_force():
    """Oracle: direct Bayes and brute force over (cell, rate) hypotheses. With two emission
    rates the planner's update is P(j, q | o) proportional to P(o | j, q) P(j, q) (hit rate linear
    in q, written with the formula above), and the expected entropy is that of the position
    marginal sum_q P(j, q | o), summed over the 2^2 patterns of two agents and the not-found
    branch."""
    grid = OccupancyGrid(np.zeros(2), 1.0, np.zeros((2, 2), bool))
    rates = np.array([0.5, 4.0])
    pl = InfotaxisPlanner(grid, grid, HITS, threshold=0.5, speed=1.0, dt=2.0, step=1.0,
                          found_radius=0.5, rates=rates)
    cells = [tuple(c) for c in pl.cell_xy]
    agents = [(3.0, 0.5), (0.5, 4.0)]
    wind = (0.2, 0.0)

    def p_det(a, c, q):
        return 1 - math.exp(-_rate_direct(*a, *c, wind) * q / HITS.rate * 2.0)

    pl.observe(np.array(agents), np.array([1.0, 0.0]), wind)  # a detection and a miss
    ref = np.array([[p_det(agents[0], c, q) * (1 - p_det(agents[1], c, q)) for q in rates]
                    for c in cells])
    ref /= ref.sum()
    np.testing.assert_allclose(pl.belief, ref.ravel(), rtol=1e-12)
    np.testing.assert_allclose(pl.position_belief(), ref.sum(axis=1), rtol=1e-12)
    # the expected entropy after a sample at two new places, by brute force
    new = [(1.2, 0.4), (0.4, 1.7)]
    found = np.array([any(math.hypot(c[0] - a[0], c[1] - a[1]) <= 0.5 for a in new) for c in cells])
    assert 0 < found.sum() < len(cells)
    total = 0.0
    for o in itertools.product((0, 1), repeat=2):
        post = np.zeros((len(cells), len(rates)))
        for j, c in enumerate(cells):
            for r, q in enumerate(rates):
                if found[j]:
                    continue
                lk = np.prod([p_det(a, c, q) if ok else 1 - p_det(a, c, q) for a, ok in zip(new, o)])
                post[j, r] = ref[j, r] * lk
        po = post.sum()
        if po > 0:
            m = post.sum(axis=1) / po
            total += po * -sum(x * math.log(x) for x in m if x > 0)
    p = pl.detection_probability(np.array(new), wind)
    assert expected_entropy(pl.belief, p, found, 2) == pytest.approx(total, rel=1e-12)


def _open_grid(n=21, h=1.0):
    return OccupancyGrid(np.zeros(2), h, np.zeros((n, n), bool))


def _search(seed, n=15, max_steps=200):
    """One seeded search on an open n x n grid (1 m cells): the source in a random cell, detections
    drawn from the hit model itself (the paper's setting), one agent moved to its chosen cell each
    step. Returns the number of steps to come within the found radius, or None."""
    rng = np.random.default_rng(seed)
    grid = _open_grid(n)
    wind = np.array([0.2, 0.0])
    pl = InfotaxisPlanner(grid, grid, HITS, threshold=0.5, speed=1.0, dt=1.0, step=1.0,
                          found_radius=0.5)
    cells = pl.cell_xy
    src = cells[rng.integers(len(cells))]
    while True:
        pos = cells[rng.integers(len(cells))]
        if np.hypot(*(pos - src)) >= 6:
            break
    for k in range(max_steps):
        if np.hypot(*(pos - src)) <= pl.found_radius:
            return k
        p = HITS.detection_probability(pos[None], src[None], wind, 1.0)[0, 0]
        reading = 1.0 if rng.random() < p else 0.0
        pl.observe(pos[None], [reading], wind)
        tgt, _, _ = pl.choose(pos, np.zeros((1, 2)), wind)
        pos = tgt
    return None


def test_infotaxis_finds_the_source_on_an_open_grid():
    """Oracle: the field's claim that infotaxis finds the source. Seeds 0..9 on a 15 x 15 open
    grid with the true hit model (wind 0.2 m/s, lambda ~ 9.8 m, starts >= 6 m from the source):
    at least 9 of 10 runs find it within 200 steps, median at most 60 steps (measured: 10 of 10,
    median 34; seeds 10..39: 30 of 30). Control, measured once: random moves found it in 5 of 10,
    the entropy-maximising move in 0 of 10, so the bound tells infotaxis from a broken planner."""
    steps = [_search(s) for s in range(10)]
    found = [s for s in steps if s is not None]
    assert len(found) >= 9, steps
    assert np.median(found) <= 60, steps


def test_plan_follows_the_protocol_and_walls():
    """Protocol and walls: plan(ctx) returns a PlanDecision whose target is the belief's mode, and
    no candidate move lies in a blocked cell of the no-fly grid (a wall across the grid's middle)."""
    blocked = np.zeros((12, 12), bool)
    blocked[6, 2:] = True
    grid = OccupancyGrid(np.zeros(2), 1.0, blocked)
    pl = InfotaxisPlanner(grid, grid, HITS, threshold=0.5, speed=1.0, dt=1.0, step=1.0)
    centre = np.array([5.5, 5.5])
    for tgt, path in king_moves(pl.no_fly, centre, pl.step):
        assert grid.is_free(tgt)[0]
        assert all(grid.is_free(w)[0] for w in path)
    ctx = PlanContext(t=0.0, step=0, centre=centre, heading=0.0, fleet=None,
                      sensor_xy=centre[None], q=np.zeros((0, 3)), y=np.zeros(0),
                      theta_hat=np.zeros(7), estimate=None, fim=np.eye(7),
                      wind_at_agents=np.array([[0.1, 0.0]]), concentration_at_agents=np.array([1.0]))
    d = pl.plan(ctx)
    assert d.mode == "infotaxis" and np.hypot(*d.velocity) <= 1.0 + 1e-12
    np.testing.assert_array_equal(d.target, pl.estimate())
    assert pl.belief.sum() == pytest.approx(1.0)


def test_bad_settings():
    """Bad input: ConfigErrors naming the setting."""
    with pytest.raises(ConfigError, match="infotaxis.lifetime"):
        HitModel(rate=1.0, diffusivity=1.0, lifetime=0.0, sensor_radius=0.5)
    g = _open_grid(5)
    with pytest.raises(ConfigError, match="infotaxis.speed"):
        InfotaxisPlanner(g, g, HITS, threshold=1.0, speed=-1.0, dt=1.0)
