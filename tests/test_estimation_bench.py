"""The estimation benchmark's correctness side (timings are reported, never tested)."""

from __future__ import annotations

import json
import math

from optsample.bench.estimation import run


def test_bench_quick_reaches_same_cost_as_scipy():
    """Oracle: second method. In the benchmark problem (600 samples, start 20% off), Gauss–Newton
    (compiled and VM), Levenberg–Marquardt and scipy's least_squares reach the same final cost
    (relative difference <= 1e-6, the issue's requirement); the result is plain JSON."""
    res = run(quick=True)
    json.dumps(res)
    assert res["gn_success"]
    assert res["final_cost_rel_diff"] <= 1e-6
    assert res["n_samples"] == 600
    assert all(math.isfinite(v) for v in res.values() if isinstance(v, float))
