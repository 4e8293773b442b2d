"""The built-in fit demo (`optsample demo`)."""

from __future__ import annotations

import numpy as np

from optsample.cli import main
from optsample.demo import DEMO_TRUTH, fit_demo
from optsample.models import plume_model


def _rows(text):
    names = plume_model("advection-diffusion-2d").param_names
    rows = {}
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] in names and len(parts) == 6:
            rows[parts[0]] = [float(v) for v in parts[1:]]
    return names, rows


def test_fit_demo_table_recovers_table_7_1_truth():
    """Oracle: the truth that made the data (Table 7.1). Every parameter row is printed with the
    true value of Table 7.1, and every estimate lies within 4 of its printed CRLB std."""
    text = fit_demo(seed=0)
    names, rows = _rows(text)
    assert set(rows) == set(names)
    for name, truth in zip(names, DEMO_TRUTH):
        t, _prior, est, std, _err = rows[name]
        assert t == float(f"{truth:.6g}")
        assert std > 0
        assert abs(est - truth) < 4 * std, (name, est, truth, std)
    assert "success=True" in text


def test_fit_demo_depends_on_seed_only_through_noise():
    """Oracle: property. Same seed, same table (deterministic); another seed, another estimate."""
    a, b, c = fit_demo(seed=1), fit_demo(seed=1), fit_demo(seed=2)
    strip = lambda s: "\n".join(l for l in s.splitlines() if not l.startswith("time"))  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(a) != strip(c)


def test_cli_demo_prints_the_table(capsys):
    """Oracle: property. `optsample demo --seed 0` exits 0 and prints the same table as
    fit_demo(seed=0) (up to the timing line)."""
    assert main(["demo", "--seed", "0"]) == 0
    out = capsys.readouterr().out
    names, rows = _rows(out)
    assert set(rows) == set(names)
    ref = _rows(fit_demo(seed=0))[1]
    for name in names:
        np.testing.assert_allclose(rows[name], ref[name], rtol=1e-12)
