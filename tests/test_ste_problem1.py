"""Bayesian source-term estimation on Problem 1's analytic plume (optsample.planning.ste_plume)
and its wiring into the problem1 study."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy import stats

from optsample.errors import ConfigError
from optsample.mission import PlanContext
from optsample.models import plume_model
from optsample.planning.ste_plume import PlumeSTEPlanner, impulse_shape
from optsample.study import load_study
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.occupancy import OccupancyGrid

NOISE = 0.1
D_PRIOR = (0.084, 0.084, -0.012)


def _open(size: float, spacing: float, margin: float) -> OccupancyGrid:
    """A square open region [0, size]^2 on a grid, the cells within ``margin`` of a side blocked."""
    n = int(round(size / spacing))
    c = (np.arange(n) + 0.5) * spacing
    inside = (c >= margin) & (c <= size - margin)
    return OccupancyGrid((0.0, 0.0), spacing, ~(inside[:, None] & inside[None, :]))


def _ctx(t, centre, sensors, readings, wind=(0.0, 0.0)):
    return PlanContext(t=t, step=int(t), centre=centre, heading=0.0, fleet=None, sensor_xy=sensors,
                       q=np.zeros((0, 3)), y=np.zeros(0), theta_hat=np.zeros(7), estimate=None,
                       fim=np.eye(7), wind_at_agents=np.tile(np.asarray(wind, float), (len(sensors), 1)),
                       concentration_at_agents=np.asarray(readings, float))


@pytest.mark.parametrize("normalisation", ["thesis", "physical"])
def test_impulse_shape_is_the_fitted_model(normalisation):
    """Oracle: a second implementation. impulse_shape times C0 equals the CasADi model the robots
    fit (optsample.models advection_diffusion_2d, eq. (3.7)) at random points, with a wind, to
    1e-12 relative; zero before the release."""
    model = plume_model("advection-diffusion-2d", normalisation=normalisation)
    rng = np.random.default_rng(1)
    theta = np.array([0.07, 0.09, -0.01, 5.0e6, 80.0, 75.0, 30.0])
    wind = np.array([0.05, -0.02])
    q = np.column_stack([rng.uniform(50, 110, 40), rng.uniform(50, 110, 40), rng.uniform(0, 400, 40)])
    ref = model.value(q, theta, wind)
    age = q[:, 2] - theta[6]
    got = theta[3] * impulse_shape(q[:, 0] - theta[4] - wind[0] * age, q[:, 1] - theta[5] - wind[1] * age,
                                   age, theta[:3], normalisation)
    assert (ref[age <= 0] == 0).all() and (got[age <= 0] == 0).all()
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-300)


def test_posterior_update_is_bayes():
    """Oracle: direct Bayes with scipy.stats on a tiny grid (3 sources x 2 release times x 3
    amounts), looping over every hypothesis: log p(h | y) = sum_i log[(1 - e) N(y_i; mu_i,
    s_i^2) + e u] + const (mu_i = C0 s(r_i; x0, y0, t0) from the fitted CasADi model, s_i^2 =
    sigma^2 + (rel mu_i)^2), a censored reading contributing log Phi((L - mu_i) / s_i), a NaN
    nothing; compared after normalisation (1e-9), exactly (negligible 0) and with the default
    cut-off of predictions below 1e-6 noise stds (1e-6)."""
    model = plume_model("advection-diffusion-2d")
    src = np.array([[10.0, 10.0], [14.0, 12.0], [30.0, 30.0]])
    t0 = np.array([0.0, 20.0])
    amounts = np.array([1e5, 3e5, 1e6])
    wind = np.array([0.02, 0.01])
    sensors = np.array([[12.0, 11.0], [15.0, 9.0], [40.0, 40.0], [11.0, 14.0]])
    # the second censored (limit 0.5), the third an outlier far from every source, the last missing
    y = np.array([3.2, 0.05, 0.7, np.nan])
    kw = dict(rel_error=0.2, detection_limit=0.5, outlier_prob=0.01, outlier_density=0.01)
    ref = np.zeros((3, 2, 3))
    for i in range(3):
        for j in range(2):
            for k in range(3):
                th = [*D_PRIOR, amounts[k], *src[i], t0[j]]
                mu = model.value(np.column_stack([sensors[:3], np.full(3, 60.0)]), th, wind)
                sd = np.sqrt(NOISE ** 2 + (0.2 * mu) ** 2)
                ll = math.log(stats.norm.cdf((0.5 - mu[1]) / sd[1]))
                for r in (0, 2):
                    ll += math.log(0.99 * stats.norm.pdf(y[r], mu[r], sd[r]) + 0.01 * 0.01)
                ref[i, j, k] = ll
    ref = np.exp(ref - ref.max())
    ref /= ref.sum()
    for negligible, tol in ((0.0, 1e-9), (1e-6, 1e-6)):
        pl = PlumeSTEPlanner(_open(40, 2, 0), src, t0, amounts, D_PRIOR, NOISE, speed=1.0, dt=1.0,
                             rng=np.random.default_rng(0), negligible=negligible, **kw)
        pl.observe(sensors, y, 60.0, wind)
        np.testing.assert_allclose(pl.posterior(), ref, rtol=tol, atol=tol)
    assert ref.max() < 0.99  # the check is not on a degenerate posterior


def _search(seed: int, steps: int = 150):
    """One closed-loop search in a 60 m square (4 m source cells, margin 6 m): a 6 m square
    formation from (10, 10) moves at 1 m/s by the planner's velocity (no controller); the truth is
    the world's own plume (:class:`ImpulsePlumeField`, not the planner's code) with a random
    source in [20, 50]^2, t0 in [0, 30] s, C0 log-uniform in [2e6, 2e7], D 0.8x the a-priori
    values, noise 0.1. Returns (reached within 8.5 m, final distance, estimate error)."""
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(20, 50, 2)
    c0 = float(np.exp(rng.uniform(np.log(2e6), np.log(2e7))))
    truth = ImpulsePlumeField(*(0.8 * np.array(D_PRIOR)), c0, x0, y0, float(rng.uniform(0, 30)))
    xy = (np.arange(15) + 0.5) * 4.0
    src = np.array([[a, b] for a in xy for b in xy])
    pl = PlumeSTEPlanner(_open(60, 2, 6), src, np.arange(0.0, 151.0, 10.0),
                         6e6 * np.geomspace(0.1, 10, 13), D_PRIOR, NOISE, speed=1.0, dt=1.0,
                         rng=np.random.default_rng([seed, 1]), step=4.0, n_draws=128)
    offsets = np.array([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])
    centre = np.array([10.0, 10.0])
    reached = False
    for t in range(steps):
        sens = centre[None, :] + offsets
        y = truth.concentration(sens, float(t)) + rng.normal(0, NOISE, 4)
        d = pl.plan(_ctx(float(t), centre.copy(), sens, y))
        centre = centre + d.velocity * 1.0
        reached |= bool(np.hypot(centre[0] - x0, centre[1] - y0) <= 8.5)
    return reached, float(np.hypot(centre[0] - x0, centre[1] - y0)), \
        float(np.hypot(*(pl.estimate() - [x0, y0])))


def test_finds_the_source_in_a_stated_share_of_seeded_runs():
    """Oracle: the source that made the data (a property of the search). Measured when this test
    was written, over seeds 0-19 of :func:`_search` (random sources, release times and amounts,
    the dispersion 20 % below the planner's): the formation came within 8.5 m of the source in
    19 of 20 runs (seed 15 ended 13.7 m away, its estimate 2.0 m off) and the STE's estimate
    ended within 3 m (the 4 m cells' half-diagonal) in 20 of 20. The test runs seeds 0-4 (5 of
    5 for each) and asserts at least 4 of 5 for each."""
    runs = [_search(s) for s in range(5)]
    assert sum(r[0] for r in runs) >= 4, runs
    assert sum(r[2] <= 3.0 for r in runs) >= 4, runs


def _values(obj, path="planner"):
    if isinstance(obj, np.ndarray) or isinstance(obj, (str, int, float, bool, type(None), np.generic)):
        yield path, obj
        return
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _values(v, f"{path}[{i}]")
        return
    if isinstance(obj, np.random.Generator):
        yield path + ".rng", str(obj.bit_generator.state)
        return
    for k, v in sorted(vars(obj).items()):
        yield from _values(v, f"{path}.{k}")


def test_problem1_ste_ignores_the_truth():
    """Oracle: invariance. The STE planner problem1.build makes is the same, value by value
    (every array, number and string reachable from it, the generator's state included), when
    the true plume (source, release time, amount, dispersion) is changed; its candidates cover
    the region's 4 m cells, its t0 grid the a-priori window (0-500 s in the quick form), its
    dispersion is the a-priori one, and the prior is uniform."""
    from optsample.experiments import problem1

    cfg = load_study("problem1_table72", quick=True).config
    moved = copy.deepcopy(cfg)
    moved["plume"]["truth"].update(x0=31.0, y0=127.0, t0=90.0, C0=2.0e6, Dxx=0.2, Dxy=0.0)
    a = problem1.build(cfg, "ste")["planner"]
    b = problem1.build(moved, "ste")["planner"]
    va, vb = dict(_values(a)), dict(_values(b))
    assert va.keys() == vb.keys() and len(va) > 20
    for k in va:
        x, y = va[k], vb[k]
        assert (np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y), k
    assert len(a.source_xy) == (160 // 4) ** 2
    np.testing.assert_array_equal(a.t0, np.arange(0.0, 501.0, 20.0))
    np.testing.assert_array_equal(a.dispersion, D_PRIOR)
    assert (a.log_post == 0).all()


def test_problem1_ste_run_record():
    """Oracle: specification. A short Problem 1 mission of the STE (60 steps from (20, 20))
    gives a run record with the seek metrics and the STE's estimate, whose errors are those of
    its numbers against the configured truth."""
    from optsample.experiments import problem1

    cfg = load_study("problem1_table72", ["mission.steps=60"], quick=True).config
    r = problem1.run_one({"cfg": cfg, "strategy": "ste", "start": [20.0, 20.0], "seed": 0,
                          "keep_log": False})
    assert set(r["seek"]) == {"reached", "time_to_source_s", "time_over_straight", "final_distance_m"}
    e = r["ste_estimate"]
    assert e["position_error_m"] == pytest.approx(math.hypot(e["x0"] - 80.0, e["y0"] - 80.0))
    assert e["t0_error_s"] == pytest.approx(e["t0"] - 30.0)
    assert e["C0_rel_error"] == pytest.approx(e["C0"] / 5.0e6 - 1.0)


@pytest.mark.parametrize("override, match", [
    ("ste.cell_spacing=-4", r"ste.cell_spacing must be > 0 m, got -4"),
    ("ste.t0_step=0", r"ste.t0_step must be > 0 s, got 0"),
    ("ste.amounts=[10, 1, 13]", r"ste.amounts must be \[lowest, highest, count\].*got \[10"),
    ("ste.amounts=[0.1, 10]", r"ste.amounts must"),
    ("ste.n_draws=1", r"ste.n_draws must be an integer >= 2, got 1"),
    ("ste.rel_error=-0.1", r"ste.rel_error must be >= 0"),
    ("baselines.ste=maybe", r"baselines.ste must be"),
])
def test_bad_config_values(override, match):
    """Oracle: specification: one one-line ConfigError naming the field, the value and what was
    expected."""
    with pytest.raises(ConfigError, match=match) as err:
        load_study("problem1_table72", [override])
    assert len(str(err.value).splitlines()) == 1


@pytest.mark.parametrize("kw, match", [
    (dict(t0=np.array([])), "ste.t0 must be a non-empty"),
    (dict(amounts=np.array([1.0, -1.0])), "ste.amounts must be"),
    (dict(dispersion=[0.1, 0.1, 0.2]), "ste.dispersion must be .* positive definite"),
    (dict(normalisation="printed"), "ste.normalisation must be"),
    (dict(outlier_prob=1.0), r"ste.outlier_prob must be in \[0, 1\)"),
    (dict(source_xy=np.zeros((3, 3))), r"ste.source_xy must be \(n, 2\)"),
])
def test_bad_planner_arguments(kw, match):
    """Oracle: specification: a ConfigError naming the argument and the value."""
    args = dict(no_fly=_open(40, 2, 0), source_xy=np.zeros((2, 2)), t0=np.array([0.0]),
                amounts=np.array([1.0]), dispersion=D_PRIOR, noise_std=NOISE, speed=1.0, dt=1.0,
                rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match=match):
        PlumeSTEPlanner(**{**args, **kw})


def test_problem1_table_on_constructed_records():
    """Oracle: hand computation. Two STE runs from one start, one that reached the source at
    100 s (2.0 times the straight-line time) and one that did not: reached 1/2 with the Wilson
    interval (0.09-0.91), the mean time and ratio of the one, median final distance (4 + 20) / 2
    = 12.0 m, the fit's position error median of 5 and 13 m (9.00), the STE's of 1 and 3 m
    (2.00), 1 of 2 fits on target; a row for all starts and one for the start."""
    from optsample.experiments.baseline_table import problem1_table

    def rec(reached, t, ratio, final, fit_xy, ste_err, success):
        return {"strategy": "ste", "start": [20.0, 20.0], "success": success,
                "seek": {"reached": reached, "time_to_source_s": t, "time_over_straight": ratio,
                         "final_distance_m": final},
                "error": {"x0": fit_xy[0], "y0": fit_xy[1]}, "ste_estimate": {"position_error_m": ste_err}}

    rows = [rec(True, 100.0, 2.0, 4.0, (3.0, 4.0), 1.0, True),
            rec(False, None, None, 20.0, (5.0, 12.0), 3.0, False)]
    lines = problem1_table(rows).splitlines()
    assert lines[2] == "| ste | all | 1/2 (0.09-0.91) | 100 | 2.00 | 12.0 | 9.00 | 2.00 | 1/2 |"
    assert lines[3].startswith("| ste | (20, 20) | 1/2 ")
    assert len(lines) == 4
