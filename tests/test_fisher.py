"""Fisher information (6.2), CRLB (6.3), criteria, and their symbolic counterparts."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optsample.errors import ConfigError
from optsample.estimation import (
    Prior,
    criterion,
    crlb,
    fim_expression,
    fisher_information,
    logdet_expression,
    logdet_spd,
    parameter_scale,
    scale_fim,
)
from optsample.models import plume_model

TRUTH = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Table 7.1


@pytest.fixture(scope="module")
def model():
    return plume_model("advection-diffusion-2d")


def _design(rng, n, spread=25.0):
    return np.column_stack([80 + rng.uniform(-spread, spread, n), 80 + rng.uniform(-spread, spread, n),
                            rng.uniform(100.0, 1500.0, n)])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 40))
def test_fim_is_symmetric_psd_for_random_designs(model, seed, n):
    """Oracle: property. F = J^T J / sigma^2 is symmetric PSD for any design: the eigenvalues of the
    unit-diagonal scaled F are >= -1e-12 (rounding)."""
    rng = np.random.default_rng(seed)
    q = _design(rng, n, spread=60.0)
    F = fisher_information(model, q, TRUTH, noise_std=float(rng.uniform(0.1, 2.0)))
    assert np.array_equal(F, F.T)
    d = np.sqrt(np.diag(F))
    d[d == 0] = 1.0
    lam = np.linalg.eigvalsh(F / np.outer(d, d))
    assert lam.min() >= -1e-12


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), log_s=st.lists(st.floats(-6, 6), min_size=7, max_size=7))
def test_d_criterion_shifts_by_constant_under_rescaling(model, seed, log_s):
    """Oracle: identity. With z = theta / s, F_z = diag(s) F diag(s), so
    log det F_z = log det F + 2 sum(log s) exactly (relative error <= 1e-9)."""
    rng = np.random.default_rng(seed)
    q = _design(rng, 60)
    F = fisher_information(model, q, TRUTH, noise_std=0.5)
    s = 10.0 ** np.asarray(log_s)
    v, ok = logdet_spd(F)
    vz, okz = logdet_spd(scale_fim(F, s))
    assert ok and okz
    assert vz - v == pytest.approx(2 * np.sum(np.log(s)), rel=1e-9, abs=1e-8)


def test_fim_matches_definition(model):
    """Oracle: second method. F from the definition (6.2) with the model's own Jacobian,
    J^T J / sigma^2, computed here in numpy; plus the prior's information."""
    rng = np.random.default_rng(3)
    q = _design(rng, 30)
    J = model.jacobian(q, TRUTH)
    info = np.diag(1.0 / (0.2 * TRUTH) ** 2)
    F = fisher_information(model, q, TRUTH, noise_std=0.7, prior=Prior(TRUTH, info))
    np.testing.assert_allclose(F, J.T @ J / 0.49 + info, rtol=1e-12)


@pytest.mark.parametrize("kind", ["SX", "MX"])
def test_fim_expression_and_logdet_expression_agree_with_numeric(model, kind):
    """Oracle: second method. The symbolic FIM (scaled) equals scale_fim(fisher_information(...))
    to 1e-12 relative; the unrolled symbolic Cholesky log det equals logdet_spd to 1e-10."""
    rng = np.random.default_rng(5)
    n = 25
    q = _design(rng, n)
    sym = getattr(ca, kind)
    Q = sym.sym("q", n, 3)
    T = sym.sym("theta", 7)
    W = sym.sym("wind", 2)
    s = parameter_scale(model, TRUTH)
    E = fim_expression(model, Q, T, W, noise_std=0.5, scale=s)
    f = ca.Function("f", [Q, T, W], [E, logdet_expression(E)])
    wind = np.array([0.05, -0.02])
    Fe, ld = f(q, TRUTH, wind)
    Fn = scale_fim(fisher_information(model, q, TRUTH, noise_std=0.5, wind=wind), s)
    np.testing.assert_allclose(np.array(Fe), Fn, rtol=1e-12, atol=1e-12 * np.abs(Fn).max())
    assert float(ld) == pytest.approx(logdet_spd(Fn)[0], rel=1e-10)


def test_logdet_expression_on_known_matrix():
    """Oracle: analytic. For a random SPD matrix A = B B^T + I, log det A from numpy's slogdet."""
    rng = np.random.default_rng(0)
    B = rng.normal(size=(5, 5))
    A = B @ B.T + np.eye(5)
    X = ca.SX.sym("X", 5, 5)
    val = float(ca.Function("ld", [X], [logdet_expression(X)])(A))
    assert val == pytest.approx(np.linalg.slogdet(A)[1], rel=1e-12)


def test_singular_fim_gives_defined_values_and_flags(model):
    """Oracle: property. Three samples cannot identify seven parameters: rank(F) <= 3, so
    log det = -inf with ok=False, the CRLB is inf for every parameter, and D/A/ME criteria are
    -inf/inf; with a proper prior everything is finite again."""
    rng = np.random.default_rng(1)
    q = _design(rng, 3)
    F = fisher_information(model, q, TRUTH, noise_std=0.5)
    assert logdet_spd(F) == (-np.inf, False)
    assert np.all(np.isinf(np.diag(crlb(F))))
    assert criterion(F, "D") == -np.inf
    assert criterion(F, "A") == np.inf
    assert criterion(F, "ME") == np.inf
    prior = Prior.from_std(TRUTH, 0.2 * parameter_scale(model, TRUTH))
    Fp = fisher_information(model, q, TRUTH, noise_std=0.5, prior=prior)
    v, ok = logdet_spd(Fp)
    assert ok and np.isfinite(v)
    assert np.all(np.isfinite(crlb(Fp)))


def test_crlb_partial_identifiability():
    """Oracle: analytic. F = diag(1, 0, 4): parameter 2 has no information (inf), parameters 1 and
    3 keep their bounds 1 and 1/4; the zero matrix gives inf everywhere."""
    C = crlb(np.diag([1.0, 0.0, 4.0]))
    assert C[0, 0] == pytest.approx(1.0) and C[2, 2] == pytest.approx(0.25)
    assert np.isinf(C[1, 1])
    assert np.all(np.isinf(crlb(np.zeros((2, 2)))))


def test_crlb_is_inverse_for_pd_and_criteria_values():
    """Oracle: analytic. For F = diag(2, 8): CRLB = diag(1/2, 1/8), D = log 16, A = 5/8, E = 2,
    ME = 4 (condition number)."""
    F = np.diag([2.0, 8.0])
    np.testing.assert_allclose(crlb(F), np.diag([0.5, 0.125]), rtol=1e-14)
    assert criterion(F, "D") == pytest.approx(np.log(16.0))
    assert criterion(F, "A") == pytest.approx(0.625)
    assert criterion(F, "E") == pytest.approx(2.0)
    assert criterion(F, "ME") == pytest.approx(4.0)


def test_not_pd_and_nonfinite_matrices():
    """Oracle: property. An indefinite or non-finite matrix has no log det: -inf, ok=False."""
    assert logdet_spd(np.array([[1.0, 2.0], [2.0, 1.0]])) == (-np.inf, False)
    assert logdet_spd(np.array([[np.nan, 0.0], [0.0, 1.0]])) == (-np.inf, False)


def test_bad_inputs_raise_config_error(model):
    """Oracle: error paths. Each names the field and the value."""
    q = _design(np.random.default_rng(0), 10)
    with pytest.raises(ConfigError, match="noise_std must be > 0"):
        fisher_information(model, q, TRUTH, noise_std=0.0)
    with pytest.raises(ConfigError, match="noise_std must be a scalar or have 10"):
        fisher_information(model, q, TRUTH, noise_std=np.ones(3))
    with pytest.raises(ConfigError, match="criterion kind must be one of"):
        criterion(np.eye(2), "Q")
    with pytest.raises(ConfigError, match="square"):
        logdet_spd(np.ones((2, 3)))
    with pytest.raises(ConfigError, match="positive definite"):
        fisher_information(model, q, [0.07, 0.07, 0.2, 5e6, 80, 80, 30], noise_std=1.0)
    with pytest.raises(ConfigError, match="Prior.information must be"):
        Prior(TRUTH, np.eye(3))
