"""Fits of the other registered models (3-D impulse response (3.6), continuous source (6.7))."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.estimation import fit
from optsample.models import plume_model

CASES = {
    "3d": (("advection-diffusion-3d", {}),
           np.array([0.07, 0.07, 0.05, -0.01, 0.0, 0.0, 5e3, 80.0, 80.0, 2.0, 30.0]),
           lambda rng, n: np.column_stack([rng.uniform(70, 90, n), rng.uniform(70, 90, n),
                                           rng.uniform(0, 4, n), rng.uniform(100, 600, n)]), 0.01),
    "line-2d": (("continuous-source", {"form": "line-2d"}), np.array([0.1, 5.0, 50.0, 50.0, 10.0]),
                lambda rng, n: np.column_stack([rng.uniform(40, 60, n), rng.uniform(40, 60, n),
                                                rng.uniform(20, 400, n)]), 0.01),
}
SOLVERS = {"gauss-newton": {"method": "gauss-newton"},
           "levenberg-marquardt": {"method": "levenberg-marquardt"},
           "ipopt-exact": {"method": "ipopt", "hessian": "exact"},
           "ipopt-gn": {"method": "ipopt", "hessian": "gauss-newton"}}
#: (case, seed) where IPOPT with the Gauss-Newton Hessian is known to fail (and says so).
IPOPT_GN_KNOWN_FAILURES = {("3d", 3)}


def _data(case, seed):
    (name, opts), truth, design, noise = CASES[case]
    model = plume_model(name, **opts)
    rng = np.random.default_rng(seed)
    q = design(rng, 300)
    return model, truth, noise, q, model.value(q, truth) + rng.normal(0.0, noise, len(q))


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("case", sorted(CASES))
def test_methods_recover_truth_and_agree(case, seed):
    """Oracles: the parameters that made the data, and the methods against one another. The
    data come from the model itself (world/ has no independent 3-D or continuous-source field,
    so this is the "inverse crime" on purpose: it checks the solvers, not the model). From 5%
    off, Gauss–Newton, Levenberg–Marquardt and IPOPT with the exact Hessian converge, land within
    4 CRLB std of the truth, and agree to 1e-6 relative (absolute 1e-6 of the smallest std for
    parameters whose true value is 0). IPOPT with the Gauss–Newton Hessian either agrees too or
    reports failure: never success at another point. (Known: on the 3-D model, seed 3, it
    wanders off and stops at a cost about 1e4 times the minimum; it reports success=False.)"""
    model, truth, noise, q, y = _data(case, seed)
    ests = {k: fit(model, q, y, truth * 1.05, noise_std=noise, **kw) for k, kw in SOLVERS.items()}
    ref = ests["gauss-newton"]
    for key, est in ests.items():
        if key == "ipopt-gn" and (case, seed) in IPOPT_GN_KNOWN_FAILURES and not est.success:
            # the known failure may report failure (and, if it succeeds, must agree below); on
            # every other case and seed ipopt-gn must succeed like the others
            continue
        assert est.success, (key, est.message)
        assert np.all(np.abs(est.theta - truth) < 4 * est.std), key
        np.testing.assert_allclose(est.theta, ref.theta, rtol=1e-6, atol=1e-6 * ref.std.min(),
                                   err_msg=key)
