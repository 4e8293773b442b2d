"""Benchmark section ``study``: the wall time of the quick default study (``optsample run
--quick``: Problem 1 from (20, 20), greedy + static + lawnmower, one seed, 500 steps, figures and
logs included) on the process pool with 1 and 2 workers, their ratio, and (when dask is installed)
on a Dask LocalCluster of 2 workers.

Each timing is one whole ``optsample run`` in a fresh process, from its start to its exit
(interpreter start-up, worker start-up, CasADi graph building and C compilation of the fit's terms
in every worker, figures): what a user waits for. Fresh processes matter: a pool forked from a
process that has built the graphs already inherits them, a Dask worker (spawned) never does. One
timing each, not a median (a study takes long): the machine is shared and noisy, read the ratios.

A study is a set of independent missions, so 2 workers can at best divide its time by
``min(2, total / longest)``: the quick study has only three missions of unequal length, and
``ideal_ratio_2_workers`` is that bound for the missions as timed in the 1-worker run.
``--quick`` shortens the missions to 100 steps and drops the figures.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from optsample.errors import OptsampleError

__all__ = ["run"]


def _args(quick: bool) -> list[str]:
    from optsample.study import DEFAULT_STUDY

    over = ["--set", "mission.steps=100", "--set", "output.figures=false"] if quick else []
    return [DEFAULT_STUDY, "--quick", "--quiet", *over]


def _time(args: list[str], executor: str, workers: int) -> tuple[float, list[float]]:
    """(wall time of the whole command in s, the missions' own wall times in s)."""
    with tempfile.TemporaryDirectory(prefix="optsample-bench-") as tmp:
        cmd = [sys.executable, "-m", "optsample", "run", *args, "--out", tmp,
               "--executor", executor, "--workers", str(workers)]
        env = {**os.environ, "MPLBACKEND": "Agg"}
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise OptsampleError(f"bench study: {' '.join(cmd[3:])} exited {proc.returncode}: {tail}")
        with open(Path(tmp) / "results.json", encoding="utf-8") as fh:
            res = json.load(fh)
    return wall, [float(r["wall_time_s"]) for r in res.get("runs", [])]


def run(quick: bool) -> dict:
    """Wall times (s) of the quick default study: process pool with 1 and 2 workers, Dask with 2."""
    from optsample.runner import dask_available

    args = _args(quick)
    t1, missions = _time(args, "process", 1)
    t2, _ = _time(args, "process", 2)
    total, longest = sum(missions), max(missions) if missions else 0.0
    out = {
        "command": "optsample run " + " ".join(args) + " --executor E --workers N",
        "missions": len(missions),
        "mission_wall_times_s (1 worker)": ", ".join(f"{m:.2f}" for m in missions),
        "study_wall_time_s_process_1_worker": t1,
        "study_wall_time_s_process_2_workers": t2,
        "ratio_1_over_2_workers": t1 / t2 if t2 > 0 else float("nan"),
        "ideal_ratio_2_workers": min(2.0, total / longest) if longest > 0 else float("nan"),
    }
    if dask_available():
        td, _ = _time(args, "dask", 2)
        out["study_wall_time_s_dask_2_workers"] = td
        out["ratio_process_1_over_dask_2_workers"] = t1 / td if td > 0 else float("nan")
    else:
        out["dask"] = "not installed (pip install 'optsample[dask]')"
    return out
