"""The log det FIM of a mission computed at its end (planners that do not read it) equals the one
computed at every step.

Oracles: :func:`optsample.estimation.fisher.logdet_scaled` matrix by matrix, and a mission whose
planner reads ``ctx.logdet_fim`` (the loop then evaluates it at every step).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from optsample.estimation import Estimator
from optsample.estimation.fisher import logdet_scaled, logdet_scaled_many
from optsample.mission import FitPolicy, PlanDecision, mission, reads_logdet
from optsample.models import plume_model
from optsample.planning.base import ExploreThenExploit, Hold, Lawnmower
from optsample.planning.greedy import GreedyDOptimal
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

TRUTH = np.array([0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0])
PRIOR = np.array([0.075, 0.065, -0.009, 5.5e6, 78.0, 82.0, 32.0])  # near the truth: fits succeed
MODEL = plume_model("advection-diffusion-2d")
FORM = Formation.square(6.0)
CTRL = FormationController(FORM, CommunicationGraph.ring(4), gamma=1.0, alpha=1.0, k=0.5, d=0.5,
                           v_max=2.0, omega_max=3.0)


def test_stacked_logdet_equals_one_matrix_at_a_time():
    """Oracle: logdet_scaled on each matrix alone, bit for bit, also for singular, indefinite,
    non-finite and tiny matrices (-inf)."""
    rng = np.random.default_rng(3)
    m, p = 400, 7
    A = rng.normal(size=(m, p, p)) * rng.lognormal(0.0, 3.0, (m, 1, 1))
    F = A @ np.swapaxes(A, 1, 2)
    F[::7] -= 5.0 * np.eye(p) * np.abs(F[::7]).max()
    F[::11, 0, 0] = 0.0
    F[::13, 1, 2] = F[::13, 2, 1] = np.inf
    F[::17] *= 1e-300
    s = rng.lognormal(0.0, 4.0, (m, p))
    one = np.array([logdet_scaled(F[i], s[i]) for i in range(m)])
    many = logdet_scaled_many(F, s)
    assert np.isinf(one).sum() > 50 and np.isfinite(one).sum() > 50
    np.testing.assert_array_equal(many, one)
    assert logdet_scaled_many(np.zeros((0, p, p)), np.zeros((0, p))).shape == (0,)


class Reads:
    """A planner that reads ``ctx.logdet_fim`` (wrapping one that does not): the loop must then
    evaluate it at every step."""

    name = "reads"

    def __init__(self, inner):
        self.inner = inner
        self.seen = []

    def reset(self):
        self.seen.clear()
        if hasattr(self.inner, "reset"):
            self.inner.reset()

    def plan(self, ctx):
        self.seen.append(ctx.logdet_fim)
        d = self.inner.plan(ctx)
        return PlanDecision(d.velocity, mode=d.mode, target=d.target, info=d.info)


def _greedy():
    sweep = Lawnmower(bounds=(10.0, 10.0, 150.0, 150.0), spacing=20.0, speed=1.0, Ts=2.0)
    return ExploreThenExploit(sweep, GreedyDOptimal(MODEL, FORM, noise_std=0.1, epsilon=2.0,
                                                    v_sat=1.0, Ts=2.0))


@pytest.mark.parametrize("make", [Hold, _greedy])
def test_deferred_logdet_equals_the_one_computed_at_every_step(make):
    """A mission's logged log det FIM, with the fits accepted on the way, is the same when it is
    computed at the end (the planner does not read it) as at every step (oracle: the same planner
    wrapped in one that reads it, whose ctx values are also the logged ones)."""
    kw = dict(field=ImpulsePlumeField(*TRUTH), model=MODEL, controller=CTRL, start=(70.0, 72.0),
              theta0=PRIOR, noise_std=0.1, Ts=2.0, n_steps=80, t_start=300.0, substeps=5,
              estimator=Estimator(MODEL, noise_std=0.1), fit=FitPolicy(every=10),
              region=Region.rectangle(160.0, 160.0))
    plain = make()
    assert not reads_logdet(plain)
    deferred = mission(planner=plain, rng=np.random.default_rng(5), **kw)
    wrapped = Reads(make())
    assert reads_logdet(wrapped)
    eager = mission(planner=wrapped, rng=np.random.default_rng(5), **kw)
    if make is _greedy:  # the FIM was re-evaluated at new estimates on the way
        assert sum(f.accepted for f in eager.fits) >= 2
    np.testing.assert_array_equal(deferred.logdet_fim, eager.logdet_fim)
    np.testing.assert_array_equal(np.array(wrapped.seen), eager.logdet_fim)
    if make is _greedy:
        assert np.isfinite(deferred.logdet_fim[-1])
    else:  # four fixed points cannot identify seven parameters: -inf (where round-off does not
        # make the rank-deficient matrix look positive definite), the singular branch checked
        assert np.isneginf(deferred.logdet_fim).mean() > 0.5
    for f in dataclasses.fields(type(deferred)):
        a, b = getattr(deferred, f.name), getattr(eager, f.name)
        if isinstance(a, np.ndarray) and f.name not in ("fit_time_s", "plan_time_s"):
            np.testing.assert_array_equal(a, b, err_msg=f.name)


def test_explore_then_exploit_reads_logdet_if_either_planner_does():
    """Property: the combinator's declaration is the or of its sub-planners'."""
    assert not reads_logdet(ExploreThenExploit(Hold(), Hold()))
    assert reads_logdet(ExploreThenExploit(Hold(), Reads(Hold())))
    assert reads_logdet(object())  # a planner that does not say gets the value
