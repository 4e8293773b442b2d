"""Benchmark section ``study``: wall times of whole ``optsample run`` commands of the default study
in fresh processes, on the process pool with 1 and 2 workers, with an empty JIT cache, and on
Dask; ``OPTSAMPLE_BENCH_STUDY=full`` (or ``full1``) times the full study. docs/performance.md.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from optsample.errors import OptsampleError

__all__ = ["run"]


def _args(quick: bool, full: bool = False) -> list[str]:
    from optsample.study import DEFAULT_STUDY

    if full:
        return [DEFAULT_STUDY, "--quiet"]
    over = ["--set", "mission.steps=100", "--set", "output.figures=false"] if quick else []
    return [DEFAULT_STUDY, "--quick", "--quiet", *over]


def _load() -> float:
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        return float("nan")


def _time(args: list[str], executor: str, workers: int, label: str, *, cache: str | None = None
          ) -> tuple[dict, list[float]]:
    """One ``optsample run`` timed: its entries (the whole command's wall time in s, the missions'
    part in s, the 1-minute load "before -> after"; keys ending in ``label``) and the missions'
    own wall times in s. ``cache``: the OPTSAMPLE_CACHE to use."""
    with tempfile.TemporaryDirectory(prefix="optsample-bench-") as tmp:
        cmd = [sys.executable, "-m", "optsample", "run", *args, "--out", tmp,
               "--executor", executor, "--workers", str(workers)]
        env = {**os.environ, "MPLBACKEND": "Agg"}
        if cache is not None:
            env["OPTSAMPLE_CACHE"] = cache
        load0 = _load()
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        load1 = _load()
        if proc.returncode != 0:
            tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise OptsampleError(f"bench study: {' '.join(cmd[3:])} exited {proc.returncode}: {tail}")
        with open(Path(tmp) / "results.json", encoding="utf-8") as fh:
            res = json.load(fh)
    entries = {f"study_wall_time_s_{label}": wall,
               f"missions_part_s_{label}": float(res.get("missions_wall_time_s", float("nan"))),
               f"load_1min_{label}": f"{load0:.1f} -> {load1:.1f}"}
    return entries, [float(r["wall_time_s"]) for r in res.get("runs", [])]


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("nan")


def run(quick: bool) -> dict:
    """Wall times (s) of the quick default study: process pool with 1 and 2 workers (and with 2
    and an empty cache), Dask with 2; or of the full default study (``OPTSAMPLE_BENCH_STUDY``)."""
    from optsample.runner import dask_available

    mode = os.environ.get("OPTSAMPLE_BENCH_STUDY", "")
    full = mode.startswith("full")
    args = _args(quick, full)
    out: dict = {"command": "optsample run " + " ".join(args) + " --executor E --workers N"}
    if full:
        two, missions = _time(args, "process", 2, "process_2_workers")
        out.update({"missions": len(missions), **two, "mission_wall_time_s_median":
                    statistics.median(missions) if missions else float("nan")})
        if mode == "full1":
            one, _ = _time(args, "process", 1, "process_1_worker")
            out["ratio_1_over_2_workers"] = _ratio(one["study_wall_time_s_process_1_worker"],
                                                   two["study_wall_time_s_process_2_workers"])
            out.update(one)
        return out
    one, missions = _time(args, "process", 1, "process_1_worker")
    two, _ = _time(args, "process", 2, "process_2_workers")
    t1, t2 = one["study_wall_time_s_process_1_worker"], two["study_wall_time_s_process_2_workers"]
    with tempfile.TemporaryDirectory(prefix="optsample-bench-cache-") as cold:
        empty, _ = _time(args, "process", 2, "process_2_workers_empty_cache", cache=cold)
    total, longest = sum(missions), max(missions) if missions else 0.0
    out.update({
        "missions": len(missions),
        "mission_wall_times_s (1 worker)": ", ".join(f"{m:.2f}" for m in missions), **one, **two,
        **empty,
        "compile time saved by the JIT cache (s)":
            empty["study_wall_time_s_process_2_workers_empty_cache"] - t2,
        "ratio_1_over_2_workers": _ratio(t1, t2),
        "ideal_ratio_2_workers": min(2.0, total / longest) if longest > 0 else float("nan"),
    })
    if dask_available():
        dask, _ = _time(args, "dask", 2, "dask_2_workers")
        out.update({**dask, "ratio_process_1_over_dask_2_workers": _ratio(
            t1, dask["study_wall_time_s_dask_2_workers"])})
    else:
        out["dask"] = "not installed (pip install 'optsample[dask]')"
    return out
