"""The compiled least-squares terms behind the Gauss–Newton / Levenberg–Marquardt fits.

The fits evaluate the cost, ``J^T J`` and ``J^T r`` summed over the samples in one compiled call
(blocks of samples padded with zero weight, inputs bound to numpy memory). These tests check
what comes out of that path, through the public ``Estimate``, against an independent numpy
computation from the model's own value and AD Jacobian.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from optsample.estimation import Estimator, Prior, fisher_information
from optsample.models import plume_model

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1


def _samples(n, seed):
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(60, 100, n), rng.uniform(60, 100, n),
                         rng.uniform(100, 1000, n)])
    sig = rng.uniform(0.3, 0.8, n)  # per-sample noise: checks the weights' binding too
    model = plume_model("advection-diffusion-2d")
    return model, q, model.value(q, TRUTH) + rng.normal(0.0, 1.0, n) * sig, sig


def _close_fim(fim, ref):
    d = np.sqrt(np.diag(ref))
    np.testing.assert_allclose(fim / np.outer(d, d), ref / np.outer(d, d), rtol=0, atol=1e-10)


@pytest.mark.parametrize("jit", [None, False])
def test_cost_and_fim_at_the_estimate_match_numpy_for_every_sample_count(jit):
    """Oracle: second method. One Estimator reused over sample counts on both sides of the
    compiled block size (32) and of its padded capacities (7 ... 600, as a mission grows its
    data): at each returned estimate the reported cost equals ``0.5 sum ((y - C) / sigma)^2``
    from ``model.value`` (eq. (6.1); relative 1e-10, the sums differ only in order), and the
    reported FIM equals ``fisher_information`` (6.2) from ``model.jacobian`` (normalised by its
    diagonal, absolute 1e-10). Padded samples must contribute nothing, so any leak shows."""
    model, q_all, y_all, sig_all = _samples(600, 11)
    for n in (7, 31, 32, 33, 64, 65, 97, 600):
        q, y, sig = q_all[:n], y_all[:n], sig_all[:n]
        est = Estimator(model, noise_std=sig, method="gauss-newton", jit=jit)
        # the default (jit=None) must compile where gcc is there, else both cases test the VM
        assert est.compiled == (jit is None and shutil.which("gcc") is not None)
        e = est.fit(q, y, TRUTH * 1.05)
        r = (y - model.value(q, e.theta)) / sig
        np.testing.assert_allclose(e.cost, 0.5 * float(r @ r), rtol=1e-10, err_msg=str(n))
        _close_fim(e.fim, fisher_information(model, q, e.theta, noise_std=sig))


def test_growing_samples_on_one_estimator_match_fresh_estimators():
    """Oracle: second method (fresh graphs). An Estimator fed growing sample sets (its mapped
    terms cached per capacity, as in a mission) returns, at each size, the same estimate and
    cost as a new Estimator for that size alone (relative 1e-12: the same code on the same
    numbers, so only the cached-graph reuse is under test)."""
    model, q_all, y_all, _ = _samples(200, 12)
    est = Estimator(model, noise_std=0.5)
    for n in (20, 40, 41, 70, 130, 200, 41):
        q, y = q_all[:n], y_all[:n]
        e = est.fit(q, y, TRUTH * 1.1)
        f = Estimator(model, noise_std=0.5).fit(q, y, TRUTH * 1.1)
        assert e.n_iter == f.n_iter and e.success == f.success, n
        np.testing.assert_allclose(e.theta, f.theta, rtol=1e-12, err_msg=str(n))
        np.testing.assert_allclose(e.cost, f.cost, rtol=1e-12, err_msg=str(n))


@pytest.mark.parametrize("method", ["gauss-newton", "levenberg-marquardt"])
def test_prior_terms_match_numpy(method):
    """Oracle: second method. With a Prior, the reported cost is the data cost plus
    ``0.5 (theta - m)^T P (theta - m)`` and the FIM is ``fisher_information(..., prior=P)``
    (the prior's information added, (6.2)), at whatever estimate the fit returns."""
    model, q, y, sig = _samples(150, 13)
    info = np.diag(1.0 / (0.2 * np.abs(TRUTH)) ** 2)
    prior = Prior(mean=TRUTH * 1.1, information=info)
    e = Estimator(model, noise_std=sig, prior=prior, method=method).fit(q, y, TRUTH * 1.2)
    r = (y - model.value(q, e.theta)) / sig
    dm = e.theta - prior.mean
    np.testing.assert_allclose(e.cost, 0.5 * float(r @ r) + 0.5 * float(dm @ info @ dm),
                               rtol=1e-10)
    _close_fim(e.fim, fisher_information(model, q, e.theta, noise_std=sig, prior=prior))
