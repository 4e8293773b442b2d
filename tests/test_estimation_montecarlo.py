"""Monte-Carlo check of the Cramér–Rao bound (6.3) on a fixed design."""

from __future__ import annotations

import numpy as np

from optsample.estimation import Estimator, crlb, fisher_information
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1
NOISE = 0.5
N_DRAWS = 200


def test_sample_std_matches_crlb_within_15_percent():
    """Oracle: the Cramér–Rao bound (6.3) at the truth, which the maximum-likelihood estimator
    attains asymptotically. 200 noise draws on a fixed 4 x 4 x 6-time design (96 samples); each
    parameter's sample std of the Gauss–Newton estimates is within 15% of sqrt(CRLB_ii).
    (The sampling error of a std from 200 draws is about 5%, so 15% is 3 of those.) One
    Estimator serves every draw (graphs built once), warm-started at the truth."""
    model = plume_model("advection-diffusion-2d")
    g = 80.0 + 6.0 * np.arange(-1.5, 2.0)
    X, Y = np.meshgrid(g + 3.0, g - 2.0, indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    q = np.vstack([np.column_stack([xy, np.full(len(xy), t)]) for t in (150, 300, 450, 600, 750, 900)])
    clean = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2])
    rng = np.random.default_rng(2024)
    est = Estimator(model, noise_std=NOISE, method="gauss-newton")
    thetas, fails = [], 0
    for _ in range(N_DRAWS):
        e = est.fit(q, clean + rng.normal(0.0, NOISE, len(clean)), TRUTH)
        if e.success:
            thetas.append(e.theta)
        else:
            fails += 1
    assert fails == 0
    sample_std = np.std(np.array(thetas), axis=0, ddof=1)
    bound = np.sqrt(np.diag(crlb(fisher_information(model, q, TRUTH, noise_std=NOISE))))
    ratio = sample_std / bound
    assert np.all(np.abs(ratio - 1) < 0.15), dict(zip(model.param_names, np.round(ratio, 3)))
