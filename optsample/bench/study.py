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


def _time(args: list[str], executor: str, workers: int, *, cache: str | None = None
          ) -> tuple[float, list[float], float, str]:
    """(wall time of the whole command in s, the missions' own wall times in s, the missions'
    part of the study in s, "load before -> after"). ``cache``: the OPTSAMPLE_CACHE to use."""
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
    return (wall, [float(r["wall_time_s"]) for r in res.get("runs", [])],
            float(res.get("missions_wall_time_s", float("nan"))), f"{load0:.1f} -> {load1:.1f}")


def run(quick: bool) -> dict:
    """Wall times (s) of the quick default study: process pool with 1 and 2 workers (and with 2
    and an empty cache), Dask with 2; or of the full default study (``OPTSAMPLE_BENCH_STUDY``)."""
    from optsample.runner import dask_available

    mode = os.environ.get("OPTSAMPLE_BENCH_STUDY", "")
    full = mode.startswith("full")
    args = _args(quick, full)
    out: dict = {"command": "optsample run " + " ".join(args) + " --executor E --workers N"}
    if full:
        t2, missions, m2, load2 = _time(args, "process", 2)
        out.update({"missions": len(missions),
                    "study_wall_time_s_process_2_workers": t2,
                    "missions_part_s_2_workers": m2,
                    "load_1min_2_workers": load2,
                    "mission_wall_time_s_median": statistics.median(missions) if missions
                    else float("nan")})
        if mode == "full1":
            t1, _, m1, load1 = _time(args, "process", 1)
            out.update({"study_wall_time_s_process_1_worker": t1, "missions_part_s_1_worker": m1,
                        "load_1min_1_worker": load1,
                        "ratio_1_over_2_workers": t1 / t2 if t2 > 0 else float("nan")})
        return out
    t1, missions, m1, load1 = _time(args, "process", 1)
    t2, _, m2, load2 = _time(args, "process", 2)
    with tempfile.TemporaryDirectory(prefix="optsample-bench-cache-") as cold:
        t2c, _, _, load2c = _time(args, "process", 2, cache=cold)
    total, longest = sum(missions), max(missions) if missions else 0.0
    out.update({
        "missions": len(missions),
        "mission_wall_times_s (1 worker)": ", ".join(f"{m:.2f}" for m in missions),
        "study_wall_time_s_process_1_worker": t1,
        "missions_part_s_1_worker": m1,
        "load_1min_1_worker": load1,
        "study_wall_time_s_process_2_workers": t2,
        "missions_part_s_2_workers": m2,
        "load_1min_2_workers": load2,
        "study_wall_time_s_2_workers_empty_cache": t2c,
        "load_1min_2_workers_empty_cache": load2c,
        "compile time saved by the JIT cache (s)": t2c - t2,
        "ratio_1_over_2_workers": t1 / t2 if t2 > 0 else float("nan"),
        "ideal_ratio_2_workers": min(2.0, total / longest) if longest > 0 else float("nan"),
    })
    if dask_available():
        td, _, _, loadd = _time(args, "dask", 2)
        out["study_wall_time_s_dask_2_workers"] = td
        out["load_1min_dask_2_workers"] = loadd
        out["ratio_process_1_over_dask_2_workers"] = t1 / td if td > 0 else float("nan")
    else:
        out["dask"] = "not installed (pip install 'optsample[dask]')"
    return out
