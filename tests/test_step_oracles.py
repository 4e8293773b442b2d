"""A mission's per-step computations (the greedy planner's bound buffers, the fit schedule, the
belief's growing buffers, the scaled log det, the region test) against independent computations:
a direct Function call, a vstack of the samples with fisher_information, logdet_spd, ray casting."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError
from optsample.estimation import Estimate, fisher_information
from optsample.mission import FitPolicy, PlanDecision, mission
from optsample.models import plume_model
from optsample.planning.greedy import GreedyDOptimal
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])  # Table 7.1
PRIOR = np.array([0.084, 0.084, -0.012, 6.0e6, 1.0, 1.0, 36.0])  # Table 7.1
MODEL = plume_model("advection-diffusion-2d", normalisation="thesis")
FORM = Formation.square(6.0)
CTRL = FormationController(FORM, CommunicationGraph.ring(4), gamma=1.0, alpha=1.0, k=0.5, d=0.5,
                           v_max=2.0, omega_max=3.0)
REGION = Region.rectangle(160.0, 160.0)
GRID = {"x_range": (0.0, 160.0), "y_range": (0.0, 160.0), "t0_range": (0.0, 60.0), "n_xy": 11,
        "n_t0": 4, "refine": 3}




def test_greedy_buffer_evaluation_equals_function_call():
    """Second method: the planner's CasADi Function called directly on the same inputs."""
    g = GreedyDOptimal(MODEL, FORM, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0)
    rng = np.random.default_rng(2)
    q = np.column_stack([rng.uniform(60, 100, 40), rng.uniform(60, 100, 40), rng.uniform(50, 400, 40)])
    F = fisher_information(MODEL, q, TRUTH, noise_std=0.1)
    from optsample.estimation import parameter_scale

    s = parameter_scale(MODEL, TRUTH)
    for chi in ([70.0, 75.0], [90.0, 60.0]):
        J, grad = g.objective(np.array(chi), 0.3, TRUTH, F, 400.0, np.array([0.1, 0.0]))
        J2, g2 = g.function(np.array(chi), 0.3, TRUTH, F, s, 400.0, np.array([0.1, 0.0]))
        assert J == float(J2)
        np.testing.assert_array_equal(grad, np.asarray(g2).reshape(2))


class TrustingStub:
    """Estimator stub whose every fit succeeds with a tight covariance (so the fit is trusted)."""

    def __init__(self):
        self.steps = []

    def fit(self, q, y, theta0):
        self.steps.append(len(y) // 4 - 1)  # the step after whose sample the fit ran (4 agents)
        cov = np.eye(7) * 1e-8 * TRUTH**2
        return Estimate(theta=TRUTH.copy(), covariance=cov, covariance_residual=cov, success=True,
                        message="ok", n_iter=1, cost=1.0, method="stub", n_samples=len(y),
                        n_dropped=0, param_names=MODEL.param_names, fim=np.linalg.inv(cov))


class Hold:
    name = "hold"

    def plan(self, ctx):
        return PlanDecision(np.zeros(2), mode="hold")


def test_every_trusted_schedule():
    """Property (the schedule's definition): before trust a fit every ``every`` samples; once
    trusted, every ``every_trusted`` samples counted from the start, and after the last sample;
    with every_trusted None, every ``every`` throughout."""
    def steps(policy, n_steps):
        stub = TrustingStub()
        mission(field=ImpulsePlumeField(*TRUTH), model=MODEL, planner=Hold(), controller=CTRL,
                start=(80.0, 80.0), theta0=PRIOR, noise_std=0.1, Ts=1.0, n_steps=n_steps,
                rng=np.random.default_rng(0), estimator=stub, fit=policy, region=REGION,
                t_start=200.0, substeps=5)
        return stub.steps

    assert steps(FitPolicy(every=10, every_trusted=25), 112) == [9, 24, 49, 74, 99, 111]
    assert steps(FitPolicy(every=10), 112) == list(range(9, 112, 10))
    with pytest.raises(ConfigError, match="every_trusted"):
        FitPolicy(every_trusted=0)


# ---- the per-step paths of the mission loop (Belief, log det, region test) -----------------------
def _steps(n_steps, seed=7):
    """Four-agent samples of a mission's steps near the plume: (q (4, 3), y (4,)) per step."""
    rng = np.random.default_rng(seed)
    field = ImpulsePlumeField(*TRUTH)
    out = []
    for k in range(n_steps):
        xy = np.array([70.0, 75.0]) + rng.uniform(-3, 3, (4, 2))
        t = 200.0 + k
        y = field.concentration(xy, t) + rng.normal(0.0, 0.1, 4)
        out.append((np.column_stack([xy, np.full(4, t)]), y))
    return out


def test_belief_buffers_equal_a_direct_stack_bit_for_bit():
    """Second method: a direct stack of the samples (vstack, concatenate, fisher_information per
    step) against the buffers and fim_increment: the same samples and the same
    FIM, bit for bit, over 40 steps (the buffers grow twice); an earlier view of q keeps its
    rows and is read-only."""
    from optsample.mission import Belief, Sample

    fast_b = Belief.prior(MODEL, PRIOR, np.zeros(2), detected=False)
    old_q, old_y, old_F = np.zeros((0, 3)), np.zeros(0), np.zeros((7, 7))
    early = None
    for k, (q, y) in enumerate(_steps(40)):
        fast_b.add(Sample(q=q, y=y, wind=np.zeros((4, 2))), MODEL, 0.1, measured_wind=False,
                   detect_level=0.5)
        old_q, old_y = np.vstack([old_q, q]), np.concatenate([old_y, y])
        old_F = old_F + fisher_information(MODEL, q, PRIOR, noise_std=0.1, wind=np.zeros(2))
        if k == 3:
            early = fast_b.q
    np.testing.assert_array_equal(fast_b.q, old_q)
    np.testing.assert_array_equal(fast_b.y, old_y)
    np.testing.assert_array_equal(fast_b.F, old_F)
    np.testing.assert_array_equal(early, old_q[:16])
    assert not early.flags.writeable and fast_b.detected


def test_rectangle_region_test_equals_ray_casting():
    """Second method: the even-odd ray casting of the rectangle's polygon (_inside_polygon) on
    points inside, outside, exactly on every edge and corner and 1e-12 m either side: the same
    booleans.
    A region with a wall, or a polygon that is not an axis-aligned rectangle, keeps the ray
    casting."""
    from optsample.world.region import _inside_polygon, rectangle_polygon, segment_polygon

    reg = Region.rectangle(160.0, 120.0, origin=(-10.0, 5.0))
    rng = np.random.default_rng(2)
    edges_x = np.array([-10.0, 150.0, -10.0 - 1e-12, 150.0 + 1e-12, 70.0])
    edges_y = np.array([5.0, 125.0, 5.0 - 1e-12, 125.0 - 1e-12, 60.0])
    grid = np.array(np.meshgrid(edges_x, edges_y)).reshape(2, -1).T
    pts = np.vstack([rng.uniform(-30, 170, (500, 2)), grid])  # (contains rejects non-finite)
    assert reg._box is not None
    ray = _inside_polygon(pts, rectangle_polygon(-10, 5, 150, 125))
    np.testing.assert_array_equal(reg.contains(pts), ray)
    assert ray.any() and not ray.all()
    walled = Region.rectangle(160.0, 160.0, walls=[segment_polygon((40, 40), (40, 120), 2.0)])
    assert walled._box is None
    assert Region(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 20.0]]))._box is None
