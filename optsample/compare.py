"""Compare two studies' ``results.json``, timings aside (``optsample compare A B``).

The wall-clock measurements (:data:`TIMING_KEYS`) are stripped; every other difference is listed,
so that "a refactor changes no result", "Dask gives the process pool's results" and "a resumed
study equals an uninterrupted one" are checks.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = ["TIMING_KEYS", "strip_timings", "diff_results", "load_results"]

#: Keys whose values are measured wall-clock times (s): they differ between any two runs.
TIMING_KEYS = frozenset({
    "wall_time_s", "fit_time_s", "plan_time_s", "median_wall_time_s", "missions_wall_time_s",
    "plan_time_median_s", "plan_time_p95_s", "study_wall_time_s", "solve_time_s", "design_time_s",
})


def strip_timings(obj: Any, keys: Iterable[str] = TIMING_KEYS) -> Any:
    """A copy of a JSON-like tree without the timing keys (at any depth)."""
    keys = frozenset(keys)
    if isinstance(obj, dict):
        return {k: strip_timings(v, keys) for k, v in obj.items() if k not in keys}
    if isinstance(obj, list):
        return [strip_timings(v, keys) for v in obj]
    return obj


def _walk(a: Any, b: Any, path: str, out: list[str], rtol: float, limit: int) -> None:
    if len(out) >= limit:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a:
                out.append(f"{path}.{k}: only in the second")
            elif k not in b:
                out.append(f"{path}.{k}: only in the first")
            else:
                _walk(a[k], b[k], f"{path}.{k}", out, rtol, limit)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: lengths {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", out, rtol, limit)
        return
    if (isinstance(a, float) or isinstance(b, float)) and isinstance(a, (int, float)) \
            and isinstance(b, (int, float)) and not isinstance(a, bool) and not isinstance(b, bool):
        if a == b or (rtol > 0 and math.isclose(a, b, rel_tol=rtol, abs_tol=0.0)):
            return
        out.append(f"{path}: {a!r} != {b!r}")
        return
    if a != b:
        out.append(f"{path}: {a!r} != {b!r}")


def diff_results(a: Any, b: Any, *, rtol: float = 0.0, limit: int = 50,
                 ignore: Iterable[str] = TIMING_KEYS) -> list[str]:
    """Where two results trees differ, timings aside: a list of ``"path: a != b"`` lines (empty
    when equal). ``rtol`` > 0 accepts floats equal to that relative tolerance (0: bit-equal)."""
    out: list[str] = []
    _walk(strip_timings(a, ignore), strip_timings(b, ignore), "", out, float(rtol), int(limit))
    return out


def load_results(path: str | Path) -> dict:
    """``results.json`` of a study folder (or the file itself)."""
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    with open(p, encoding="utf-8") as fh:
        return json.load(fh)
