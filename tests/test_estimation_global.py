"""Global start (coarse search over x0, y0, t0 with C0 in closed form) from the Table 7.1 prior."""

from __future__ import annotations

import numpy as np
import pytest

from optsample.errors import ConfigError, DataError
from optsample.estimation import fit, global_start
from optsample.models import plume_model
from optsample.world.analytic import ImpulsePlumeField

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1, true values
PRIOR = np.array([0.084, 0.084, -0.012, 6e6, 1.0, 1.0, 36.0])  # Table 7.1, a-priori values
NOISE = 0.5


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


@pytest.fixture(scope="module")
def data():
    """150 samples that see the plume: a 36 m square around the source, 100..1000 s."""
    rng = np.random.default_rng(7)
    n = 150
    q = np.column_stack([rng.uniform(62, 98, n), rng.uniform(62, 98, n), rng.uniform(100, 1000, n)])
    y = ImpulsePlumeField(*TRUTH).concentration(q[:, :2], q[:, 2]) + rng.normal(0.0, NOISE, n)
    return q, y


def test_local_fit_from_table_7_1_prior_does_not_find_the_source(model, data):
    """Oracle: docs/thesis-notes.md ("a local solve started from (1, 1) stays at (1, 1)"). The plume
    predicted from the prior does not overlap the samples, so the Jacobian is zero and the fit
    reports failure instead of a spurious success."""
    q, y = data
    est = fit(model, q, y, PRIOR, noise_std=NOISE)
    assert not est.success
    assert "does not see the plume" in est.message
    assert np.hypot(est.theta[4] - 80, est.theta[5] - 80) > 100


def test_global_start_then_fit_lands_on_truth(model, data):
    """Oracle: the truth that made the data (Table 7.1). From the Table 7.1 prior, a global start
    on a grid that does not contain the truth (7.5 m steps over 0..150 m, t0 in 0..100 s) and
    then a local Gauss–Newton fit: success and every parameter within 4 CRLB std of the truth."""
    q, y = data
    start = global_start(model, q, y, theta_ref=PRIOR, noise_std=NOISE, x_range=(0, 150),
                         y_range=(0, 150), t0_range=(0, 100))
    assert np.hypot(start[4] - 80, start[5] - 80) < 10  # the grid found the plume
    np.testing.assert_array_equal(start[:3], PRIOR[:3])  # D taken from theta_ref
    est = fit(model, q, y, start, noise_std=NOISE)
    assert est.success, est.message
    z = np.abs(est.theta - TRUTH) / est.std
    assert np.all(z < 4.0), dict(zip(est.param_names, z))


def test_closed_form_amount_is_the_least_squares_value(model, data):
    """Oracle: second method. At the returned (x0, y0, t0), C0 equals the weighted linear
    least-squares amount sum(g y) / sum(g^2), g the model with C0 = 1 (numpy, 1e-10)."""
    q, y = data
    start = global_start(model, q, y, theta_ref=PRIOR, noise_std=NOISE, x_range=(0, 150),
                         y_range=(0, 150), t0_range=(0, 100), refine=0)
    unit = start.copy()
    unit[3] = 1.0
    g = model.value(q, unit)
    assert start[3] == pytest.approx(max(g @ y / (g @ g), 0.0), rel=1e-10)


def test_global_start_bad_input(model, data):
    """Oracle: error paths with messages."""
    q, y = data
    kw = dict(theta_ref=PRIOR, noise_std=NOISE, x_range=(0, 150), y_range=(0, 150))
    with pytest.raises(ConfigError, match="t0_range must be finite with low <= high"):
        global_start(model, q, y, t0_range=(100, 0), **kw)
    # a range the data rule out is a run-time condition (DataError, exit 1), not bad input
    with pytest.raises(DataError, match="lies after the first sample that sees the plume"):
        global_start(model, q, y, t0_range=(2000, 3000), **kw)
    with pytest.raises(ConfigError, match="n_xy must be an integer >= 2"):
        global_start(model, q, y, t0_range=(0, 100), n_xy=1, **kw)
    with pytest.raises(ConfigError, match="x_range must be a"):
        global_start(model, q, y, theta_ref=PRIOR, noise_std=NOISE, x_range=5, y_range=(0, 1),
                     t0_range=(0, 100))
