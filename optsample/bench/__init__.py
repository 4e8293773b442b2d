"""``optsample bench``: benchmarks reported as medians and as ratios against a baseline run in the
same process. Never pass/fail: the machine is shared and noisy.

Each section is a module ``optsample.bench.<name>`` with ``run(quick: bool) -> dict``; the dict is
printed and, with ``--json``, written out. A section's dict holds plain numbers and strings.
"""

from __future__ import annotations

import importlib
import json
import statistics
import sys
import time
from collections.abc import Callable

from optsample.errors import ConfigError

__all__ = ["SECTIONS", "run_sections", "cli_bench", "median_time"]

#: Section name -> module, in the order they run.
SECTIONS: dict[str, str] = {
    "estimation": "optsample.bench.estimation",
    "problem1": "optsample.bench.problem1",
    "problem2": "optsample.bench.problem2",
    "horizon": "optsample.bench.horizon",
    "codegen": "optsample.bench.codegen",
    "study": "optsample.bench.study",
}


def median_time(fn: Callable[[], object], repeat: int, warmup: int = 1) -> tuple[float, list[float]]:
    """Median wall time of ``fn()`` in seconds over ``repeat`` calls, after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def run_sections(names: list[str] | None = None, quick: bool = False) -> dict[str, dict]:
    """Run the named sections (all by default) and return ``{section: results}``."""
    names = list(SECTIONS) if not names else names
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        raise ConfigError(f"bench --section must be one of {sorted(SECTIONS)}, got {unknown[0]!r}")
    out: dict[str, dict] = {}
    for name in names:
        try:
            module = importlib.import_module(SECTIONS[name])
        except ModuleNotFoundError as exc:
            if exc.name != SECTIONS[name]:
                raise
            out[name] = {"status": "not available in this version"}
            continue
        out[name] = module.run(quick=quick)
    return out


def _print_section(name: str, result: dict) -> None:
    print(f"[{name}]")
    for key, value in result.items():
        if isinstance(value, float):
            print(f"  {key:<44s} {value:.6g}")
        else:
            print(f"  {key:<44s} {value}")


def cli_bench(args) -> int:
    results = {}
    names = list(SECTIONS) if not args.section else args.section
    for name in names:
        res = run_sections([name], quick=args.quick)[name]
        _print_section(name, res)
        sys.stdout.flush()
        results[name] = res
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=2)
    return 0
